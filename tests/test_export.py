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
