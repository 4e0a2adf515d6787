"""The Reservoir module: Table I structure, eqs. (2)-(5), protocol, seeds, stacking, validation."""

import io
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrc.reservoir.network import CONNECTIONS, TABLE_I_INIT_RANGE, TABLE_I_SPARSENESS, Reservoir
from torchrc.reservoir.online import train_online

DEFAULT_OFFSETS = torch.tensor([[0.05, 0.0, 0.0], [0.05, 0.0, 0.0]])


def blocks(res):
    """(rows, cols) slices of each connection block in ``res.weight`` (layout of the docstring)."""
    R, O, N = res.n_inputs, res.n_outputs, res.n_neurons
    rows = {"output": slice(0, O), "reservoir": slice(O, N)}
    cols = {"input": slice(0, R), "output": slice(R, R + O), "reservoir": slice(R + O, R + N)}
    out = {}
    for name in CONNECTIONS:
        pre, post = name.split("_")
        out[name] = (rows[post], cols[pre])
    return out


def check_structure(res):
    for k in range(res.n_networks):
        for name, (r, c) in blocks(res).items():
            m = res.mask[k, r, c]
            w = res.weight[k, r, c]
            n = m.numel()
            assert int(m.sum()) == round(res.sparseness[name] * n), name
            assert torch.all(w[~m] == 0), name
            assert torch.all(w.abs() <= res.init_range[name]), name
            if m.sum() > 3 and res.init_range[name] > 0:
                assert torch.all(w[m] != 0), name


def test_table_one_defaults():
    res = Reservoir.paper()
    assert (res.n_inputs, res.n_outputs, res.n_reservoir, res.n_neurons) == (12, 15, 500, 515)
    assert res.weight.shape == (1, 515, 527) and res.mask.dtype == torch.bool
    assert res.W_in.shape == (1, 515, 12) and res.W_net.shape == (1, 515, 515)
    assert res.sparseness == TABLE_I_SPARSENESS and res.init_range == TABLE_I_INIT_RANGE
    assert (
        TABLE_I_SPARSENESS["input_output"] == 1.0
        and TABLE_I_SPARSENESS["reservoir_reservoir"] == 0.02
    )
    check_structure(res)
    assert not res.mask[:, :15, 12:27].any()  # no output -> output connections (not in Table I)
    assert torch.all(res.gain == 1) and torch.all(res.bias == 0)
    assert res.settle_steps == 30 and res.state_range == 0.1
    assert not res.weight.requires_grad


@settings(max_examples=25, deadline=None)
@given(
    R=st.integers(1, 5),
    O=st.integers(1, 4),
    M=st.integers(1, 12),
    p=st.lists(st.sampled_from([0.0, 0.1, 0.37, 0.5, 1.0]), min_size=6, max_size=6),
    r=st.one_of(st.just(0.0), st.floats(1e-3, 2.0)),
    seed=st.integers(0, 2**31 - 1),
)
def test_structure_for_any_config(R, O, M, p, r, seed):
    res = Reservoir.paper(
        R,
        O,
        M,
        sparseness=dict(zip(CONNECTIONS, p)),
        init_range={k: r for k in CONNECTIONS},
        seed=seed,
    )
    check_structure(res)
    again = Reservoir.paper(
        R,
        O,
        M,
        sparseness=dict(zip(CONNECTIONS, p)),
        init_range={k: r for k in CONNECTIONS},
        seed=seed,
    )
    assert torch.equal(res.weight, again.weight) and torch.equal(res.mask, again.mask)


def np_simulate(res, x0, u):
    """Eqs. (2)-(5) in numpy from W_in, W_net, a, b: x0 (B, N), u (T, B, R) -> outputs (T, B, O)."""
    W_in, W_net = res.W_in[0].double().numpy(), res.W_net[0].double().numpy()
    a, b = res.gain[0].double().numpy(), res.bias[0].double().numpy()
    O = res.n_outputs
    x = x0.astype(np.float64)
    outs = []
    for u_k in u:
        y = np.concatenate([x[:, :O], 1.0 / (1.0 + np.exp(-a * x[:, O:] - b))], axis=1)  # (3), (4)
        x = y @ W_net.T + u_k @ W_in.T  # (2)
        outs.append(x[:, :O])  # (5): the first O activations are q_hat
    return np.stack(outs)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_forward_follows_equations_2_to_5(dtype):
    res = Reservoir.paper(3, 2, 20, seed=4, init_range={k: 0.6 for k in CONNECTIONS}).to(dtype)
    g = torch.Generator().manual_seed(0)
    res.gain.uniform_(0.5, 2.0, generator=g)
    res.bias.uniform_(-0.5, 0.5, generator=g)
    u = torch.rand(15, 2, 3, generator=g, dtype=dtype) * 2 - 1
    x0 = res.reset_state(batch=2)[0].double().numpy()
    q = res(u)
    assert q.shape == (15, 2, 2) and q.dtype == dtype
    ref = np_simulate(res, x0, u.double().numpy())
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    np.testing.assert_allclose(q.double().numpy(), ref, rtol=tol, atol=tol)


def test_step_shapes_and_state():
    res = Reservoir.paper(3, 2, 10, seed=0)
    assert res.x is None and res.last_step is None
    q = res.step(torch.zeros(3))  # auto reset, B = 1
    assert q.shape == (2,) and res.x.shape == (1, 1, 12) and res.y.shape == (1, 1, 12)
    assert torch.equal(res.x[..., :2], res.y[..., :2])  # linear outputs: y = x
    res.reset_state(batch=4)
    assert res.step(torch.zeros(4, 3)).shape == (4, 2)
    assert res(torch.zeros(7, 4, 3)).shape == (7, 4, 2)
    x = res.reset_state(batch=1)
    assert x.abs().max() <= res.state_range
    assert res(torch.zeros(5, 3)).shape == (5, 2)


def test_reset_state_distribution():
    res = Reservoir.paper(2, 3, 200, seed=0, state_range=0.5)
    x = res.reset_state(batch=50)
    assert x.shape == (1, 50, 203)
    assert x.abs().max() <= 0.5 and x.min() < -0.45 and x.max() > 0.45
    assert abs(float(x.mean())) < 0.01 and float(x.std()) == pytest.approx(
        0.5 / math.sqrt(3), rel=0.02
    )
    assert not torch.equal(x, res.reset_state(batch=50))  # a fresh random state every reset


def test_predict_protocol():
    res = Reservoir.paper(seed=0, n_reservoir=50)
    T = 6
    targets = torch.rand(T, 2, 3, dtype=torch.float64)
    q = res.predict(targets, DEFAULT_OFFSETS)
    assert q.shape == (T, 15) and q.dtype == torch.float32 and not q.requires_grad
    assert torch.equal(q, res.predict(targets.numpy(), DEFAULT_OFFSETS.numpy()))  # deterministic
    # by hand: fixed reset, settle on the first sample, one step per sample
    u = torch.cat([DEFAULT_OFFSETS.reshape(1, 6).expand(T, 6), targets.reshape(T, 6).float()], 1)
    res.reset_state(1, generator=torch.Generator().manual_seed(res.predict_seed))
    for _ in range(res.settle_steps):
        res.step(u[0])
    ref = torch.stack([res.step(u_t) for u_t in u])
    torch.testing.assert_close(q, ref, rtol=0, atol=0)


def test_predict_leaves_the_training_state_alone():
    res = Reservoir.paper(seed=0, n_reservoir=30)
    res.reset_state(1)
    res.step(torch.ones(12))
    x, trace = res.x.clone(), res.last_step
    res.predict(torch.rand(4, 2, 3), DEFAULT_OFFSETS)
    assert torch.equal(res.x, x) and res.last_step is trace


def test_same_seed_same_network_and_generator_seed():
    a, b, c = Reservoir.paper(seed=7), Reservoir.paper(seed=7), Reservoir.paper(seed=8)
    for (n, t), t2 in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(t, t2), n
    assert not torch.equal(a.weight, c.weight)
    g = Reservoir.paper(seed=torch.Generator().manual_seed(7))
    assert torch.equal(g.weight, a.weight)
    assert torch.equal(a.reset_state(), b.reset_state())  # same reset sequence too


def small_task(T=48, R=4, O=3):
    t = torch.arange(T) * 2 * math.pi / T
    u = 0.5 * torch.stack([torch.sin((i + 1) * t + i) for i in range(R)], 1)
    d = torch.stack([0.6 * torch.cos((i + 1) * t) for i in range(O)], 1)
    return u, d


def test_state_dict_round_trip_gives_identical_predictions():
    u, d = small_task(R=12, O=15)
    res = Reservoir.paper(n_reservoir=40, seed=1)
    res.set_input_encoding(centre=0.1, scale=torch.linspace(0.5, 2.0, 12))
    train_online(res, u, d, epochs=2)
    buf = io.BytesIO()
    torch.save(res.state_dict(), buf)
    buf.seek(0)
    fresh = Reservoir.paper(n_reservoir=40, seed=99)
    fresh.load_state_dict(torch.load(buf))
    targets = torch.rand(10, 2, 3)
    assert torch.equal(
        fresh.predict(targets, DEFAULT_OFFSETS), res.predict(targets, DEFAULT_OFFSETS)
    )


def test_long_training_stays_finite():
    u, d = small_task(T=24)
    res = Reservoir.paper(4, 3, 25, seed=3)
    curve = train_online(res, u, d, epochs=50)
    assert curve.rms.shape == (50,) and curve.rms_cycles.shape == (50, 6)
    assert torch.isfinite(curve.rms_cycles).all()
    for p in res.parameters():
        assert torch.isfinite(p).all()
    assert (res.gain > 0).all()
    assert curve.rms[-1] < curve.rms_cycles[0, 0]


def test_stacked_networks_equal_each_trained_alone():
    u, d = small_task()
    seeds = [0, 1, 2]
    kw = {
        "n_inputs": 4,
        "n_outputs": 3,
        "n_reservoir": 20,
        "sparseness": {"output_output": 0.3},
        "dtype": torch.float64,
    }
    stacked = Reservoir.paper(seeds=seeds, **kw)
    assert stacked.weight.shape == (3, 23, 27) and stacked.stacked
    curve = train_online(stacked, u, d, epochs=2)
    assert curve.rms.shape == (2, 3) and curve.rms_cycles.shape == (2, 6, 3)
    torch.rand(5, 2, 3)
    for k, s in enumerate(seeds):
        alone = Reservoir.paper(seed=s, **kw)
        c = train_online(alone, u, d, epochs=2)
        torch.testing.assert_close(curve.rms_cycles[..., k], c.rms_cycles, rtol=1e-9, atol=1e-12)
        for name in ("weight", "gain", "bias"):
            torch.testing.assert_close(
                getattr(stacked, name)[k], getattr(alone, name)[0], rtol=1e-9, atol=1e-12
            )
        one = stacked.select(k)
        assert not one.stacked
        torch.testing.assert_close(one.weight, alone.weight, rtol=1e-9, atol=1e-12)
    # predict and forward of a stacked module: network dimension K
    q_seq = stacked(torch.zeros(4, 4))
    assert q_seq.shape == (4, 3, 3)


def test_stacked_predict_matches_each_network():
    kw = {"n_reservoir": 20, "dtype": torch.float64}
    stacked = Reservoir.paper(seeds=[3, 4], **kw)
    targets = torch.rand(5, 2, 3)
    q = stacked.predict(targets, DEFAULT_OFFSETS)
    assert q.shape == (2, 5, 15)
    for k, s in enumerate([3, 4]):
        torch.testing.assert_close(q[k], Reservoir.paper(seed=s, **kw).predict(targets, DEFAULT_OFFSETS))


def test_input_encoding():
    res = Reservoir.paper(3, 2, 10, seed=0)
    plain = Reservoir.paper(3, 2, 10, seed=0)
    c, s = torch.tensor([0.1, -0.2, 0.3]), torch.tensor([2.0, 0.5, 1.0])
    res.set_input_encoding(centre=c, scale=s)
    u = torch.rand(6, 3)
    res.reset_state(1, generator=torch.Generator().manual_seed(0))
    plain.reset_state(1, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(res(u), plain((u - c) / s))
    assert "input_centre" in res.state_dict() and "input_scale" in res.state_dict()
    with pytest.raises(ValueError, match="scale"):
        res.set_input_encoding(scale=torch.tensor([1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="NaN"):
        res.set_input_encoding(centre=float("nan"))


def test_to_float64_moves_state_and_everything_follows():
    res = Reservoir.paper(3, 2, 10, seed=0)
    res.reset_state(2)
    res.double()
    assert res.weight.dtype == torch.float64 and res.x.dtype == torch.float64
    assert res.mask.dtype == torch.bool
    assert res.step(torch.zeros(2, 3)).dtype == torch.float64
    u, d = small_task(T=10, R=3, O=2)
    train_online(res, u, d, epochs=1)
    assert res.weight.dtype == torch.float64


def test_bad_input_raises_clear_value_errors():
    res = Reservoir.paper(seed=0, n_reservoir=10)
    with pytest.raises(ValueError, match="12"):
        res.step(torch.zeros(11))
    with pytest.raises(ValueError, match="NaN"):
        res.step(torch.full((12,), float("nan")))
    with pytest.raises(ValueError, match="12"):
        res(torch.zeros(5, 1, 13))
    with pytest.raises(ValueError, match="NaN"):
        res(torch.tensor([[0.0] * 11 + [float("inf")]]))
    with pytest.raises(ValueError, match="target"):
        res.step(torch.zeros(12), target=torch.zeros(14))
    with pytest.raises(ValueError, match="NaN"):
        res.step(torch.zeros(12), target=torch.full((15,), float("nan")))
    with pytest.raises(ValueError, match="NaN"):
        res.predict(torch.full((3, 2, 3), float("nan")), DEFAULT_OFFSETS)
    with pytest.raises(ValueError, match="targets"):
        res.predict(torch.zeros(3, 3), DEFAULT_OFFSETS)
    res.reset_state(batch=2)
    with pytest.raises(ValueError, match="batch"):
        res.step(torch.zeros(3, 12))
    with pytest.raises(ValueError, match="batch"):
        res.reset_state(batch=0)
    with pytest.raises(ValueError, match="same number"):
        train_online(res, torch.zeros(5, 12), torch.zeros(4, 15), epochs=1)
    with pytest.raises(ValueError, match="u"):
        train_online(res, torch.zeros(5, 10), torch.zeros(5, 15), epochs=1)
    with pytest.raises(ValueError, match="unknown sparseness"):
        Reservoir.paper(sparseness={"input_hidden": 0.1})
    with pytest.raises(ValueError, match="sparseness"):
        Reservoir.paper(sparseness={"input_output": 1.5})
    with pytest.raises(ValueError, match="n_reservoir"):
        Reservoir.paper(n_reservoir=0)
    with pytest.raises(ValueError, match="stacked"):
        res.step(torch.zeros(1, 2, 12))


def test_reset_state_x0_and_replayed_predict_start():
    # predict_sequence replays the draw of a fresh predict_seed generator: the same answer as a
    # reset drawn anew, every time, and it does not write into the replayed start
    from torchrc.reservoir import Reservoir

    net = Reservoir.paper(4, 2, 30, seed=3, settle_steps=5, dtype=torch.float64)
    u = torch.randn(12, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    a = net.predict_sequence(u)
    b = net.predict_sequence(u)
    assert torch.equal(a, b)
    gen = torch.Generator().manual_seed(net.predict_seed)
    net.reset_state(1, generator=[gen])
    x0 = net.x.clone()
    with torch.no_grad():
        net.run_encoded(net.encode(u[:1]).unsqueeze(1).expand(5, 1, 4))
        c = net.run_encoded(net.encode(u).unsqueeze(1))[:, 0, 0]
    assert torch.equal(a, c)
    net.reset_state(1, x0=x0)
    assert torch.equal(net.x, x0) and net.x.data_ptr() != x0.data_ptr()
    with pytest.raises(ValueError, match="x0 must have shape"):
        net.reset_state(2, x0=x0)
    with pytest.raises(ValueError, match="x0 contains NaN"):
        net.reset_state(1, x0=torch.full_like(x0, float("nan")))
