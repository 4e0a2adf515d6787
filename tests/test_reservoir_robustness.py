"""The reservoir's robustness: no silent NaN, exact resume of the reset generators. (The trusted
cache of the native kernel is torchrc.jit's, tested in tests/test_kernel_cache.py.)"""

import io
import math

import pytest
import torch
from reservoir_task import needs_native, task  # tests/reservoir_task.py

from torchrc.optim import BPDC, IntrinsicPlasticity
from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.online import make_learners, run_epoch, train_online

F64 = torch.float64


# -------------------------------------------------------------- item 4: no silent NaN
@pytest.mark.parametrize("value", [math.inf, math.nan, -math.inf])
def test_non_finite_init_range_is_refused(value):
    with pytest.raises(ValueError, match="init_range.*finite"):
        Reservoir.paper(4, 3, 20, init_range={"reservoir_output": value})


@pytest.mark.parametrize("lr", [math.inf, math.nan])
@pytest.mark.parametrize("rule", [BPDC, IntrinsicPlasticity])
def test_non_finite_learning_rates_are_refused(rule, lr):
    with pytest.raises(ValueError, match="learning rate must be finite"):
        rule(Reservoir.paper(4, 3, 20), lr=lr)


@pytest.mark.parametrize("use_native", [False, pytest.param(True, marks=needs_native)])
def test_absurd_bpdc_rate_raises_naming_the_step(use_native):
    """lr = 1e6 makes the weights overflow: an error naming the step, never a NaN network."""
    res = Reservoir.paper(4, 3, 20, seed=0, dtype=F64, native=use_native)
    u, d = task()
    with pytest.raises(FloatingPointError, match=r"BPDC .*(step|steps) \d+.*non-finite"):
        train_online(res, u, d, epochs=1, bpdc_lr=(1e6, 1e6), ip_lr=None)


def test_absurd_bpdc_rate_in_a_hand_written_loop():
    res = Reservoir.paper(4, 3, 20, seed=0)
    bpdc = BPDC(res, lr=1e6)
    u, d = task()
    with pytest.raises(FloatingPointError, match=r"BPDC update \d+ \(reservoir step \d+\)"):
        for t in range(u.shape[0]):
            res.step(u[t], target=d[t])
            bpdc.step()


def test_predict_refuses_to_return_nan():
    res = Reservoir.paper(n_reservoir=20)
    with torch.no_grad():
        res.weight[0, 0, 0] = math.inf
    with pytest.raises(FloatingPointError, match="non-finite"):
        res.predict(torch.rand(5, 2, 3), torch.zeros(2, 3))


# -------------------------------------------------------------- item 5: exact resume
def test_state_dict_holds_the_reset_generators():
    res = Reservoir.paper(4, 3, 20, seed=3, seeds=[3, 4])
    res.reset_state(2)
    fresh = Reservoir.paper(4, 3, 20, seeds=[7, 8])
    fresh.load_state_dict(res.state_dict())
    assert torch.equal(fresh.reset_state(2), res.reset_state(2))


def test_state_dict_without_generators_still_loads():
    """A checkpoint from before the generators were saved keeps the module's own generators."""
    sd = Reservoir.paper(4, 3, 20, seed=1).state_dict()
    del sd["_extra_state"]
    fresh = Reservoir.paper(4, 3, 20, seed=1)
    fresh.load_state_dict(sd)  # strict
    assert torch.equal(fresh.reset_state(), Reservoir.paper(4, 3, 20, seed=1).reset_state())


@pytest.mark.parametrize("use_native", [False, pytest.param(True, marks=needs_native)])
def test_resumed_training_without_washout_is_exact(use_native):
    u, d = task()
    kw = {"n_inputs": 4, "n_outputs": 3, "n_reservoir": 30, "dtype": F64, "native": use_native}
    epochs, total = 3, 3 * 5 * 48

    def train(res, learners, n):
        for _ in range(n):
            run_epoch(res, u, d, *learners, washout_cycles=0)

    straight = Reservoir.paper(seed=5, **kw)
    train(straight, make_learners(straight, total), epochs)

    first = Reservoir.paper(seed=5, **kw)
    learners = make_learners(first, total)
    train(first, learners, 1)
    buf = io.BytesIO()
    bpdc, ip, scheds = learners
    torch.save({"model": first.state_dict(), "opts": [o.state_dict() for o in (bpdc, ip)],
                "scheds": [s.state_dict() for s in scheds]}, buf)  # fmt: skip
    buf.seek(0)
    ckpt = torch.load(buf, weights_only=True)  # the generator states are plain tensors

    resumed = Reservoir.paper(seed=99, **kw)
    resumed.load_state_dict(ckpt["model"])
    bpdc2, ip2, scheds2 = make_learners(resumed, total)
    for obj, sd in zip((bpdc2, ip2, *scheds2), ckpt["opts"] + ckpt["scheds"]):
        obj.load_state_dict(sd)
    train(resumed, (bpdc2, ip2, scheds2), epochs - 1)
    for name in ("weight", "gain", "bias"):
        assert torch.equal(getattr(resumed, name), getattr(straight, name)), name


class _StopAfterFirstEpoch(__import__("lightning").Callback):
    def on_train_epoch_end(self, trainer, pl_module):
        trainer.should_stop = True


def test_lightning_resume_of_reservoir_ik_without_washout_is_exact(tmp_path):
    """Issue 15 item 5 as reported: ``fit(ckpt_path=...)`` with ``washout_cycles=0``."""
    import lightning as L
    from torch.utils.data import DataLoader

    from torchrc.models.reservoir_ik import ReservoirIK

    t = torch.linspace(0, 2 * math.pi, 65)[:-1]
    o = torch.tensor([0.05, 0, 0, 0.05, 0, 0]).expand(64, 6)
    e = torch.stack([0.3 + 0 * t, 0.25 + 0.1 * torch.cos(t), 0.75 + 0.1 * torch.sin(t),
                     0.3 + 0 * t, -0.25 + 0.1 * torch.cos(2 * t), 0.75 + 0.1 * torch.sin(2 * t)],
                    -1)  # fmt: skip
    u = torch.cat([o, e], -1)
    d = torch.tanh(u @ (torch.randn(12, 15, generator=torch.Generator().manual_seed(0)) * 0.5))

    def fit(callbacks=(), ckpt_path=None):
        model = ReservoirIK(n_reservoir=30, seed=4, washout_cycles=0, eval_every=100)
        trainer = L.Trainer(max_epochs=3, logger=False, enable_checkpointing=False,
                            enable_progress_bar=False, enable_model_summary=False,
                            default_root_dir=tmp_path, callbacks=list(callbacks))  # fmt: skip
        trainer.fit(model, DataLoader([(u, d)], batch_size=None), ckpt_path=ckpt_path)
        return trainer, model

    _, straight = fit()
    first, _ = fit([_StopAfterFirstEpoch()])
    assert first.current_epoch == 1
    path = tmp_path / "epoch1.ckpt"
    first.save_checkpoint(path)
    _, resumed = fit(ckpt_path=path)
    for name in ("weight", "gain", "bias"):
        a, b = getattr(resumed.reservoir, name), getattr(straight.reservoir, name)
        assert torch.equal(a, b), (name, (a - b).abs().max().item())
