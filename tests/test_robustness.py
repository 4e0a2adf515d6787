"""Issue 15 (reliability and security) in the models, eval, paper and CLI layers: each case that
once lost files, ran code from a file, gave a silent wrong answer or an unclear message."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader, TensorDataset

import torchrc
from torchrc.data.inputs import as_inputs
from torchrc.models.checkpoint import DIGEST_KEY, content_digest, weights_digest

OFFSETS = ([[0.05, 0.0, 0.0], [0.05, 0.0, 0.0]], [[0.05, 0.0, 0.0], [0.10, 0.0, 0.0]])


def _synthetic(robot, n: int = 48):
    """u (T, 12), d (T, 15) float32: smooth joint loops inside the limits and their tool tips."""
    g = torch.Generator().manual_seed(0)
    mid, half = (robot.lower + robot.upper) / 2, (robot.upper - robot.lower) / 2
    t = torch.arange(n, dtype=torch.float64) / n * 2 * math.pi
    us, ds = [], []
    for k, o in enumerate(OFFSETS):
        amp = 0.25 * half * torch.rand(15, generator=g, dtype=torch.float64)
        q = mid + 0.1 * k * half + amp * torch.sin(t[:, None] + k)
        o = torch.tensor(o, dtype=torch.float64)
        us.append(as_inputs(robot.tool_tips(q, o), o, dtype=torch.float64))
        ds.append(q)
    return torch.cat(us).float(), torch.cat(ds).float()


class _Data(L.LightningDataModule):
    """Like ``PaperData``: "sequence" = one batch; "samples" = shuffled with a seeded generator
    created in ``train_dataloader`` (so a resumed run re-creates it from the seed)."""

    def __init__(self, u, d, mode="sequence"):
        super().__init__()
        self.u, self.d, self.mode = u, d, mode

    def train_dataloader(self):
        if self.mode == "sequence":
            return DataLoader([(self.u, self.d)], batch_size=None)
        return DataLoader(TensorDataset(self.u, self.d), batch_size=16, shuffle=True,
                          generator=torch.Generator().manual_seed(0))


def _trainer(epochs, **kw):
    kw.setdefault("enable_checkpointing", False)
    return L.Trainer(max_epochs=epochs, logger=False, enable_progress_bar=False,
                     enable_model_summary=False, accelerator="cpu", devices=1, **kw)


@pytest.fixture(scope="module")
def data(robot):
    return _synthetic(robot)


@pytest.fixture(scope="module")
def mlp_ckpt(data, tmp_path_factory):
    from torchrc.baselines.mlp import MLPIK

    model = MLPIK(hidden=(8,), lr=1e-2)
    trainer = _trainer(1)
    trainer.fit(model, _Data(*data, "samples"))
    path = tmp_path_factory.mktemp("ckpt") / "mlp.ckpt"
    trainer.save_checkpoint(path)
    return path


# ---------------------------------------------------------------------- 3. checkpoints
def test_checkpoint_with_code_is_refused(mlp_ckpt, tmp_path):
    """A crafted checkpoint whose unpickling calls a function: refused (weights_only), not run."""
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (Path.touch, (marker,))

    ckpt = torch.load(mlp_ckpt, weights_only=False)
    ckpt["hyper_parameters"]["robot"] = Evil()
    bad = tmp_path / "evil.ckpt"
    torch.save(ckpt, bad, pickle_protocol=pickle.DEFAULT_PROTOCOL)
    with pytest.raises(ValueError, match="evil.ckpt"):
        torchrc.load_model(bad)
    assert not marker.exists()


def test_class_entry_naming_a_callable_is_refused(mlp_ckpt, tmp_path):
    ckpt = torch.load(mlp_ckpt, weights_only=True)
    del ckpt["torchrc_kind"]
    ckpt["torchrc_class"] = "os:system"
    torch.save(ckpt, tmp_path / "x.ckpt")
    with pytest.raises(ValueError, match="'os:system' is not a torchrc model kind"):
        torchrc.load_model(tmp_path / "x.ckpt")


def test_flipped_byte_is_an_error(mlp_ckpt, tmp_path):
    """A flipped byte inside the stored weights: an error naming the file, not another network."""
    raw = bytearray(mlp_ckpt.read_bytes())
    w = torch.load(mlp_ckpt, weights_only=True)["state_dict"]["net.0.weight"]
    start = raw.find(w.numpy().tobytes())  # stored uncompressed: the tensor's bytes are in the file
    assert start > 0
    raw[start + 100] ^= 0x10
    bad = tmp_path / "flipped.ckpt"
    bad.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="flipped.ckpt"):
        torchrc.load_model(bad)


def test_modified_weights_fail_the_digest(mlp_ckpt, tmp_path):
    ckpt = torch.load(mlp_ckpt, weights_only=True)
    assert ckpt[DIGEST_KEY] == weights_digest(ckpt["state_dict"])
    ckpt["state_dict"]["net.0.weight"][0, 0] += 1e-3
    torch.save(ckpt, tmp_path / "edited.ckpt")
    with pytest.raises(ValueError, match="edited.ckpt: the weights do not match the digest"):
        torchrc.load_model(tmp_path / "edited.ckpt")


def test_nan_weights_are_named(mlp_ckpt, tmp_path):
    ckpt = torch.load(mlp_ckpt, weights_only=True)
    ckpt["state_dict"]["net.2.bias"][3] = float("nan")
    ckpt[DIGEST_KEY] = weights_digest(ckpt["state_dict"])  # a consistent file, NaN inside
    ckpt["torchrc_file_digest"] = content_digest(ckpt)
    torch.save(ckpt, tmp_path / "nan.ckpt")
    with pytest.raises(ValueError, match=r"nan.ckpt: tensor 'net.2.bias' contains NaN"):
        torchrc.load_model(tmp_path / "nan.ckpt")


def test_checkpoint_without_lightning_keys(tmp_path):
    torch.save({"torchrc_class": "torchrc.baselines.mlp:MLPIK"}, tmp_path / "bare.ckpt")
    with pytest.raises(ValueError, match="bare.ckpt is not a Lightning checkpoint: no 'state_dict'"):
        torchrc.load_model(tmp_path / "bare.ckpt")


def test_checkpoint_without_digest_still_loads_with_a_warning(mlp_ckpt, tmp_path):
    ckpt = torch.load(mlp_ckpt, weights_only=True)
    del ckpt[DIGEST_KEY], ckpt["torchrc_file_digest"]
    torch.save(ckpt, tmp_path / "old.ckpt")
    with pytest.warns(UserWarning, match="no weights digest"):
        model = torchrc.load_model(tmp_path / "old.ckpt")
    assert type(model).__name__ == "MLPIK"


# ---------------------------------------------------------------------- 5. exact resume
def _resume_matches(make, data, mode, epochs, tmp_path, stop_after: int):
    """Weights of an uninterrupted run == a run resumed (fit(ckpt_path=...)) from the checkpoint
    written after ``stop_after`` epochs of the same run."""
    from lightning.pytorch.callbacks import ModelCheckpoint

    L.seed_everything(0, verbose=False)
    full = make()
    ck = ModelCheckpoint(dirpath=tmp_path, filename="{epoch}", save_top_k=-1, every_n_epochs=1)
    _trainer(epochs, enable_checkpointing=True, callbacks=[ck]).fit(full, _Data(*data, mode))
    L.seed_everything(0, verbose=False)
    resumed = make()
    _trainer(epochs).fit(resumed, _Data(*data, mode),
                         ckpt_path=tmp_path / f"epoch={stop_after - 1}.ckpt")
    a, b = full.state_dict(), resumed.state_dict()
    assert a.keys() == b.keys()
    diff = {k: float((a[k].double() - b[k].double()).abs().max()) for k in a
            if a[k].is_floating_point()}
    assert max(diff.values()) == 0, {k: v for k, v in diff.items() if v}


def test_resume_is_exact_mlp(data, tmp_path):
    from torchrc.baselines.mlp import MLPIK

    _resume_matches(lambda: MLPIK(hidden=(8,), lr=1e-2), data, "samples", 4, tmp_path, 2)


def test_resume_is_exact_rnn(data, tmp_path):
    from torchrc.baselines.rnn import RNNIK

    _resume_matches(lambda: RNNIK(hidden_size=8, window=8, batch_windows=2, settle_steps=2),
                    data, "sequence", 4, tmp_path, 2)


def test_resume_is_exact_esn(data, tmp_path):
    from torchrc.baselines.esn import ESNIK

    _resume_matches(lambda: ESNIK(n_reservoir=20, settle_steps=2), data, "sequence", 2, tmp_path, 1)


def test_resume_is_exact_reservoir(data, tmp_path):
    """washout_cycles=0: the epoch's random reset is the first thing that differs when the
    reservoir's reset generator is not restored."""
    from torchrc.models.reservoir_ik import ReservoirIK

    make = lambda: ReservoirIK(n_reservoir=30, seed=2, learn_cycles=1, washout_cycles=0,  # noqa: E731
                               eval_every=1)
    _resume_matches(make, data, "sequence", 4, tmp_path, 2)


# ---------------------------------------------------------------------- 4. silent wrong answers
def test_far_targets_are_clamped_with_one_warning(mlp_ckpt):
    from torchrc.models.base import ClampWarning

    model = torchrc.load_model(mlp_ckpt)
    robot = model.robot
    far = torchrc.data.circle(0.1, n=6) + torch.tensor([3.0, 0.0, 2.0], dtype=torch.float64)
    o = torchrc.data.TRAIN_OFFSETS["x-off"]
    raw = model.predict(far, o, clamp=False)
    assert ((raw < robot.lower.float()) | (raw > robot.upper.float())).any()  # the net leaves them
    with pytest.warns(ClampWarning, match="clamped, by up to"):
        q = model.predict(far, o)
    assert ((q >= robot.lower.float()) & (q <= robot.upper.float())).all()
    torch.testing.assert_close(q, torch.maximum(torch.minimum(raw, robot.upper.float()),
                                                robot.lower.float()))
    torch.testing.assert_close(model.predict_raw(far, o), raw)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", ClampWarning)
        model.predict(far, o)  # once per model: no second warning


@pytest.mark.parametrize("kind", ["reservoir", "esn", "mlp", "rnn"])
def test_every_kind_clamps_and_takes_only_integer_seeds(kind, monkeypatch):
    from torchrc.models import model_class

    cls = model_class(kind)
    small = {"reservoir": {"n_reservoir": 20}, "esn": {"n_reservoir": 20}, "mlp": {"hidden": (4,)},
             "rnn": {"hidden_size": 4}}[kind]
    with pytest.raises(ValueError, match="seed must be an integer, got 1.9"):
        cls(seed=1.9, **small)
    with pytest.raises(ValueError, match="seed must be an integer"):
        cls(seed=True, **small)
    model = cls(seed=3, **small)
    monkeypatch.setattr(model, "predict_u", lambda u: torch.full((u.shape[0], 15), 50.0))
    q = model.predict(torchrc.data.circle(0.1, n=4), torchrc.data.TRAIN_OFFSETS["default"])
    from torchrc.models.limits import inward_limits  # float32 limits rounded inwards

    hi = inward_limits(model.robot.lower, model.robot.upper, torch.float32)[1]
    assert torch.equal(q, hi.expand(4, 15)) and (q.double() <= model.robot.upper).all()


# ---------------------------------------------------------------------- 1. output folders
def test_reproduce_refuses_a_foreign_folder(tmp_path, capsys):
    from torchrc.cli import main

    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    (out / "figures").mkdir()
    (out / "figures" / "photo.png").write_bytes(b"png")
    assert main(["reproduce", "--quick", "--out", str(out), "--models", "mlp", "--seeds", "1",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "is not a torchrc output" in err and "--overwrite" in err and "Traceback" not in err
    assert (out / "notes.txt").read_text() == "my notes"
    assert (out / "figures" / "photo.png").read_bytes() == b"png"


def test_sweep_refuses_to_replace_a_foreign_rows_csv(mlp_ckpt, tmp_path, capsys):
    from torchrc.cli import main

    out = tmp_path / "sw"
    out.mkdir()
    (out / "rows.csv").write_text("my table")
    assert main(["sweep", "--ckpt", str(mlp_ckpt), "--out", str(out)]) == 2
    assert "not a torchrc output" in capsys.readouterr().err
    assert (out / "rows.csv").read_text() == "my table"


def test_output_folder_keeps_user_files_and_removes_only_its_own(tmp_path):
    from torchrc.paper.outputs import MANIFEST, OutputFolder, atomic_write

    out = tmp_path / "run"
    with OutputFolder(out, "test", planned=["rows.csv", "figures/a.png"]):
        atomic_write(out / "rows.csv", "v1")
        atomic_write(out / "figures" / "a.png", "a1")
        atomic_write(out / "figures" / "old.png", "stale")
    assert (out / MANIFEST).is_file()
    (out / "figures" / "mine.txt").write_text("user")          # the user adds a file
    with OutputFolder(out, "test", planned=["rows.csv", "figures/a.png"]):
        assert not (out / "figures" / "old.png").exists()     # the previous run's outputs go
        assert (out / "figures" / "mine.txt").read_text() == "user"
        atomic_write(out / "rows.csv", "v2")
    import json
    listed = json.loads((out / MANIFEST).read_text())["files"]
    assert list(listed) == ["rows.csv"] and (out / "figures" / "mine.txt").exists()
    # a user's file under an output name that the manifest does not list: refused
    (out / "figures" / "a.png").write_text("user's a")
    with pytest.raises(FileExistsError, match="figures/a.png"):
        OutputFolder(out, "test", planned=["figures/a.png"]).check()
    with OutputFolder(out, "test", overwrite=True, planned=["figures/a.png"]):
        pass
    assert (out / "figures" / "mine.txt").exists()


def test_outputs_are_written_atomically(tmp_path):
    from torchrc.paper.report import write_csv

    path = tmp_path / "rows.csv"
    path.write_text("previous complete table\n")
    with pytest.raises(AttributeError):
        write_csv([object()], path)                             # fails half-way
    assert path.read_text() == "previous complete table\n"
    assert [p.name for p in tmp_path.iterdir()] == ["rows.csv"]  # no temporary left


# ---------------------------------------------------------------------- 6. messages
@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_without_cuda_is_a_clear_error(mlp_ckpt):
    with pytest.raises(ValueError, match="CUDA is not available"):
        torchrc.load_model(mlp_ckpt, map_location="cuda")
    model = torchrc.load_model(mlp_ckpt)
    for move in (lambda: model.to("cuda"), lambda: model.to(device="cuda:0"), model.cuda):
        with pytest.raises(ValueError, match="CUDA is not available"):
            move()
    assert model.to(torch.float64).dtype == torch.float64  # dtype-only moves still work


def test_unwritable_cache_fails_before_generating(tmp_path, monkeypatch):
    from torchrc.data.cache import cached

    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("TORCHRC_CACHE", str(blocker / "cache"))
    built = []
    with pytest.raises(OSError, match="TORCHRC_CACHE"):
        cached("thing", "0" * 64, lambda: built.append(1) or {"x": torch.zeros(1)})
    assert not built


def test_demo_with_a_urdf_asks_for_the_tip_options(tmp_path, capsys):
    from torchrc.cli import main

    robot = torchrc.load_robot("asimo")
    assert main(["demo", "--robot", str(robot.path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--left-tip" in err and "--right-tip" in err and len(err.strip().splitlines()) == 1
    left, right = robot.tip_links
    assert main(["demo", "--robot", str(robot.path), "--left-tip", left, "--right-tip", right,
                 "--out", str(tmp_path)]) == 0
    assert (tmp_path / "robot.png").is_file()


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_is_a_clear_error_in_every_layer():
    import torchrc

    with pytest.raises(ValueError, match="CUDA is not available"):
        torchrc.load_robot("asimo", device="cuda")
    with pytest.raises(ValueError, match="CUDA is not available"):
        torchrc.Reservoir.paper(3, 2, 10, device="cuda")
