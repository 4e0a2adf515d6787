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
