"""Reservoir computing: the general reservoir's knobs, its native route, run and generate."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

import torchrc
from torchrc.errors import ReservoirConfigError, TorchrcError

F64 = torch.float64


def _net(native=True, **kw):
    base = dict(n_inputs=2, n_outputs=2, n_reservoir=30, seed=3, dtype=F64, native=native)
    return torchrc.Reservoir(**{**base, **kw})


def test_spectral_radius_is_scaled_and_reported():
    net = torchrc.Reservoir(1, 1, 80, spectral_radius=1.3, connectivity=0.2, seed=1, dtype=F64)
    R, O = 1, 1
    w = net.weight[0, O:, R + O:].numpy()
    assert np.abs(np.linalg.eigvals(w)).max() == pytest.approx(1.3, rel=1e-10)
    assert float(net.effective_spectral_radius()) == pytest.approx(1.3, rel=1e-10)
    leaky = torchrc.Reservoir(1, 1, 80, spectral_radius=1.3, leak_rate=0.3, seed=1, dtype=F64)
    w = leaky.weight[0, O:, R + O:].numpy()
    ref = np.abs(np.linalg.eigvals(0.3 * w + 0.7 * np.eye(80))).max()
    assert float(leaky.effective_spectral_radius()) == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("kw", [dict(spectral_radius=0.0), dict(spectral_radius=float("inf")),
                                dict(spectral_radius=float("nan")), dict(leak_rate=0.0),
                                dict(leak_rate=1.5), dict(activation="relu"),
                                dict(connectivity=0.0), dict(input_scaling=-1.0),
                                dict(readout="sideways"), dict(state_init="ones")])
def test_bad_knobs_raise_naming_them(kw):
    with pytest.raises(ReservoirConfigError, match=next(iter(kw))):
        _net(**kw)
    assert issubclass(ReservoirConfigError, (TorchrcError, ValueError))


def test_radius_of_a_matrix_without_cycles_cannot_be_scaled():
    with pytest.raises(ReservoirConfigError, match="spectral radius 0"):
        torchrc.Reservoir(1, 1, 5, connectivity=0.04, seed=0)


def test_paper_preset_is_the_table_i_network():
    a = torchrc.Reservoir.paper(12, 15, 60, seed=4)
    assert a.config.paper_form and a.out_bias is None
    assert a.sparseness == torchrc.reservoir.TABLE_I_SPARSENESS
    assert a.init_range == torchrc.reservoir.TABLE_I_INIT_RANGE
    x = a.reset_state(1)
    assert x.abs().max() > 0  # random resets, as the paper's epochs


def test_reset_state_modes():
    net = _net()
    assert net.reset_state(2).abs().max() == 0  # zeros by default
    x = net.reset_state(1, mode="random")
    assert 0 < x.abs().max() <= net.state_range
    x0 = torch.full((1, 1, net.n_neurons), 0.05, dtype=F64)
    net.reset_state(1, x0=x0)
    assert torch.equal(net.y[0, 0, net.n_outputs:], x0[0, 0, net.n_outputs:])
    with pytest.raises(ValueError, match="mode"):
        net.reset_state(1, mode="ones")


# Table: every form of the general step, the torch reference against the native route.
CASES = list(itertools.product(["tanh", "logistic", "identity"], [1.0, 0.4], ["after", "before"],
                               [False, True], [1, 3]))


@pytest.mark.parametrize("act,leak,readout,feedback,batch", CASES)
def test_native_run_matches_torch_reference(act, leak, readout, feedback, batch):
    kw = dict(activation=act, leak_rate=leak, readout=readout, feedback=feedback, bias=0.3,
              spectral_radius=0.8 if act != "identity" else 0.5,
              readout_bias=readout == "after")
    fast, ref = _net(True, **kw), _net(False, **kw)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():  # a nonzero readout so that outputs and feedback matter
        for n in (fast, ref):
            n.weight[:, :2] = torch.randn(1, 2, n.weight.shape[2], generator=g, dtype=F64) * 0.1
            g.manual_seed(0)
            n.weight.mul_(n.mask)
            if n.out_bias is not None:
                n.out_bias.fill_(0.2)
    u = torch.randn(40, batch, 2, generator=g, dtype=F64)
    u = u[:, 0] if batch == 1 else u
    s_fast, s_ref = fast.run(u), ref.run(u)
    assert fast.general_plan() is not None and ref.general_plan() is None
    torch.testing.assert_close(s_fast, s_ref, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(fast.last_step.out, ref.last_step.out, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(fast.last_step.pre, ref.last_step.pre, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(fast.last_step.x_res, ref.last_step.x_res, rtol=1e-12, atol=1e-12)
    # the per-sample public step takes the same route
    a, b = fast.step(u[0]), ref.step(u[0])
    torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, F64])
@pytest.mark.parametrize("act,leak", [("tanh", 1.0), ("logistic", 0.3)])
def test_batched_run_equals_single_runs_bitwise(act, leak, dtype):
    # B sequences stepped together (one pass over the weights per step) give each sequence
    # exactly the numbers of its own B = 1 run
    kw = dict(activation=act, leak_rate=leak, bias=0.3, readout_inputs=True)
    net = torchrc.Reservoir(2, 2, 30, seed=3, dtype=dtype, **kw)
    with torch.no_grad():
        net.weight[:, :2] = torch.randn(1, 2, net.weight.shape[2], dtype=dtype) * 0.1
        net.weight.mul_(net.mask)
    u = torch.randn(25, 3, 2, dtype=dtype)
    states = net.run(u, reset=True)
    out = net.last_step.out.clone()
    for b in range(3):
        s = net.run(u[:, b], reset=True)
        assert torch.equal(s, states[:, b])
        assert torch.equal(net.last_step.out[0, 0], out[0, b])


def test_run_states_are_the_equations_by_hand():
    net = torchrc.Reservoir(1, 1, 10, leak_rate=0.5, bias=0.2, seed=2, dtype=F64)
    u = torch.tensor([[0.3], [-0.1], [0.7]], dtype=F64)
    s = net.run(u)
    W = net.weight[0, 1:].numpy()  # rows into the reservoir, columns [u, y_out, y]
    b = net.bias[0].numpy()
    y = np.zeros(10)
    for t in range(3):
        z = np.concatenate([u[t].numpy(), [0.0], y])
        y = 0.5 * y + 0.5 * np.tanh(W @ z + b)
        np.testing.assert_allclose(s[t].numpy(), y, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("native", [True, False])
def test_generate_feeds_outputs_back(native):
    net = _net(native, n_inputs=1, n_outputs=1)
    ro = torchrc.readouts.Ridge(1e-6)
    u = torch.sin(torch.arange(200, dtype=F64) * 0.3).unsqueeze(1)
    ro.fit(net.run(u[:-1], reset=True), u[1:], washout=20)
    net.set_readout(ro)
    net.reset_state()
    y = net.generate(5, warmup=u[:100])
    # the same by hand: step the warmup, then each output is the next input
    net.reset_state()
    for t in range(100):
        out = net.step(u[t])
    ref = [out]  # the last warm-up output predicts u[100]; then 4 closed-loop steps
    for _ in range(4):
        out = net.step(out)
        ref.append(out)
    torch.testing.assert_close(y, torch.stack(ref), rtol=1e-12, atol=1e-12)


def test_run_rejects_bad_input():
    net = _net()
    with pytest.raises(ValueError, match="NaN or inf"):
        net.run(torch.tensor([[0.0, float("nan")]]))
    with pytest.raises(ValueError, match="shape"):
        net.run(torch.zeros(5, 3))
    with pytest.raises(ValueError, match="n_inputs == n_outputs"):
        torchrc.Reservoir(2, 1, 10).generate(3, warmup=torch.zeros(4, 2))


def test_bpdc_and_gaussian_ip_on_an_echo_state_network_by_hand():
    net = torchrc.Reservoir(2, 1, 15, bias=0.1, seed=5, dtype=F64)
    bpdc = torchrc.BPDC(net, lr=0.3, eps=0.002)
    ip = torchrc.IntrinsicPlasticity(net, lr=0.01, sigma=0.3)
    assert ip.target == "gaussian"
    net.reset_state()
    u, d = torch.tensor([0.4, -0.2], dtype=F64), torch.tensor([0.5], dtype=F64)
    W0 = net.weight[0, 0].clone()
    a0, b0 = net.gain[0].clone(), net.bias[0].clone()
    out = net.step(u, target=d)
    z, x, y = net.last_step.pre[0, 0], net.last_step.x_res[0, 0], net.last_step.y_res[0, 0]
    bpdc.step()
    ip.step()
    R, O = 2, 1
    zr = z[R + O:]  # only the reservoir units reach the output (plus the bias unit)
    e = float(out[0] - d[0])
    norm = float(zr @ zr) + 1.0 + 0.002
    torch.testing.assert_close(net.weight[0, 0, R + O:], W0[R + O:] - 0.3 * e * zr / norm)
    torch.testing.assert_close(net.out_bias[0], torch.tensor([-0.3 * e / norm], dtype=F64))
    s2 = 0.09
    db = -0.01 * (-0.0 / s2 + y / s2 * (2 * s2 + 1 - y * y + 0.0 * y))
    torch.testing.assert_close(net.bias[0], b0 + db)
    torch.testing.assert_close(net.gain[0], a0 + 0.01 / a0 + x * db)


def test_ip_rules_match_the_activation():
    with pytest.raises(ValueError, match="tanh units"):
        torchrc.IntrinsicPlasticity(_net(activation="logistic"), target="gaussian")
    with pytest.raises(ValueError, match="leak_rate"):
        torchrc.IntrinsicPlasticity(_net(leak_rate=0.5))
    with pytest.raises(ValueError, match="no rule"):
        torchrc.IntrinsicPlasticity(_net(activation="identity"))
