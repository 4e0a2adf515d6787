"""WholeBodyController: accuracy, limits, consistency, gaze, bad inputs."""

import math

import pytest
import pytorch_kinematics as pk
import torch
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from torchrc.data import (
    LEFT_CENTER,
    PLANE_X,
    RIGHT_CENTER,
    TEST_OFFSETS,
    TRAIN_OFFSETS,
    circle,
    sweep_offset,
    training_pattern,
)
from torchrc.robot.control import Step, WholeBodyController

MM = 1e-3


@pytest.fixture(scope="module")
def ctrl(robot):
    return WholeBodyController(robot)


@pytest.fixture(scope="module")
def train_run(ctrl, tmp_path_factory):
    """The training set: four offsets tracking the pattern after one settling cycle.

    Generated through ``training_set`` into a cache folder shared by this test session (so
    tests/test_data.py reuses it instead of generating it again).
    """
    from torchrc.data import training_set

    ts = training_set(controller=ctrl, cache_dir=tmp_path_factory.getbasetemp() / "torchrc-cache")
    return (ts.targets.view(4, 256, 2, 3), ts.offsets.view(4, 256, 2, 3)[:, 0],
            ts.d.view(4, 256, 15), ts.residual.view(4, 256, 2))


def _fk_dist(robot, q, targets, offsets):
    return torch.linalg.vector_norm(robot.tool_tips(q, offsets) - targets, dim=-1)


def test_step_is_what_solve_iterates(robot, ctrl):
    """The public step: one iteration of solve from the default posture, shapes and limits."""
    P = training_pattern(n=8)
    d = TRAIN_OFFSETS["x-off"].expand(8, 2, 3)
    q0 = ctrl.default_posture.expand(8, 15).clone()
    alpha = 1.0 / (1.0 + ctrl.settings.limit_gain)
    s = ctrl.step(q0, P, d, alpha)
    assert isinstance(s, Step) and s.q.shape == (8, 15) and s.error.shape == (8,)
    assert torch.equal(s.dq, s.q - q0) and robot.within_limits(s.q).all()
    assert torch.allclose(s.error, (robot.tool_tips(q0, d) - P).reshape(8, 6).norm(dim=-1))
    one = ctrl.solve(P, d, max_iter=1)
    assert torch.equal(one, s.q)
    # the velocity limit holds per step; without it the step is larger
    assert ((s.dq.abs() <= ctrl.max_speed * ctrl.dt + 1e-15).all())
    with pytest.raises(ValueError, match="step needs"):
        ctrl.step(q0[0], P[0], d[0])


def test_training_pattern_hits_targets(robot, train_run):
    X, O, q, res = train_run
    # recorded residual, and measured independently through the robot's FK
    d = _fk_dist(robot, q, X, O[:, None])
    assert d.max() <= MM
    assert torch.allclose(d, res, atol=1e-12)
    assert robot.within_limits(q).all()


def test_training_pattern_is_periodic_after_settling(train_run):
    _, _, q, _ = train_run
    # the posture moves smoothly and the wrap-around step (sample 256 -> 1) is like any other
    steps = (q[:, 1:] - q[:, :-1]).abs().amax(-1)
    wrap = (q[:, 0] - q[:, -1]).abs().amax(-1)
    assert (wrap <= steps.amax(-1) * 1.01 + 1e-9).all()
    assert (wrap >= steps.amin(-1) * 0.99).all()
    assert steps.max() < 0.05


def test_circle_20cm_with_15cm_offsets(robot, ctrl):
    C = circle(0.20)
    O = torch.stack([TEST_OFFSETS["x-test"], sweep_offset("y", 0.15), sweep_offset("z", 0.15),
                     sweep_offset("xyz", 0.15)])
    q, res = ctrl.track(C.expand(4, *C.shape), O, return_residual=True)
    assert res[:, 2:].max() <= MM            # after the approach from the default posture
    assert _fk_dist(robot, q[:, 2:], C[2:], O[:, None]).max() <= MM
    assert robot.within_limits(q).all()
    # joint speeds: no joint moves faster than its URDF limit, the approach included
    per_sample = ctrl.max_speed / ctrl.settings.rate_hz
    assert ((q[:, 1:] - q[:, :-1]).abs() <= per_sample + 1e-12).all()
    assert ((q[:, 0] - ctrl.default_posture).abs() <= per_sample + 1e-12).all()


def test_solve_agrees_with_track_and_is_history_independent(robot, ctrl, train_run):
    X, O, q_track, _ = train_run
    idx = torch.arange(0, 256, 32)
    qs, res = ctrl.solve(X[:, idx], O[:, None], return_residual=True)
    assert res.max() < 1e-4
    # track lags the null-space optimum only slightly
    assert (qs - q_track[:, idx]).abs().max() < 0.02
    # from very different start postures the same posture
    tgt = X[1, 44]
    g = torch.Generator().manual_seed(3)
    q0 = robot.clamp(ctrl.default_posture + 0.4 * torch.randn(12, 15, generator=g,
                                                               dtype=torch.float64))
    r = ctrl.solve(tgt.expand(12, 2, 3), O[1], q0=q0, full=True)
    ref = ctrl.solve(tgt, O[1])
    assert r.converged.all()
    assert (r.q - ref).abs().max() < 1e-3


@settings(max_examples=15, deadline=None, derandomize=True,
          phases=[Phase.explicit, Phase.generate])  # no slow shrinking
@given(rl=st.floats(0, 0.2), al=st.floats(0, 2 * math.pi), rr=st.floats(0, 0.2),
       ar=st.floats(0, 2 * math.pi), dx=st.floats(-0.05, 0.05),
       length=st.floats(0, 0.1), direction=st.sampled_from(["x", "y", "z", "xyz"]))
def test_solve_reaches_random_workspace_targets(robot, ctrl, rl, al, rr, ar, dx, length, direction):
    left = torch.tensor(LEFT_CENTER, dtype=torch.float64) + torch.tensor(
        [dx, rl * math.cos(al), rl * math.sin(al)], dtype=torch.float64)
    right = torch.tensor(RIGHT_CENTER, dtype=torch.float64) + torch.tensor(
        [-dx, rr * math.cos(ar), rr * math.sin(ar)], dtype=torch.float64)
    tgt = torch.stack([left, right])
    off = sweep_offset(direction, length)
    r = ctrl.solve(tgt, off, full=True)
    assert r.converged
    assert _fk_dist(robot, r.q, tgt, off).max() < 1e-4
    assert robot.within_limits(r.q)


def test_unreachable_targets_best_effort(robot, ctrl):
    far = torch.tensor([[2.0, 0.25, 0.75], [2.0, -0.25, 0.75]], dtype=torch.float64)
    r = ctrl.solve(far, TRAIN_OFFSETS["default"], full=True, max_iter=150)
    assert torch.isfinite(r.q).all() and robot.within_limits(r.q)
    assert not r.converged
    assert (r.residual > 1.0).all()
    assert torch.allclose(r.residual, _fk_dist(robot, r.q, far, TRAIN_OFFSETS["default"]))
    q, res = ctrl.track(far.expand(10, 2, 3), TRAIN_OFFSETS["default"], return_residual=True)
    assert torch.isfinite(q).all() and robot.within_limits(q).all()
    assert (res[-1] > 1.0).all()
    assert ctrl.last_residual is res


def test_gaze_looks_at_target_midpoint(robot, ctrl):
    tgt = torch.tensor([[PLANE_X, 0.35, 0.85], [PLANE_X, -0.05, 0.70]], dtype=torch.float64)
    q = ctrl.solve(tgt, TRAIN_OFFSETS["default"])
    # independent: torso frame from pytorch-kinematics, pan joint 0.45 m above the torso origin
    chain = pk.build_chain_from_urdf(robot.path.read_bytes()).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    th = q[[robot.joint_names.index(n) for n in names]]
    T = chain.forward_kinematics(th.unsqueeze(0))["torso"].get_matrix()[0]
    head = T[:3, 3] + T[:3, :3] @ torch.tensor([0, 0, 0.45], dtype=torch.float64)
    v = T[:3, :3].T @ (tgt.mean(0) - head)
    pan = q[robot.joint_names.index("head_pan")]
    assert abs(float(pan) - math.atan2(v[1], v[0])) < 1e-4  # solve's step tolerance
    assert pan > 0.1  # the midpoint is to the left


def test_shapes(ctrl):
    P = training_pattern(n=8)
    assert ctrl.track(P, TRAIN_OFFSETS["default"]).shape == (8, 15)
    O = torch.stack(list(TRAIN_OFFSETS.values()))
    assert ctrl.track(P.expand(4, 8, 2, 3), O).shape == (4, 8, 15)
    q, res = ctrl.track(P.expand(4, 8, 2, 3), O[:, None].expand(4, 8, 2, 3),
                        return_residual=True)
    assert q.shape == (4, 8, 15) and res.shape == (4, 8, 2)
    q, res = ctrl.track(P, TRAIN_OFFSETS["x-off"].expand(8, 2, 3), return_residual=True)
    assert res.shape == (8, 2)
    assert ctrl.solve(P[:3], O[0]).shape == (3, 15)
    assert ctrl.solve(P[:3].unsqueeze(0), O[:, None]).shape == (4, 3, 15)


def test_bad_inputs_raise(robot, ctrl):
    P = training_pattern(n=4)
    d = TRAIN_OFFSETS["default"]
    nan = P.clone()
    nan[2, 1, 0] = float("nan")
    with pytest.raises(ValueError, match="targets"):
        ctrl.track(nan, d)
    with pytest.raises(ValueError, match="targets"):
        ctrl.solve(nan[2], d)
    inf = P.clone()
    inf[0, 0, 2] = float("inf")
    with pytest.raises(ValueError, match="targets"):
        ctrl.track(inf, d)
    with pytest.raises(ValueError, match="offsets"):
        ctrl.track(P, torch.full((2, 3), float("nan")))
    with pytest.raises(ValueError, match="offsets"):
        ctrl.track(P, torch.zeros(3, 2, 3))         # T mismatch
    with pytest.raises(ValueError, match="targets"):
        ctrl.track(torch.zeros(4, 3), d)
    with pytest.raises(ValueError, match="empty"):
        ctrl.track(torch.zeros(0, 2, 3), d)
    with pytest.raises(ValueError, match="q0"):
        ctrl.track(P, d, q0=torch.zeros(7))
    with pytest.raises(TypeError, match="unknown controller settings"):
        WholeBodyController(robot, gain=3)
    with pytest.raises(ValueError, match="weights"):
        WholeBodyController(robot, weights={"hip_z": -1.0})
    with pytest.raises(KeyError, match="unknown joints"):
        WholeBodyController(robot, default_posture={"knee": 0.3})
    with pytest.raises(ValueError, match="substeps"):
        WholeBodyController(robot, substeps=0)
