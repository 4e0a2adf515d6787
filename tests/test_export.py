"""Export of a model's single step (TorchScript, ONNX) equals the PyTorch step (issue 12 §5)."""

import json

import pytest
import torch

import torchrc
from torchrc.data import TRAIN_OFFSETS, training_pattern
from torchrc.data.inputs import as_inputs
from torchrc.models.export import export_step


@pytest.fixture(scope="module")
def model():
    m = torchrc.ReservoirIK(n_reservoir=120, seed=3)
    u = as_inputs(training_pattern(), TRAIN_OFFSETS["x-off"])
    mean, std = u.mean(0), u.std(0).clamp_min(1e-3)
    m.reservoir.set_input_encoding(centre=mean, scale=std / 0.1)   # a non-trivial encoding
    return m.eval()


def _inputs(T=1000):
    targets = torch.cat([training_pattern()] * 4)[:T]
    return as_inputs(targets, TRAIN_OFFSETS["y-off"])


def _reference(model, u):
    """The PyTorch step of the network from the export's initial state (predict_seed reset)."""
    net = model.reservoir
    gen = torch.Generator().manual_seed(net.predict_seed)
    net.reset_state(1, generator=[gen])
    rb = model.robot
    with torch.no_grad():
        return torch.stack([rb.clamp(net.step(u_t).double()).float() for u_t in u])


def test_torchscript_round_trip(model, tmp_path):
    f = export_step(model, tmp_path / "step.pt", "torchscript")
    meta = json.loads((tmp_path / "step.pt.json").read_text())
    assert meta["joint_names"] == model.robot.joint_names
    assert meta["settle_steps"] == model.reservoir.settle_steps
    step = torch.jit.load(str(f))
    u = _inputs()
    x = torch.tensor(meta["initial_state"])
    out = []
    for u_t in u:
        q, x = step(u_t, x)
        out.append(q)
    ref = _reference(model, u)
    assert (torch.stack(out) - ref).abs().max() < 1e-6


def test_onnx_round_trip(model, tmp_path):
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime not installed (optional)")
    pytest.importorskip("onnx", reason="onnx not installed (optional)")
    f = export_step(model, tmp_path / "step.onnx", "onnx")
    meta = json.loads((tmp_path / "step.onnx.json").read_text())
    sess = ort.InferenceSession(str(f), providers=["CPUExecutionProvider"])
    u = _inputs()
    x = torch.tensor(meta["initial_state"]).numpy()
    out = []
    for u_t in u:
        q, x = sess.run(["q", "state_next"], {"u": u_t.numpy(), "state": x})
        out.append(torch.from_numpy(q))
    ref = _reference(model, u)
    assert (torch.stack(out) - ref).abs().max() < 1e-6


def test_export_refuses_bad_format(model, tmp_path):
    with pytest.raises(ValueError, match="format"):
        export_step(model, tmp_path / "x", "tflite")


def test_cli_export(model, tmp_path, capsys):
    from torchrc.cli import main

    ckpt = tmp_path / "m.ckpt"
    import lightning as L

    trainer = L.Trainer(logger=False, enable_checkpointing=False, max_epochs=0)
    trainer.strategy.connect(model)
    trainer.save_checkpoint(ckpt)
    out = tmp_path / "step.pt"
    assert main(["export", "--ckpt", str(ckpt), "--format", "torchscript", "--out", str(out)]) == 0
    assert out.is_file() and (tmp_path / "step.pt.json").is_file()
    assert main(["export", "--ckpt", str(ckpt), "--out", str(out)]) == 2   # never overwrites
    assert "exists" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["rnn", "mlp"])
def test_baseline_step_round_trip(kind, tmp_path):
    from torchrc.baselines.mlp import MLPIK
    from torchrc.baselines.rnn import RNNIK

    m = (RNNIK(hidden_size=8, settle_steps=3) if kind == "rnn" else MLPIK(hidden=[16])).eval()
    f = export_step(m, tmp_path / "s.pt", "torchscript")
    meta = json.loads((tmp_path / "s.pt.json").read_text())
    step = torch.jit.load(str(f))
    u = _inputs(200)
    s = torch.tensor(meta["initial_state"])
    got = []
    for u_t in u:
        q, s = step(u_t, s)
        got.append(q)
    with torch.no_grad():
        if kind == "rnn":
            m.reset(1)
            ref = torch.stack([m.step(u_t[None])[0] for u_t in u])
        else:
            ref = m(u)
    ref = m.robot.clamp(ref.double()).float()
    assert (torch.stack(got) - ref).abs().max() < 1e-5


def _runner(path, fmt):
    """A step function (u, s) -> (q, s') numpy-free, through the exported file."""
    if fmt == "torchscript":
        step = torch.jit.load(str(path))
        return lambda u, s: step(u, s)
    if fmt == "pt2":
        step = torch.export.load(str(path)).module()
        return lambda u, s: step(u, s)
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime not installed (optional)")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])

    def run(u, s):
        q, s2 = sess.run(["q", "state_next"], {"u": u.numpy(), "state": s.numpy()})
        return torch.from_numpy(q), torch.from_numpy(s2)
    return run


@pytest.mark.parametrize("fmt", ["torchscript", "onnx", "pt2"])
def test_exported_step_never_commands_nan(model, tmp_path, fmt):
    """A NaN/inf target holds the last command and keeps the model state (so the run continues
    as if the bad sample had not come); a NaN state from the caller is reset, never NaN out."""
    f = export_step(model, tmp_path / f"step.{fmt}", fmt)
    meta = json.loads((tmp_path / f"step.{fmt}.json").read_text())
    run = _runner(f, fmt)
    u = _inputs(40)
    s = torch.tensor(meta["initial_state"])
    qs, states = [], []
    for u_t in u[:20]:
        q, s = run(u_t, s)
        qs.append(q)
        states.append(s)
    for bad in (float("nan"), float("inf"), -float("inf")):
        u_bad = u[20].clone()
        u_bad[7] = bad
        q, s_next = run(u_bad, s)
        assert torch.isfinite(q).all()
        assert torch.equal(q, qs[-1])                   # the last command, held
        assert torch.equal(s_next, s)                   # the model state is kept
    n = meta["inputs"]["state"][0] - len(meta["joint_names"])
    poisoned = s.clone()
    poisoned[:n] = float("nan")                        # a corrupted state from the caller
    poisoned[n:] = float("nan")
    q, s3 = run(u[0], poisoned)
    assert torch.isfinite(q).all() and torch.isfinite(s3).all()
    lo, hi = torch.tensor(meta["lower"]), torch.tensor(meta["upper"])
    assert ((q >= lo) & (q <= hi)).all()


def test_export_uses_fresh_temporary_files(model, tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "m.pt.tmp").symlink_to(victim)
    (tmp_path / "m.pt.json.tmp").write_text("a user's file")
    export_step(model, tmp_path / "m.pt", "torchscript")
    assert victim.read_text() == "precious"
    assert (tmp_path / "m.pt.json.tmp").read_text() == "a user's file"
    assert torch.jit.load(str(tmp_path / "m.pt")) is not None


def test_cli_export_into_a_missing_folder_is_one_line(model, tmp_path, capsys):
    import lightning as L

    from torchrc.cli import main

    ckpt = tmp_path / "m.ckpt"
    trainer = L.Trainer(logger=False, enable_checkpointing=False, max_epochs=0)
    trainer.strategy.connect(model)
    trainer.save_checkpoint(ckpt)
    assert main(["export", "--ckpt", str(ckpt), "--out", str(tmp_path / "nope" / "m.pt")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "nope").exists()


def test_export_limits_are_inside_the_float64_limits(model, tmp_path):
    export_step(model, tmp_path / "s.pt", "torchscript")
    meta = json.loads((tmp_path / "s.pt.json").read_text())
    lo = torch.tensor(meta["lower"], dtype=torch.float32).double()
    hi = torch.tensor(meta["upper"], dtype=torch.float32).double()
    assert (lo >= model.robot.lower).all() and (hi <= model.robot.upper).all()
