"""The reservoir's native settle + query (``Reservoir.settle_query``) and the reservoir model's
native guess (``torchrc.hybrid.reservoir_guess``) equal the torch route (``predict_sequence``,
``predict_u``) to 1e-12 in float64; ``HybridIK(reservoir)`` answers as with the torch guess."""

import copy

import numpy as np
import pytest
import torch
from reservoir_task import needs_native  # tests/reservoir_task.py

import torchrc
from torchrc.hybrid import HybridIK
from torchrc.hybrid.guess import native_guess
from torchrc.hybrid.reservoir_guess import ReservoirGuess
from torchrc.models import ReservoirIK
from torchrc.reservoir.network import Reservoir

F64 = torch.float64
TOL = {"rtol": 1e-12, "atol": 1e-12}


def inputs(n, R=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [0.3 * torch.randn(R, generator=g, dtype=F64) for _ in range(n)]


@needs_native
@pytest.mark.parametrize("kw", [{"seed": 0}, {"seeds": [1, 2]},
                                {"seed": 3, "sparseness": {"output_output": 0.3}}])
@pytest.mark.parametrize("steps", [None, 0, 4])
def test_settle_query_equals_predict_sequence(kw, steps):
    net = Reservoir.paper(12, 7, 60, dtype=F64, settle_steps=9, **kw)
    with torch.no_grad():   # a trained-like output layer (the untrained one is all zeros)
        net.weight[:, :7].normal_(0, 0.3, generator=torch.Generator().manual_seed(5))
        net.weight[:, :7] *= net.mask[:, :7]
    net.reset_state(generator=torch.Generator().manual_seed(1))
    net.step(inputs(1)[0])
    x_before = net.state.x_out.clone()
    if steps is not None:
        ref = Reservoir.paper(12, 7, 60, dtype=F64, settle_steps=steps, **kw)
        ref.load_state_dict(net.state_dict())
    else:
        ref = net
    for u in inputs(3):
        a = net.settle_query(u.numpy(), steps)
        b = ref.predict_sequence(u[None])
        b = b[:, 0] if net.stacked else b[0]
        assert a.shape == tuple(b.shape) and a.dtype == np.float64
        torch.testing.assert_close(torch.from_numpy(a), b, **TOL)
    assert net.state.x_out.equal(x_before)  # the running state untouched


@needs_native
def test_settle_query_reads_the_live_weights_and_refuses_bad_input():
    net = Reservoir.paper(12, 7, 60, dtype=F64, seed=0)
    u = inputs(1)[0]
    with torch.no_grad():
        net.weight[:, :7].add_(0.2 * net.mask[:, :7])   # an in-place change (as BPDC makes)
        net.gain.mul_(1.5)
    torch.testing.assert_close(torch.from_numpy(net.settle_query(u.numpy())),
                               net.predict_sequence(u[None])[0], **TOL)
    net.predict_seed = 11          # another fixed start: followed
    torch.testing.assert_close(torch.from_numpy(net.settle_query(u.numpy())),
                               net.predict_sequence(u[None])[0], **TOL)
    copy.deepcopy(net)             # nothing unpicklable left on the module
    with pytest.raises(ValueError, match="u contains NaN or inf"):
        net.settle_query(np.full(12, np.nan))
    with pytest.raises(ValueError, match=r"u must be \(12,\)"):
        net.settle_query(np.zeros(11))
    with pytest.raises(ValueError, match="steps must be an int >= 0"):
        net.settle_query(u.numpy(), -1)
    with torch.no_grad():
        net.weight[0, 0, 12 + 7 + 3] = float("inf")
        net.mask[0, 0, 12 + 7 + 3] = True
    with pytest.raises(FloatingPointError, match="non-finite"):
        net.settle_query(u.numpy())
    assert Reservoir.paper(12, 7, 60, dtype=F64, native=False).settle_query(u.numpy()) is None


def model(seed=0):
    m = ReservoirIK("asimo", n_reservoir=60, seed=seed).double().eval()
    res = m.reservoir
    with torch.no_grad():   # small joint angles around zero: a trained-like answer
        res.weight[:, :res.n_outputs].normal_(0, 0.05, generator=torch.Generator().manual_seed(2))
        res.weight[:, :res.n_outputs] *= res.mask[:, :res.n_outputs]
    return m


@needs_native
def test_reservoir_guess_equals_predict_u():
    m = model()
    g = native_guess(m)
    assert isinstance(g, ReservoirGuess) and g.cold
    gen = torch.Generator().manual_seed(4)
    for _ in range(3):
        x = 0.4 * torch.randn(2, 3, generator=gen, dtype=F64)
        d = 0.1 * torch.randn(2, 3, generator=gen, dtype=F64)
        u = torch.cat([d.reshape(6), x.reshape(6)])[None]
        with torch.no_grad():
            ref = m.predict_u(u)[0]
        q = g(x.numpy(), d.numpy())
        assert q.dtype == np.float64 and q.shape == (m.n_joints,)
        torch.testing.assert_close(torch.from_numpy(q), ref, **TOL)
        q5 = ReservoirGuess(m, settle_steps=5)(x.numpy(), d.numpy())
        m.reservoir.settle_steps, keep = 5, m.reservoir.settle_steps
        with torch.no_grad():
            torch.testing.assert_close(torch.from_numpy(q5), m.predict_u(u)[0], **TOL)
        m.reservoir.settle_steps = keep
    nan = np.full((2, 3), np.nan)
    with pytest.raises(ValueError, match="targets contains NaN or inf"):
        g(nan, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="offsets contains NaN or inf"):
        g(np.zeros((2, 3)), nan)
    with pytest.raises(ValueError, match="settle_steps must be an int >= 0"):
        ReservoirGuess(m, settle_steps=-2)
    assert native_guess(m.train()) is None  # training mode: asked through torch


@needs_native
def test_hybrid_solve_with_the_native_reservoir_guess_equals_the_torch_guess(monkeypatch):
    rb = torchrc.load_robot("asimo")
    m = model()
    q_def = torchrc.WholeBodyController(rb).default_posture
    d = torch.tensor([[0.05, 0, 0], [0.05, 0, 0]], dtype=F64)
    xs = [rb.tool_tips(q_def + 0.1 * torch.randn(rb.dof, generator=torch.Generator()
                                                 .manual_seed(k), dtype=F64), d)
          for k in range(3)]
    nat, ref = HybridIK(m, rb, steps=10, tol=1e-6), HybridIK(m, rb, steps=10, tol=1e-6)
    monkeypatch.setattr(ref, "_native_start", lambda: None)   # the torch guess
    for x in xs:
        a, b = nat.solve(x, d), ref.solve(x, d)
        assert (a - b).abs().max() <= 1e-9 and torch.equal(nat.last_steps, ref.last_steps)
    # a stream keeps stepping the network from its state (the cold guess is not used there)
    nat.reset()
    ref.reset()
    for x in xs:
        a, b = nat.step(x, d), ref.step(x, d)
        assert (a - b).abs().max() <= 1e-9 and torch.equal(nat.last_steps, ref.last_steps)


@needs_native
def test_guess_settle_steps_reach_the_native_guess(monkeypatch):
    """``HybridIK(model, guess_settle_steps=s).solve`` = the torch guess of a reservoir that
    settles s steps, refined the same way."""
    rb = torchrc.load_robot("asimo")
    m = model()
    d = torch.tensor([[0.05, 0, 0], [0.05, 0, 0]], dtype=F64)
    q_def = torchrc.WholeBodyController(rb).default_posture
    x = rb.tool_tips(q_def + 0.1, d)
    nat = HybridIK(m, rb, steps=10, tol=1e-6, guess_settle_steps=3)
    a = nat.solve(x, d)
    ref = HybridIK(m, rb, steps=10, tol=1e-6)
    monkeypatch.setattr(ref, "_native_start", lambda: None)   # the torch guess
    keep, m.reservoir.settle_steps = m.reservoir.settle_steps, 3
    b = ref.solve(x, d)
    m.reservoir.settle_steps = keep
    assert (a - b).abs().max() <= 1e-9 and torch.equal(nat.last_steps, ref.last_steps)
    nat.guess_settle_steps = None          # changed later: followed (the model's own again)
    c, c_steps = nat.solve(x, d), nat.last_steps
    d_ = ref.solve(x, d)
    assert (c - d_).abs().max() <= 1e-9 and torch.equal(c_steps, ref.last_steps)
    assert (a - c).abs().max() > 1e-9                      # the settling steps did matter
    with pytest.raises(ValueError, match="guess_settle_steps must be an int >= 0"):
        HybridIK(m, rb, guess_settle_steps=-1)
