"""The framework internals of torchrc.compat, pinned to the supported versions.

Each test exercises one private name through the compat function that reads it, against the
public behaviour it stands for; a failure here means a torch or Lightning release moved it and
``torchrc/compat/<framework>.py`` must change (and its ``SUPPORTED`` range with it).
"""

from __future__ import annotations

import inspect
import re
from importlib.metadata import version
from pathlib import Path

import pytest
import tomllib
import torch
from packaging.version import Version
from torch import nn

from torchrc.compat import lightning as cl
from torchrc.compat import torch as ct

ROOT = Path(__file__).resolve().parents[1]


def _requirement(name: str) -> tuple[str, str]:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    spec = next(d for d in deps if re.match(rf"{name}\s*[<>=]", d))
    return re.search(r">=\s*([\d.]+)", spec).group(1), re.search(r"<\s*([\d.]+)", spec).group(1)


@pytest.mark.parametrize("dist, mod", [("torch", ct), ("lightning", cl)])
def test_installed_version_is_in_the_supported_range(dist, mod):
    if not (ROOT / "pyproject.toml").exists():
        pytest.skip("run from an installed wheel: no pyproject.toml to compare with")
    assert mod.SUPPORTED == _requirement(dist), \
        f"{mod.__name__}.SUPPORTED differs from the {dist} requirement in pyproject.toml"
    lo, hi = (Version(v) for v in mod.SUPPORTED)
    have = Version(Version(version(dist)).base_version)
    assert lo <= have < hi, (
        f"{dist} {have} is outside {mod.__name__}.SUPPORTED {mod.SUPPORTED}: check every private "
        f"name in {mod.__file__} against this release, then widen the range (and pyproject.toml)")


# ---------------------------------------------------------------------------------------- torch
def test_tensor_version_counts_in_place_writes():
    t = torch.zeros(3)
    v0 = ct.tensor_version(t)
    t.add_(1)
    t[0] = 2.0
    assert ct.tensor_version(t) == v0 + 2
    _ = t + 1  # out of place: unchanged
    assert ct.tensor_version(t) == v0 + 2


def test_mark_written_bumps_the_version_autograd_checks():
    t, v = torch.zeros(3), torch.zeros(3)[1:]
    v0, w0 = ct.tensor_version(t), ct.tensor_version(v)
    ct.mark_written((t, v))
    assert ct.tensor_version(t) == v0 + 1 and ct.tensor_version(v) == w0 + 1
    # a tensor saved for backward and then marked written: backward refuses, as after add_
    w = torch.ones(3, requires_grad=True)
    y = (w * t).sum()
    ct.mark_written((t,))
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        y.backward()


def test_has_step_hooks_sees_own_and_global_hooks():
    opt = torch.optim.SGD([nn.Parameter(torch.zeros(1))], lr=0.1)
    assert not ct.has_step_hooks(opt)
    h = opt.register_step_post_hook(lambda *a: None)
    assert ct.has_step_hooks(opt)
    h.remove()
    assert not ct.has_step_hooks(opt)
    h = opt.register_step_pre_hook(lambda *a: None)
    assert ct.has_step_hooks(opt)
    h.remove()
    from torch.optim.optimizer import (
        register_optimizer_step_post_hook,
        register_optimizer_step_pre_hook,
    )
    for register in (register_optimizer_step_pre_hook, register_optimizer_step_post_hook):
        h = register(lambda *a: None)
        try:
            assert ct.has_step_hooks(opt), f"{register.__name__} is not seen"
        finally:
            h.remove()
    assert not ct.has_step_hooks(opt)


def test_run_own_step_hooks_skips_the_wrapper_but_runs_hooks():
    """torch's ``hooked`` flag keeps ``Optimizer.__init__`` from wrapping the step; hooks and a
    closure still go through torch's wrapper."""
    calls = []

    class Plain(torch.optim.Optimizer):
        def __init__(self, params):
            super().__init__(params, {})

        def _update(self, closure=None):
            if closure is not None:
                closure()
            calls.append("update")

        step = ct.run_own_step_hooks(_update)

    opt = Plain([nn.Parameter(torch.zeros(1))])
    assert Plain.step.hooked is True          # the private flag torch's __init__ reads
    opt.step()
    assert calls == ["update"]
    h = opt.register_step_pre_hook(lambda *a: calls.append("pre"))
    opt.step()
    assert calls == ["update", "pre", "update"]
    h.remove()
    opt.step(closure=lambda: calls.append("closure"))
    assert calls[-2:] == ["closure", "update"]


def test_fast_forward_scheduler_equals_n_steps():
    def make():
        opt = torch.optim.SGD([nn.Parameter(torch.zeros(1))], lr=0.5)
        return opt, torch.optim.lr_scheduler.ExponentialLR(opt, gamma=0.9)

    opt_a, sched_a = make()
    for _ in range(4):
        opt_a.step()
        sched_a.step()
    opt_b, sched_b = make()
    opt_b.step()
    for g in opt_b.param_groups:  # what the fused kernel leaves: the lr after 4 steps
        g["lr"] = opt_a.param_groups[0]["lr"]
    ct.fast_forward_scheduler(sched_b, 4)
    assert sched_b.state_dict() == sched_a.state_dict()
    assert sched_b.get_last_lr() == sched_a.get_last_lr()
    # the counter torch's "lr_scheduler.step() before optimizer.step()" check reads
    assert sched_b._step_count == sched_a._step_count


class _Holder(ct.StatefulModule):
    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.zeros(2))
        self.plain = torch.ones(2)  # neither parameter nor buffer
        self.loads: list[tuple[str, list[str]]] = []

    def _after_apply(self, fn):
        self.plain = fn(self.plain)

    def _after_load_state_dict(self, prefix, missing_keys):
        self.loads.append((prefix, list(missing_keys)))
        if prefix + "_extra_state" in missing_keys:
            missing_keys.remove(prefix + "_extra_state")

    def get_extra_state(self):
        return torch.tensor([1])

    def set_extra_state(self, state):
        pass


def test_stateful_module_hooks_follow_to_and_load_state_dict():
    for sig, names in ((nn.Module._apply, ["self", "fn", "recurse"]),
                       (nn.Module._load_from_state_dict,
                        ["self", "state_dict", "prefix", "local_metadata", "strict",
                         "missing_keys", "unexpected_keys", "error_msgs"])):  # fmt: skip
        assert list(inspect.signature(sig).parameters) == names, sig.__qualname__
    outer = nn.Sequential(_Holder())
    outer.to(torch.float64)
    assert outer[0].plain.dtype == torch.float64
    outer.float()
    assert outer[0].plain.dtype == torch.float32
    sd = outer.state_dict()
    assert set(sd) == {"0.w", "0._extra_state"}
    del sd["0._extra_state"]  # an old state dict
    result = outer.load_state_dict(sd, strict=True)
    assert result.missing_keys == []
    assert outer[0].loads == [("0.", ["0._extra_state"])]


# ------------------------------------------------------------------------------------ Lightning
def test_replay_iterator_seed_repeats_the_draw_of_iter():
    g = torch.Generator().manual_seed(3)
    loader = torch.utils.data.DataLoader(list(range(8)), shuffle=True, generator=g)
    s0 = g.get_state()
    iter(loader)
    after_iter = g.get_state()
    assert not torch.equal(after_iter, s0), "creating the iterator no longer draws from generator"
    g.set_state(s0)
    cl.replay_iterator_seed(loader)
    assert torch.equal(g.get_state(), after_iter)
    cl.replay_iterator_seed(torch.utils.data.DataLoader(list(range(8))))  # no generator: no-op


def test_trainer_internals_on_a_real_fit(tmp_path):
    L = pytest.importorskip("lightning")
    seen = {}

    class Manual(L.LightningModule):
        def __init__(self):
            super().__init__()
            self.automatic_optimization = False
            self.p = nn.Parameter(torch.zeros(1))

        def training_step(self, batch, batch_idx):
            seen.setdefault("trainer", cl.attached_trainer(self))
            before = self.trainer.global_step
            cl.count_manual_optimizer_step(self)
            seen.setdefault("step", (before, self.trainer.global_step))

        def configure_optimizers(self):
            return torch.optim.SGD([self.p], lr=0.1)

        def train_dataloader(self):
            return torch.utils.data.DataLoader(torch.zeros(3, 1))

    m = Manual()
    assert cl.attached_trainer(m) is None
    cl.count_manual_optimizer_step(m)  # no trainer: nothing to count, no error
    trainer = L.Trainer(max_epochs=1, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False,
                        default_root_dir=tmp_path)  # fmt: skip
    trainer.fit(m)
    assert seen["trainer"] is trainer
    assert seen["step"] == (0, 1)
    assert trainer.global_step == 3


def test_storage_use_count_counts_tensors_on_the_storage():
    buf = torch.empty(6, dtype=torch.float64)
    st, h = ct.storage_handle(buf)
    assert st is buf.untyped_storage() and h == st._cdata
    n0 = ct.storage_use_count(h)
    alias, view = buf.data, buf[2:]
    assert ct.storage_use_count(h) == n0 + 2
    ref = alias                          # a Python reference adds nothing
    assert ct.storage_use_count(h) == n0 + 2
    del alias, view, ref
    assert ct.storage_use_count(h) == n0


def test_mark_written_works_when_imported_in_inference_mode():
    # the probe that picks the one-call route must not be an inference tensor (no counter)
    import subprocess
    import sys

    code = ("import torch\nwith torch.inference_mode():\n    import torchrc.compat.torch as ct\n"
            "t, v = torch.zeros(2), torch.zeros(3)[1:]\nct.mark_written((t, v))\n"
            "print(t._version, v._version)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["1", "1"]
