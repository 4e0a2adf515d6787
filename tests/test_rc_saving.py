"""Saving a whole reservoir (weights_only) and exporting a trained echo-state step."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import torchrc
from torchrc import rc
from torchrc.errors import CheckpointError
from torchrc.readouts import Ridge


def _trained(readout_inputs=True, leak=0.5, activation="tanh"):
    x = torchrc.datasets.mackey_glass(700)
    net = torchrc.Reservoir(1, 1, 30, seed=1, leak_rate=leak, bias=0.2, activation=activation,
                            readout_inputs=readout_inputs, dtype=torch.float64)  # fmt: skip
    rc.fit(net, x[:500], x[1:501], readout=Ridge(1e-8), washout=50)
    return net, x


@pytest.mark.parametrize("stacked", [False, True])
def test_save_load_round_trip_weights_only(tmp_path, stacked):
    if stacked:
        net = torchrc.Reservoir(2, 2, 20, seeds=[0, 5], leak_rate=0.3, readout_inputs=True,
                                dtype=torch.float64)  # fmt: skip
        net.run(np.random.default_rng(0).uniform(size=(30, 2)), reset=True)
    else:
        net, x = _trained()
    path = rc.save(net, tmp_path / "esn.pt")
    raw = torch.load(path, weights_only=True)  # no code is unpickled
    assert raw["format"] == rc.saving.FORMAT
    back = rc.load(path)
    for (k, a), (k2, b) in zip(net.state_dict().items(), back.state_dict().items()):
        assert k == k2 and torch.equal(a, b), k
    assert back.config == net.config and torch.equal(back.y, net.y)
    if not stacked:  # the same continuation and free run
        torch.testing.assert_close(back.generate(40), net.generate(40), rtol=0, atol=0)


def test_paper_network_round_trip(tmp_path):
    net = torchrc.Reservoir.paper(12, 15, 40, seed=2)
    net.reset_state()
    net.step(torch.rand(12))
    back = rc.load(rc.save(net, tmp_path / "p.pt"))
    u = torch.rand(5, 12)
    torch.testing.assert_close(back(u), net(u), rtol=0, atol=0)


def test_load_refuses_other_files(tmp_path):
    torch.save({"weights": torch.zeros(2)}, tmp_path / "x.pt")
    with pytest.raises(CheckpointError, match="not a torchrc reservoir file"):
        rc.load(tmp_path / "x.pt")


@pytest.mark.parametrize("leak, activation, readout_inputs",
                         [(0.5, "tanh", True), (1.0, "logistic", False)])
def test_exported_torchscript_step_is_the_network(tmp_path, leak, activation, readout_inputs):
    net, x = _trained(readout_inputs, leak, activation)
    f = rc.export_esn_step(net, tmp_path / "step.pt")
    step = torch.jit.load(str(f))
    u = torch.as_tensor(x[500:560, None])
    s = net.y[0, 0].clone()  # continue from the trained state
    ys = []
    for t in range(len(u)):
        y, s = step(u[t], s)
        ys.append(y)
    torch.testing.assert_close(torch.stack(ys), rc.predict(net, u), rtol=1e-10, atol=1e-12)


def test_exported_onnx_step_runs_in_onnxruntime(tmp_path):
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    net, x = _trained()
    f = rc.export_esn_step(net, tmp_path / "step.onnx", fmt="onnx")
    sess = ort.InferenceSession(str(f))
    s = net.y[0, 0].numpy().copy()
    want = rc.predict(net, x[500:520, None]).numpy()
    for t in range(20):
        y, s = sess.run(None, {"u": x[500 + t: 501 + t], "state": s})
        np.testing.assert_allclose(y, want[t], rtol=1e-9, atol=1e-11)
