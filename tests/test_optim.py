"""BPDC and IP: hand-computed steps, what they learn, schedulers, numerical guards."""

import math

import numpy as np
import pytest
import torch

from torchrc.optim import BPDC, IntrinsicPlasticity
from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.online import make_learners, run_epoch, train_online

R, O, M = 2, 2, 4  # tiny network of the hand-computed tests: N = 6


def tiny(seed=0, **kw):
    sp = {
        "input_output": 1.0,
        "output_output": 1.0,
        "reservoir_output": 0.5,
        "input_reservoir": 0.5,
        "output_reservoir": 0.5,
        "reservoir_reservoir": 0.5,
    }
    rng = {k: 0.5 for k in sp}
    sp.update(kw.pop("sparseness", {}))
    return Reservoir.paper(R, O, M, sparseness=sp, init_range=rng, seed=seed, dtype=torch.float64, **kw)


def fermi(x, a, b):
    return 1.0 / (1.0 + np.exp(-a * x - b))


def np_step(W, a, b, x, u):
    """Eqs. (2)-(4) in plain numpy: x (N,), u (R,) -> x(k+1), z(k)."""
    y = np.concatenate([x[:O], fermi(x[O:], a, b)])
    z = np.concatenate([u, y])
    return W @ z, z


def test_bpdc_step_equals_hand_computed_update():
    res = tiny(seed=3)
    res.gain.copy_(torch.tensor([[0.7, 1.3, 1.0, 2.0]], dtype=torch.float64))
    res.bias.copy_(torch.tensor([[0.1, -0.2, 0.3, 0.0]], dtype=torch.float64))
    lr, eps = 0.3, 0.002
    opt = BPDC(res, lr=lr, eps=eps)
    res.reset_state(1)
    x0 = res.x[0, 0].numpy().copy()
    W = torch.cat((res.W_in, res.W_net), dim=-1)[0].numpy().copy()  # (N, R+N) = [W_in | W_net]
    mask = res.mask[0].numpy().copy()
    a, b = res.gain[0].numpy(), res.bias[0].numpy()
    u1, u2 = np.array([0.4, -0.9]), np.array([-0.3, 0.6])
    d1, d2 = np.array([0.5, -0.2]), np.array([0.1, 0.8])
    res.step(torch.tensor(u1), target=torch.tensor(d1))
    res.step(torch.tensor(u2), target=torch.tensor(d2))
    loss = opt.step()

    # by hand, from the formula (Steil 2004, dt = 1)
    x1, _ = np_step(W, a, b, x0, u1)
    x2, z1 = np_step(W, a, b, x1, u2)
    e1, e2 = x1[:O] - d1, x2[:O] - d2
    w_oo = W[:O, R : R + O]  # output -> output weights w_is
    gamma = w_oo @ e1 - e2  # sum_s w_is f'(x_s(k)) e_s(k) - e_i(k+1), f' = 1 (linear outputs)
    wired = mask[:O].any(axis=0)  # presynaptic units with a connection into an output
    norm = np.sum(z1[wired] ** 2)
    dW = np.zeros_like(W)
    dW[:O] = lr / (norm + eps) * np.outer(gamma, z1) * mask[:O]
    new_W = torch.cat((res.W_in, res.W_net), dim=-1)[0].numpy()
    assert np.abs(dW).max() > 1e-3  # the step is not trivially zero
    np.testing.assert_allclose(new_W, W + dW, rtol=1e-12, atol=1e-14)
    assert float(loss) == pytest.approx(np.mean(e2**2), rel=1e-12)
    assert not np.all(mask[:O])  # the test covers absent connections ...
    assert np.all(new_W[:O][~mask[:O]] == 0)  # ... and they stay exactly zero


def test_bpdc_step_reduces_the_error_of_that_step():
    """Sign check: re-running the step with the new weights shrinks each output error by exactly
    (1 - eta s_i / (||z||^2 + eps)), s_i = sum_j m_ij z_j^2 (linear outputs, gamma = -e)."""
    res = Reservoir.paper(3, 4, 40, seed=1, dtype=torch.float64)
    opt = BPDC(res, lr=0.25, eps=0.002)
    res.reset_state(1)
    d = torch.tensor([[0.3, -0.4, 0.8, 0.1]], dtype=torch.float64)
    res.step(torch.tensor([[0.5, -0.2, 0.1]]), target=d)
    z, e = res.last_step.pre[0, 0], res.last_step.err[0, 0]
    opt.step()
    e_new = res.w_out[0] @ z - d[0]
    m = res.mask_out[0].double()
    norm = (z**2 * m.any(0)).sum()
    factor = 1 - 0.25 * (m @ z**2) / (norm + 0.002)
    torch.testing.assert_close(e_new, e * factor, rtol=1e-12, atol=1e-14)
    assert torch.all(e_new.abs() < e.abs())


def test_absent_connections_stay_zero_and_fixed_weights_stay_fixed():
    res = Reservoir.paper(3, 4, 30, seed=5, sparseness={"output_output": 0.5})
    w0 = res.weight.clone()
    T = 40
    t = torch.arange(T) * 2 * math.pi / T
    u = torch.stack([torch.sin(t), torch.cos(t), torch.sin(2 * t)], 1)
    d = torch.stack([torch.cos(t), torch.sin(3 * t), 0.5 * t / t.max(), torch.cos(2 * t)], 1)
    train_online(res, u, d, epochs=5)
    assert torch.all(res.weight[~res.mask] == 0)
    assert torch.equal(res.w_res, w0[:, 4:])  # nothing into the reservoir changed
    assert not torch.equal(res.w_out, w0[:, :4])


def test_bpdc_alone_learns_a_static_map():
    T = 128
    t = torch.arange(T) * 2 * math.pi / T
    u = 0.5 * torch.stack([torch.sin(t), torch.cos(t), torch.sin(2 * t + 1), torch.cos(3 * t)], 1)
    A = torch.tensor([[1.0, -0.5, 0.3, 0.2], [0.2, 0.8, -0.6, 0.1], [-0.7, 0.1, 0.4, 0.9]])
    d = torch.tanh(u @ A.T)
    res = Reservoir.paper(4, 3, 60, seed=1)
    curve = train_online(res, u, d, epochs=10, ip_lr=None)
    initial = curve.rms_cycles[0, 0]  # first (washout) cycle, before any learning
    assert curve.rms[-1] < initial / 10
    assert torch.all(curve.rms[1:] <= curve.rms[:-1] * 1.01)  # falls (almost) monotonically
    q = res.forward(u)  # and the learned map holds free-running
    assert (q - d).square().mean().sqrt() < initial / 5


def test_ip_drives_mean_activity_to_mu():
    res = Reservoir.paper(3, 2, 100, seed=2)
    ip = IntrinsicPlasticity(res, lr=0.01, mu=0.1)
    g = torch.Generator().manual_seed(0)
    res.reset_state(1)
    means = []
    for _ in range(4000):
        res.step(torch.rand(3, generator=g) * 2 - 1)  # stationary random input
        ip.step()
        means.append(res.last_step.y_res.mean())
    means = torch.stack(means)
    assert means[:10].mean() > 0.3  # Fermi neurons start near 0.5
    assert abs(means[-1000:].mean() - 0.1) < 0.02
    assert torch.isfinite(res.gain).all() and (res.gain > 0).all()


def test_ip_step_equals_hand_computed_update():
    res = tiny(seed=1)
    ip = IntrinsicPlasticity(res, lr=0.05, mu=0.2)
    res.reset_state(1)
    res.step(torch.tensor([0.3, -0.7]))
    x = res.last_step.x_res[0, 0].numpy().copy()
    a, b = res.gain[0].numpy().copy(), res.bias[0].numpy().copy()
    ip.step()
    y = fermi(x, a, b)
    db = 0.05 * (1 - (2 + 1 / 0.2) * y + y**2 / 0.2)
    da = 0.05 / a + x * db
    np.testing.assert_allclose(res.bias[0].numpy(), b + db, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res.gain[0].numpy(), a + da, rtol=1e-12, atol=1e-15)


def test_ip_keeps_gain_positive_and_finite_under_extreme_input():
    res = Reservoir.paper(2, 1, 20, seed=0, init_range={"input_reservoir": 50.0})
    ip = IntrinsicPlasticity(res, lr=1.0, a_min=1e-3, a_max=10.0)
    res.reset_state(1)
    g = torch.Generator().manual_seed(1)
    for _ in range(300):
        res.step((torch.rand(2, generator=g) * 2 - 1) * 100)
        ip.step()
    assert torch.isfinite(res.gain).all() and torch.isfinite(res.bias).all()
    assert (res.gain >= 1e-3).all() and (res.gain <= 10.0).all()


def test_schedulers_drive_lr_from_start_to_end():
    res = Reservoir.paper(2, 2, 10, seed=0)
    T, epochs = 8, 3
    u, d = torch.rand(T, 2), torch.rand(T, 2)
    total = epochs * 5 * T
    bpdc, ip, scheds = make_learners(res, total, bpdc_lr=(0.25, 0.001), ip_lr=(0.025, 0.0001))
    seen = []
    bpdc.register_step_post_hook(lambda opt, *_: seen.append(opt.param_groups[0]["lr"]))
    for _ in range(epochs):
        run_epoch(res, u, d, bpdc, ip, scheds)
    assert len(seen) == total  # a step hook forces the public step() every time
    assert seen[0] == pytest.approx(0.25) and seen[-1] == pytest.approx(0.001)
    assert ip.param_groups[0]["lr"] == pytest.approx(0.0001 * (0.0001 / 0.025) ** (1 / (total - 1)))
    assert isinstance(scheds[0], torch.optim.lr_scheduler.ExponentialLR)


def test_optimizer_call_order_errors():
    res = Reservoir.paper(2, 2, 10, seed=0)
    bpdc, ip = BPDC(res), IntrinsicPlasticity(res)
    with pytest.raises(RuntimeError, match="target"):
        bpdc.step()
    res.step(torch.zeros(2))
    with pytest.raises(RuntimeError, match="target"):
        bpdc.step()  # a step without target records no error
    ip.step()
    with pytest.raises(RuntimeError, match="twice"):
        ip.step()
    res.step(torch.zeros(2), target=torch.zeros(2))
    loss = bpdc.step()
    assert loss.ndim == 0
    with pytest.raises(RuntimeError, match="twice"):
        bpdc.step()
    with pytest.raises(ValueError, match="learning rate"):
        BPDC(res, lr=-1)
    with pytest.raises(ValueError, match="mu"):
        IntrinsicPlasticity(res, mu=1.5)


def test_closure_runs_the_network_step():
    res = Reservoir.paper(2, 2, 10, seed=0)
    res.reset_state(1)
    bpdc = BPDC(res)
    loss = bpdc.step(lambda: res.step(torch.ones(2), target=torch.zeros(2)))
    assert float(loss) == pytest.approx(res.last_step.err.square().mean().item())
    assert bpdc.state[res.weight]["step"] == 1


def test_optimizer_and_scheduler_state_round_trip_resumes_training():
    u, d = torch.rand(8, 2), torch.rand(8, 2)
    res = Reservoir.paper(2, 2, 10, seed=0)
    bpdc, ip, scheds = make_learners(res, 4 * 5 * 8)
    for _ in range(2):
        run_epoch(res, u, d, bpdc, ip, scheds)
    saved = [o.state_dict() for o in (bpdc, ip, *scheds)]
    fresh = Reservoir.paper(2, 2, 10, seed=1)
    fresh.load_state_dict(res.state_dict())
    bpdc2, ip2, scheds2 = make_learners(fresh, 4 * 5 * 8)
    for obj, sd in zip((bpdc2, ip2, *scheds2), saved):
        obj.load_state_dict(sd)
    assert bpdc2.param_groups[0]["lr"] == pytest.approx(bpdc.param_groups[0]["lr"])
    assert bpdc2.state[fresh.weight]["step"] == 2 * 5 * 8
    rms = run_epoch(fresh, u, d, bpdc2, ip2, scheds2)  # resumes without "called twice" errors
    assert torch.isfinite(rms).all()
