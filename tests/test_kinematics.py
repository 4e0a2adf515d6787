"""Tool-tip kinematics against pinocchio, finite differences, autograd and hand computations."""

import math

import numpy as np
import pytest
import pytorch_kinematics as pk
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import torchrc
from torchrc.robot.kinematics import KinematicsError, ToolKinematics

try:
    import pinocchio as pin
except ImportError:  # only the comparisons against pinocchio need it
    pin = None
needs_pinocchio = pytest.mark.skipif(
    pin is None, reason="pinocchio is not installed: FK is not compared against it")


def random_q(robot, n, gen):
    u = torch.rand(n, robot.dof, generator=gen, dtype=torch.float64)
    return robot.lower + u * (robot.upper - robot.lower)


def random_offsets(n, gen, scale=0.2):
    return (torch.rand(n, 2, 3, generator=gen, dtype=torch.float64) - 0.5) * 2 * scale


def serial_jacobian(robot, q, d):
    """The Jacobian (B, 6, n) from two pytorch-kinematics SerialChain.jacobian calls (root to
    each tip, the tool offset as the point location), columns mapped by joint name: an
    independent reference for robot.jacobian."""
    J = q.new_zeros(q.shape[0], 6, robot.dof)
    for h, tip in enumerate(robot.tip_links):
        chain = pk.build_serial_chain_from_urdf(robot.urdf_bytes, tip).to(dtype=q.dtype)
        cols = [robot.joint_names.index(n) for n in chain.get_joint_parameter_names()]
        J[:, 3 * h:3 * h + 3, cols] = chain.jacobian(q[:, cols], locations=d[:, h])[:, :3]
    return J


def pin_tool_tips(robot, q, offsets):
    model = pin.buildModelFromUrdf(str(robot.path))
    data = model.createData()
    # pinocchio's configuration order, mapped by joint name (each joint has nq = 1 here)
    idx = [robot.joint_names.index(model.names[j]) for j in range(1, model.njoints)]
    fids = [model.getFrameId(t) for t in robot.tip_links]
    out = np.zeros((q.shape[0], 2, 3))
    for k in range(q.shape[0]):
        pin.framesForwardKinematics(model, data, q[k, idx].numpy())
        for h, fid in enumerate(fids):
            M = data.oMf[fid]
            out[k, h] = M.translation + M.rotation @ offsets[k, h].numpy()
    return torch.from_numpy(out)


def test_joint_layout(robot):
    assert robot.dof == 15
    assert robot.joint_names[:5] == ["hip_z", "hip_yaw", "hip_pitch", "hip_roll", "head_pan"]
    assert robot.tip_links == ("l_wrist_point", "r_wrist_point")
    assert robot.lower.shape == robot.upper.shape == (15,)
    assert bool((robot.lower < robot.upper).all())


@needs_pinocchio
def test_tool_tips_match_pinocchio(robot):
    gen = torch.Generator().manual_seed(0)
    q = random_q(robot, 256, gen)
    d = random_offsets(256, gen)
    ours = robot.tool_tips(q, d)
    ref = pin_tool_tips(robot, q, d)
    assert (ours - ref).abs().max().item() <= 1e-6


def test_wrists_are_zero_offset_tips(robot):
    gen = torch.Generator().manual_seed(1)
    q = random_q(robot, 16, gen)
    torch.testing.assert_close(robot.wrists(q), robot.tool_tips(q, torch.zeros(2, 3, dtype=torch.float64)))


def test_jacobian_matches_finite_differences_and_autograd(robot):
    gen = torch.Generator().manual_seed(2)
    q = random_q(robot, 8, gen)
    d = random_offsets(8, gen)
    J = robot.jacobian(q, d)
    assert J.shape == (8, 6, 15)
    h = 1e-6
    fd = torch.zeros_like(J)
    for j in range(15):
        dq = torch.zeros(15, dtype=torch.float64)
        dq[j] = h
        fd[:, :, j] = ((robot.tool_tips(q + dq, d) - robot.tool_tips(q - dq, d)) / (2 * h)).reshape(8, 6)
    assert (J - fd).abs().max().item() <= 1e-6
    for k in range(3):
        Ja = torch.autograd.functional.jacobian(lambda x: robot.tool_tips(x, d[k]).reshape(6), q[k])
        assert (J[k] - Ja).abs().max().item() <= 1e-6
    # the pytorch-kinematics serial chains give the same columns
    assert (J - serial_jacobian(robot, q, d)).abs().max().item() <= 1e-12
    # the head moves no tool tip
    assert J[:, :, robot.joint_names.index("head_pan")].abs().max() == 0


def test_tree_matches_pytorch_kinematics(robot):
    """The fast tree evaluation against pytorch-kinematics' own FK of the same parsed chain."""
    g = torch.Generator().manual_seed(0)
    q = random_q(robot, 9, g)
    d = 0.2 * torch.randn(9, 2, 3, generator=g, dtype=torch.float64)
    e, J, frames = robot.tree.tips_and_jacobian(q, d)
    assert torch.allclose(e, robot.reference_tool_tips(q, d), rtol=0, atol=1e-12)
    assert torch.allclose(robot.tool_tips(q, d), e, rtol=0, atol=0)
    assert torch.allclose(frames, robot.reference_frames(q), rtol=0, atol=1e-12)
    assert robot.tree.tip_mask.shape == (2, 15)
    assert torch.allclose(robot.wrist_frames(q), frames[robot.tree.tip_index].transpose(0, 1))


@pytest.mark.parametrize("B", [1, 3, 8])
def test_small_batch_route_matches_torch_route_and_pk(robot, B):
    """Small CPU batches take the numpy route; it agrees with the torch route and with
    pytorch-kinematics (same parsed chain) to 1e-12, broadcasting offsets included."""
    g = torch.Generator().manual_seed(B)
    q = random_q(robot, B, g)
    d = random_offsets(B, g)
    e, J = robot.tool_tips_and_jacobian(q, d)
    e_t, J_t, _ = robot.tree.tips_and_jacobian(q, d)
    assert (e - e_t).abs().max() <= 1e-12 and (J - J_t).abs().max() <= 1e-12
    assert (e - robot.reference_tool_tips(q, d)).abs().max() <= 1e-12
    assert (J - serial_jacobian(robot, q, d)).abs().max() <= 1e-12
    assert (robot.tool_tips(q, d) - e).abs().max() <= 1e-12
    e1, J1 = robot.tool_tips_and_jacobian(q[0], d[0])             # unbatched
    assert e1.shape == (2, 3) and J1.shape == (6, 15) and torch.allclose(e1, e[0], atol=1e-15)
    eb = robot.tool_tips(q, d[0])                                  # offsets broadcast
    assert torch.allclose(eb, robot.tree.tips(q, d[0].expand(B, 2, 3)), atol=1e-12)


def test_small_batch_route_float32_and_bad_values(robot):
    r32 = torchrc.load_robot("asimo", dtype=torch.float32)
    q = torch.zeros(1, 15)
    e, J = r32.tool_tips_and_jacobian(q, torch.zeros(1, 2, 3))
    assert e.dtype == J.dtype == torch.float32
    assert (e.double() - robot.tool_tips(q.double(), torch.zeros(1, 2, 3))).abs().max() < 1e-6
    bad = torch.zeros(1, 15, dtype=torch.float64)
    bad[0, 3] = math.nan
    with pytest.raises(ValueError, match="q contains NaN"):
        robot.tool_tips_and_jacobian(bad, torch.zeros(1, 2, 3, dtype=torch.float64))
    with pytest.raises(ValueError, match="offsets contains NaN or inf"):
        robot.tool_tips(bad.nan_to_num(), torch.full((1, 2, 3), math.inf, dtype=torch.float64))


@needs_pinocchio
@pytest.mark.parametrize("B", [1, 64])
def test_exact_origins_match_pinocchio_to_1e9(B):
    """With the URDF's origins in float64 both routes of the tree agree with pinocchio to 1e-9
    (pytorch-kinematics' own float32 parse of the origins is off by ~4e-8 m, hence 1e-6 above)."""
    r = torchrc.load_robot("asimo", exact_origins=True)
    gen = torch.Generator().manual_seed(5)
    q = random_q(r, B, gen)
    d = random_offsets(B, gen)
    ref = pin_tool_tips(r, q, d)
    for e in (r.tool_tips(q, d), r.tree.tips_and_jacobian(q, d)[0]):
        assert (e - ref).abs().max() <= 1e-9


def test_autograd_through_tool_tips(robot):
    q = torch.zeros(15, dtype=torch.float64, requires_grad=True)
    d = torch.tensor([[0.05, 0, 0], [0.1, 0, 0]], dtype=torch.float64)
    robot.tool_tips(q, d).sum().backward()
    assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_zero_posture_by_hand(robot):
    q = torch.zeros(15, dtype=torch.float64)
    d = torch.tensor([[0.05, 0, 0], [0.05, 0, 0]], dtype=torch.float64)
    # pelvis 0.60 + torso 0.40 = shoulders at 1.00; arm hangs 0.24 + 0.19 straight down
    expected_w = torch.tensor([[0.0, 0.17, 0.57], [0.0, -0.17, 0.57]], dtype=torch.float64)
    assert (robot.wrists(q) - expected_w).abs().max() < 1e-7
    # W's x axis points out of the hand: down when the arm hangs
    assert (robot.tool_tips(q, d) - (expected_w - torch.tensor([0, 0, 0.05]))).abs().max() < 1e-7
    R = robot.wrist_rotations(q)
    assert (R[:, :, 0] - torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)).abs().max() < 1e-7


@settings(max_examples=25, deadline=None)
@given(angle=st.floats(-1.7, 1.7), seed=st.integers(0, 2**31 - 1))
def test_forearm_rotation_keeps_wrist_and_turns_offset(robot, angle, seed):
    gen = torch.Generator().manual_seed(seed)
    q = random_q(robot, 1, gen)[0]
    d = torch.tensor([[0.05, 0.04, 0.03], [0.05, 0.04, 0.03]], dtype=torch.float64)
    for name, h in (("l_wrist", 0), ("r_wrist", 1)):
        q2 = q.clone()
        q2[robot.joint_names.index(name)] = angle
        w1, w2 = robot.wrists(q)[h], robot.wrists(q2)[h]
        assert (w1 - w2).abs().max() < 1e-7
        t1, t2 = robot.tool_tips(q, d)[h], robot.tool_tips(q2, d)[h]
        # the offset keeps its length and its component along the forearm (the rotation axis)
        axis = robot.wrist_rotations(q)[h][:, 0]
        assert abs((t1 - w1).norm() - (t2 - w2).norm()) < 1e-7
        assert abs(float((t1 - w1) @ axis) - float((t2 - w2) @ axis)) < 1e-7


def test_hip_z_moves_both_tips_equally(robot):
    gen = torch.Generator().manual_seed(3)
    q = random_q(robot, 4, gen)
    q[:, 0] = 0.0
    d = random_offsets(4, gen)
    q2 = q.clone()
    q2[:, 0] = -0.1
    delta = robot.tool_tips(q2, d) - robot.tool_tips(q, d)
    expected = torch.tensor([0.0, 0.0, -0.1], dtype=torch.float64).expand_as(delta)
    assert (delta - expected).abs().max() < 1e-7


def test_broadcasting_and_dtypes(robot):
    gen = torch.Generator().manual_seed(4)
    q = random_q(robot, 6, gen).reshape(2, 3, 15)
    d = random_offsets(1, gen)[0]
    e = robot.tool_tips(q, d)
    assert e.shape == (2, 3, 2, 3)
    e32 = robot.tool_tips(q.float(), d.float())
    assert e32.dtype == torch.float32
    assert (e32.double() - e).abs().max() < 1e-5
    assert robot.jacobian(q, d).shape == (2, 3, 6, 15)
    assert robot.clamp(torch.full((15,), 10.0, dtype=torch.float64)).tolist() == robot.upper.tolist()
    assert not bool(robot.within_limits(torch.full((15,), 10.0)))


@pytest.mark.parametrize(
    "q_shape, d_shape, match",
    [((14,), (2, 3), r"q must have shape \(\.\.\., 15\)"),
     ((15,), (2, 2), r"offsets must have shape \(\.\.\., 2, 3\)"),
     ((4, 15), (3, 2, 3), "do not broadcast")],
)
def test_bad_shapes(robot, q_shape, d_shape, match):
    with pytest.raises(ValueError, match=match):
        robot.tool_tips(torch.zeros(q_shape, dtype=torch.float64), torch.zeros(d_shape, dtype=torch.float64))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_inputs(robot, bad):
    q = torch.zeros(15, dtype=torch.float64)
    d = torch.zeros(2, 3, dtype=torch.float64)
    q_bad, d_bad = q.clone(), d.clone()
    q_bad[3] = bad
    d_bad[1, 2] = bad
    with pytest.raises(ValueError, match="q contains NaN or inf"):
        robot.tool_tips(q_bad, d)
    with pytest.raises(ValueError, match="offsets contains NaN or inf"):
        robot.jacobian(q, d_bad)


def test_bad_robot_files(robot, tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        torchrc.load_robot(tmp_path / "missing.urdf", left_tip="a", right_tip="b")
    with pytest.raises(KeyError, match="unknown robot 'nao'"):
        torchrc.load_robot("nao")
    with pytest.raises(KeyError, match="left_tip link 'l_nowhere'"):
        torchrc.load_robot(robot.path, left_tip="l_nowhere", right_tip="r_wrist_point")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ValueError, match="not valid XML"):
        torchrc.load_robot(bad, left_tip="a", right_tip="a")
    cont = tmp_path / "cont.urdf"
    cont.write_text(
        "<robot name='c'><link name='a'/><link name='b'/><link name='c'/>"
        "<joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/>"
        "<limit lower='1' upper='1' effort='1' velocity='1'/></joint>"
        "<joint name='k' type='revolute'><parent link='b'/><child link='c'/><axis xyz='0 0 1'/>"
        "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>")
    with pytest.raises(KinematicsError, match="joint 'j' has limits"):
        ToolKinematics(cont, "c", "b")


def test_to_float32(robot):
    r = torchrc.load_robot("asimo").to(dtype=torch.float32)
    q = torch.zeros(15)
    assert r.tool_tips(q, torch.zeros(2, 3)).dtype == torch.float32
    assert r.lower.dtype == torch.float32
