"""The fast routes of the controller step: numpy (``backend="numpy"|"auto"``) and the compiled tree
kinematics, against the torch reference route (issue 12, batch-1 speed)."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import torchrc
from torchrc.data import RIGHT_CENTER, TRAIN_OFFSETS, circle, training_pattern
from torchrc.hybrid import HybridIK
from torchrc.robot import native


@pytest.fixture(scope="module")
def ctrls(robot):
    return (torchrc.WholeBodyController(robot),
            torchrc.WholeBodyController(robot, backend="numpy"))


def random_case(robot, ctrl, B, seed, spread):
    g = torch.Generator().manual_seed(seed)
    lo, hi = robot.lower, robot.upper
    q = ctrl.default_posture + spread * torch.randn(B, robot.dof, dtype=torch.float64, generator=g)
    # some joints exactly on or next to a limit: the locking pass runs
    edge = torch.rand(B, robot.dof, generator=g) < 0.15
    q = torch.where(edge, torch.where(torch.rand(B, robot.dof, generator=g) < 0.5, lo, hi), q)
    q = q.clamp(lo, hi)
    idx = torch.randint(0, 256, (B,), generator=g)
    x = training_pattern().double()[idx] + 0.15 * torch.randn(B, 2, 3, dtype=torch.float64,
                                                              generator=g)
    d = 0.1 * torch.randn(B, 2, 3, dtype=torch.float64, generator=g)
    return q, x, d


@settings(max_examples=40, deadline=None)
@given(B=st.integers(1, 10), seed=st.integers(0, 10_000), spread=st.floats(0.0, 0.8),
       limit_speed=st.booleans(), alpha=st.sampled_from([0.02, 0.1, 0.25]))
def test_numpy_step_equals_torch_step(robot, ctrls, B, seed, spread, limit_speed, alpha):
    ref, fast = ctrls
    q, x, d = random_case(robot, ref, B, seed, spread)
    a = ref.step(q, x, d, alpha, limit_speed=limit_speed)
    assert fast.uses_numpy(q, x, d) and not ref.uses_numpy(q, x, d)
    # the numpy route: in one C call (when the kernel is available) and as numpy operations
    for compiled in (True, False):
        fast.fast_step.compiled = compiled
        try:
            b = fast.step(q, x, d, alpha, limit_speed=limit_speed)
        finally:
            fast.fast_step.compiled = True
        for name, u, v in zip(("q", "error", "dq"), a, b):
            assert u.shape == v.shape and u.dtype == v.dtype, name
            assert torch.allclose(u, v, rtol=0, atol=1e-12), (compiled, name, (u - v).abs().max())
        assert robot.within_limits(b.q).all()


def test_locking_pass_is_exercised(robot, ctrls, monkeypatch):
    # cases where joints would leave their limits: the torch route locks them (spied), and the
    # numpy route gives the same step
    ref, fast = ctrls
    calls = []
    lock = type(ref.limits).lock
    monkeypatch.setattr(type(ref.limits), "lock",
                        lambda self, *a: calls.append(1) or lock(self, *a))
    for seed in range(20):
        q, x, d = random_case(robot, ref, 4, seed, 0.3)
        a = ref.step(q, x, d, 0.25, limit_speed=False)
        for compiled in (True, False):
            fast.fast_step.compiled = compiled
            b = fast.step(q, x, d, 0.25, limit_speed=False)
            fast.fast_step.compiled = True
            assert torch.allclose(a.q, b.q, rtol=0, atol=1e-12)
    assert len(calls) >= 5


def test_auto_backend_picks_by_batch(robot):
    auto = torchrc.WholeBodyController(robot, backend="auto")
    q1 = auto.default_posture[None]
    x = training_pattern().double()[:1]
    d = TRAIN_OFFSETS["default"].double()[None]
    assert auto.uses_numpy(q1, x, d)
    q9 = q1.expand(9, -1)
    assert not auto.uses_numpy(q9, x.expand(9, 2, 3), d.expand(9, 2, 3))
    assert not auto.uses_numpy(q1.float(), x.float(), d.float())       # not the robot's dtype
    qg = q1.clone().requires_grad_(True)
    assert not auto.uses_numpy(qg, x, d)                               # autograd: torch route
    with pytest.raises(ValueError, match="backend"):
        torchrc.WholeBodyController(robot, backend="cuda")
    assert "backend='auto'" in repr(auto)


def test_solve_and_track_agree_across_backends(robot, ctrls):
    ref, fast = ctrls
    x = circle(0.15, RIGHT_CENTER, 3).double()
    d = TRAIN_OFFSETS["x-off"].double()
    for t in range(3):
        qa = ref.solve(x[t], d, tol=1e-4)
        qb = fast.solve(x[t], d, tol=1e-4)
        assert (qa - qb).abs().max() < 1e-9
    ta, tb = ref.track(x, d), fast.track(x, d)
    assert (ta - tb).abs().max() < 1e-9


def test_hybrid_refine_numpy_route_equals_fast_steps(robot):
    # the numpy refinement loop is k steps of the controller's numpy route, bit for bit
    ctrl = torchrc.WholeBodyController(robot, backend="auto")
    x = circle(0.12, RIGHT_CENTER, 1).double()
    d = TRAIN_OFFSETS["x-off"].double()[None]
    q0 = ctrl.default_posture[None].clone()
    hy = HybridIK(None, robot, steps=4, tol=1e-12, controller=ctrl)
    for compiled in (True, False):   # the C step, and numpy operations reusing the kinematics
        ctrl.fast_step.compiled = compiled
        q_h, res, taken = hy.refine(q0, x, d)
        q = q0
        for _ in range(4):
            q = ctrl.step(q, x, d, hy.alpha, limit_speed=False).q
        assert taken.tolist() == [4]
        assert torch.equal(q_h, q), compiled
    ctrl.fast_step.compiled = True
    tips = robot.tool_tips(q_h, d)
    assert torch.allclose(res, torch.linalg.vector_norm(tips - x, dim=-1), rtol=0, atol=1e-12)
    # and the torch route of the same refinement agrees to rounding
    hy_t = HybridIK(None, robot, steps=4, tol=1e-12, controller=torchrc.WholeBodyController(robot))
    assert (hy_t.refine(q0, x, d).q - q_h).abs().max() < 1e-10


def test_hybrid_refine_partial_batches(robot):
    # queries that stop at different steps: the numpy route's active-set bookkeeping equals the
    # torch route's
    g = torch.Generator().manual_seed(3)
    x = circle(0.15, RIGHT_CENTER, 5).double()
    d = TRAIN_OFFSETS["default"].double().expand(5, 2, 3)
    ref = torchrc.WholeBodyController(robot)
    q_star = ref.solve(x, d[0])
    q0 = q_star + torch.tensor([0.0, 1e-6, 0.02, 0.05, 0.2])[:, None] * torch.randn(
        5, robot.dof, dtype=torch.float64, generator=g)
    a = HybridIK(None, robot, steps=5, tol=1e-4, controller=ref).refine(q0, x, d)
    b = HybridIK(None, robot, steps=5, tol=1e-4,
                 controller=torchrc.WholeBodyController(robot, backend="numpy")).refine(q0, x, d)
    assert torch.equal(a.steps, b.steps)
    assert len(set(a.steps.tolist())) > 1               # they did stop at different steps
    assert (a.q - b.q).abs().max() < 1e-9
    assert (a.residual - b.residual).abs().max() < 1e-12


def test_refine_shape_errors(robot):
    hy = HybridIK(None, robot)
    q = torch.zeros(2, robot.dof, dtype=torch.float64)
    with pytest.raises(ValueError, match="refine needs"):
        hy.refine(q, torch.zeros(3, 2, 3, dtype=torch.float64),
                  torch.zeros(3, 2, 3, dtype=torch.float64))


# ------------------------------------------------------------------ the tree's fast kinematics
@pytest.mark.parametrize("compiled", [False, True])
def test_numpy_and_compiled_tree_match_reference(robot, compiled):
    if compiled and native.load() is None:
        pytest.skip("compiled tree kernel unavailable (no C compiler or untrusted cache)")
    tree = robot.tree
    ctrl = torchrc.WholeBodyController(robot)
    gaze_parent = ctrl.gaze_task.parent
    g = torch.Generator().manual_seed(1)
    for B in (1, 3, 8):
        q = (ctrl.default_posture + 0.5 * torch.randn(B, robot.dof, dtype=torch.float64,
                                                      generator=g)).clamp(robot.lower,
                                                                          robot.upper)
        d = 0.1 * torch.randn(B, 2, 3, dtype=torch.float64, generator=g)
        e, J, Tw = tree.tips_and_jacobian(q, d)
        e2, J2, W = tree.numpy_tips_and_jacobian(q.numpy(), d.numpy(), True, (gaze_parent,),
                                                compiled=compiled)
        assert np.abs(e.numpy() - e2).max() < 1e-12
        assert np.abs(J.numpy() - J2).max() < 1e-12
        assert np.abs(Tw[gaze_parent].numpy() - W[0]).max() < 1e-12
        # tips only, and against pytorch-kinematics' own forward kinematics
        e3, none = tree.numpy_tips_and_jacobian(q.numpy(), d.numpy(), False, compiled=compiled)
        assert none is None
        ref = robot.reference_tool_tips(q, d)
        assert np.abs(ref.numpy() - e3).max() < 1e-9


def test_compiled_step_is_used_when_available(robot):
    if native.load() is None:
        pytest.skip("compiled robot kernel unavailable (no C compiler or untrusted cache)")
    fast = torchrc.WholeBodyController(robot, backend="numpy").fast_step
    assert fast.native is not None and fast.compiled


def test_compiled_kernels_can_be_disabled(robot, monkeypatch):
    monkeypatch.setenv("TORCHRC_NATIVE", "0")
    assert native.load() is None
