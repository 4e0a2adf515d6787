"""``ControlLoop``: the controller's step fed back in place, against ``ctrl.step`` itself (the
same route bitwise, the torch route to 1e-12), its inputs, its errors, autograd's view of it."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import torchrc
from torchrc.robot import ControlLoop

F64, F32 = torch.float64, torch.float32
_ROBOTS: dict = {}


def robot_of(name, dtype=F64):
    if (name, dtype) not in _ROBOTS:
        rb = torchrc.load_robot(name, dtype=dtype)
        _ROBOTS[name, dtype] = (rb, torchrc.WholeBodyController(rb, backend="torch"),
                                torchrc.WholeBodyController(rb, backend="native"))
    return _ROBOTS[name, dtype]


def stream(rb, ctrl, B, T, seed):
    """q0 (B, n), offsets (B, 2, 3) and T targets (B, 2, 3) moving away from q0's tips."""
    g = torch.Generator().manual_seed(seed)
    q0 = (ctrl.default_posture + 0.2 * torch.randn(B, rb.dof, generator=g, dtype=F64)
          .to(rb.dtype)).clamp(rb.lower, rb.upper)
    d = 0.1 * torch.randn(B, 2, 3, generator=g, dtype=F64).to(rb.dtype)
    x0 = rb.tool_tips(q0, d)
    drift = 0.03 * torch.randn(B, 2, 3, generator=g, dtype=F64).to(rb.dtype)
    xs = [x0 + drift * (t + 1) / T for t in range(T)]
    return q0, d, xs


def iterate(ctrl, q0, d, xs):
    q, out = q0, []
    for x in xs:
        s = ctrl.step(q, x, d)
        out.append(tuple(t.clone() for t in s))
        q = s.q
    return out


@pytest.mark.parametrize("name", ["asimo", "talos"])
@pytest.mark.parametrize("B", [1, 3])
def test_the_loop_is_the_controllers_step_fed_back(name, B):
    rb, ref, nat = robot_of(name)
    q0, d, xs = stream(rb, nat, B, 12, seed=B)
    want = iterate(nat, q0, d, xs)
    loop = ControlLoop(nat, q0, d)
    assert loop._native is not None   # the compiled lane
    q_id = loop.q
    for x, w in zip(xs, want):
        s = loop.step(x)
        assert s is loop.result and s.q is q_id
        assert all(torch.equal(a, b) for a, b in zip(s, w))
    # the torch route of the controller (independent code) agrees to float rounding
    torch_loop = ControlLoop(ref, q0, d)
    for x, w in zip(xs, want):
        s = torch_loop.step(x)
        assert all(torch.allclose(a, b, rtol=0, atol=1e-12) for a, b in zip(s, w))


def test_inputs_in_any_form_give_the_same_step():
    rb, _, nat = robot_of("asimo")
    q0, d, xs = stream(rb, nat, 1, 3, seed=5)
    want = iterate(nat, q0, d, xs)
    forms = {"plain": lambda x: x, "(2, 3)": lambda x: x[0], "numpy": lambda x: x.numpy(),
             "list": lambda x: x[0].tolist(),
             "transposed view": lambda x: x.transpose(1, 2).contiguous().transpose(1, 2),
             "strided view": lambda x: torch.stack([x, x], -1)[..., 0],
             "negative bit": lambda x: torch._neg_view(-x)}
    assert forms["negative bit"](xs[0]).is_neg()
    for form, f in forms.items():
        loop = ControlLoop(nat, q0[0].numpy(), d[0].tolist())
        for x, w in zip(xs, want):
            s = loop.step(f(x.clone()))
            assert all(torch.equal(a, b) for a, b in zip(s, w)), form
    # offsets of one step, and written into loop.offsets: the same as ctrl.step with them
    d2 = d + 0.02
    loop = ControlLoop(nat, q0, d)
    s = loop.step(xs[0], d2)
    w = nat.step(q0, xs[0], d2)
    assert all(torch.equal(a, b) for a, b in zip(s, w))
    loop.offsets.copy_(d2)
    w = nat.step(w.q, xs[1], d2)
    assert all(torch.equal(a, b) for a, b in zip(loop.step(xs[1]), w))


def test_task_parameters_are_read_live():
    rb, _, _ = robot_of("asimo")
    ctrl = torchrc.WholeBodyController(rb, backend="native")
    plain = torchrc.WholeBodyController(rb, backend="native")
    changed = torchrc.WholeBodyController(rb, backend="native")
    changed.tool_tips.damping = 0.2
    q0, d, xs = stream(rb, ctrl, 2, 3, seed=9)
    xs = [x + 0.2 for x in xs]              # far: the damping matters
    loop = ControlLoop(ctrl, q0, d)
    loop.step(xs[0])
    ctrl.tool_tips.damping = 0.2            # an attribute assignment (Task.edits)
    q = loop.q.clone()
    got = loop.step(xs[1])                  # before any other call on ctrl
    want = changed.step(q, xs[1], d)
    assert all(torch.equal(a, b) for a, b in zip(got, want))
    assert not torch.equal(want.q, plain.step(q, xs[1], d).q)


@pytest.mark.parametrize("backend", ["native", "torch"])
def test_bad_input_is_named_and_changes_nothing(backend):
    rb, ref, nat = robot_of("asimo")
    ctrl = nat if backend == "native" else ref
    q0, d, xs = stream(rb, ctrl, 2, 1, seed=3)
    loop = ControlLoop(ctrl, q0, d)
    loop.step(xs[0])
    before = [t.clone() for t in loop.result]
    bad = xs[0].clone()
    bad[1, 0, 2] = float("nan")
    with pytest.raises(ValueError, match="targets contains NaN or inf"):
        loop.step(bad)
    with pytest.raises(ValueError, match="targets contains NaN or inf"):
        loop.step(bad.numpy())
    with pytest.raises(ValueError, match="offsets contains NaN or inf"):
        loop.step(xs[0], torch.full_like(d, float("inf")))
    with pytest.raises(ValueError, match=r"targets must have shape \(2, 2, 3\)"):
        loop.step(xs[0][0])
    with pytest.raises(ValueError, match="targets must be a float tensor"):
        loop.step(xs[0].to(torch.bool))
    assert all(torch.equal(a, b) for a, b in zip(loop.result, before))
    loop.q.requires_grad_()
    with pytest.raises(ValueError, match="must not require grad"):
        loop.step(xs[0])
    with pytest.raises(ValueError, match=r"q0 must have shape \(\d+,\) or \(B, \d+\)"):
        ControlLoop(ctrl, torch.zeros(3), d)
    with pytest.raises(ValueError, match=r"offsets must have shape \(2, 3\) or \(2, 2, 3\)"):
        ControlLoop(ctrl, q0, torch.zeros(3, 2, 3))
    with pytest.raises(ValueError, match="null-space step"):
        ControlLoop(ctrl, q0, d, alpha=2.0)
    with pytest.raises(TypeError, match="needs a WholeBodyController"):
        ControlLoop(rb, q0, d)


def test_versions_bumped_so_autograd_notices_a_saved_state():
    rb, _, nat = robot_of("asimo")
    q0, d, xs = stream(rb, nat, 1, 2, seed=4)
    loop = ControlLoop(nat, q0, d)
    v0 = [t._version for t in loop.result]
    loop.step(xs[0])
    assert all(t._version > v for t, v in zip(loop.result, v0))
    w = torch.ones(rb.dof, dtype=F64, requires_grad=True)
    y = (w * loop.q).sum()
    loop.step(xs[1])
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        y.backward()


def test_reset_and_float32():
    rb, _, nat = robot_of("asimo")
    q0, d, xs = stream(rb, nat, 1, 2, seed=6)
    loop = ControlLoop(nat, q0, d)
    loop.step(xs[0])
    loop.reset(q0[0])
    assert torch.equal(loop.q, q0) and not loop.error.any() and not loop.dq.any()
    assert torch.equal(loop.step(xs[0]).q, nat.step(q0, xs[0], d).q)
    with pytest.raises(ValueError, match="q0 must have shape"):
        loop.reset(torch.zeros(2, rb.dof))
    # a float32 robot: the controller's own step into the loop's tensors
    rb32, _, nat32 = robot_of("asimo", F32)
    loop32 = ControlLoop(nat32, q0.to(F32), d.to(F32))
    assert loop32._native is None
    want = nat32.step(q0.to(F32), xs[0].to(F32), d.to(F32))
    got = loop32.step(xs[0])                 # float64 targets: converted
    assert got.q.dtype is F32 and all(torch.equal(a, b) for a, b in zip(got, want))
    assert "native=False" in repr(loop32) and "native=True" in repr(loop)


def test_a_copy_is_a_loop_of_its_own():
    rb, _, nat = robot_of("talos")
    q0, d, xs = stream(rb, nat, 2, 3, seed=8)
    loop = ControlLoop(nat, q0, d, alpha=0.1)
    loop.step(xs[0])
    for twin in (copy.deepcopy(loop), pickle.loads(pickle.dumps(loop))):
        assert all(torch.equal(a, b) for a, b in zip(twin.result, loop.result))
        assert twin.q.data_ptr() != loop.q.data_ptr() and twin.alpha == 0.1
        mine = [t.clone() for t in loop.result]
        got = twin.step(xs[1])                  # the copy moves; the original does not
        assert all(torch.equal(a, b) for a, b in zip(loop.result, mine))
        want = nat.step(mine[0], xs[1], d, 0.1)
        assert all(torch.equal(a, b) for a, b in zip(got, want))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), B=st.integers(1, 4), steps=st.integers(1, 6))
def test_property_loop_equals_step(seed, B, steps):
    rb, _, nat = robot_of("talos")
    rng = np.random.default_rng(seed)
    q0 = torch.as_tensor(rng.uniform(rb.lower.numpy(), rb.upper.numpy(), (B, rb.dof)))
    d = torch.as_tensor(rng.normal(0, 0.1, (B, 2, 3)))
    xs = [rb.tool_tips(q0, d) + torch.as_tensor(rng.normal(0, 0.2, (B, 2, 3)))
          for _ in range(steps)]
    want = iterate(nat, q0, d, xs)
    loop = ControlLoop(nat, q0, d)
    for x, w in zip(xs, want):
        assert all(torch.equal(a, b) for a, b in zip(loop.step(x), w))
