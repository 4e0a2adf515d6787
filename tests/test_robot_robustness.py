"""Robust robot loading and input checks (issue 15 items 4 and 6, issue 13 "robust loading").

Each case failed (or gave a silent wrong answer) before: mimic joints ignored, NaN origins
loaded, an int64 dtype reported "limits (0, 0)", bool/complex joint angles accepted, a floating
joint or duplicate link name gave a bare KeyError, a <texture> without filename broke loading,
continuous joints were refused.
"""

import math

import pytest
import pytorch_kinematics as pk
import torch

import torchrc
from torchrc.robot import KinematicsError, KinematicsWarning, ToolKinematics, URDFError
from torchrc.robot.control import WholeBodyController

LIMIT = "<limit lower='-2' upper='2' effort='1' velocity='1'/>"


def arm_urdf(tmp_path, *, name="arm", extra_joint="", base="", j1_type="revolute",
             j1_limit=LIMIT, j1_origin="0 0 0.5", j2_extra="", links_extra="", top=""):
    """Two tips on a small tree: base -> j1 (z) -> l1 -> j2 (y) -> l2 -> fixed -> tip_l, and
    l1 -> j3 (y) -> l3 -> fixed -> tip_r."""
    text = f"""<?xml version="1.0"?>
<robot name="{name}">
  {top}
  {base}
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/>
  <link name="tip_l"/><link name="tip_r"/>
  {links_extra}
  <joint name="j1" type="{j1_type}"><parent link="base"/><child link="l1"/>
    <origin xyz="{j1_origin}" rpy="0 0 0"/><axis xyz="0 0 1"/>{j1_limit}</joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.2 0" rpy="0 0 0"/><axis xyz="0 1 0"/>{LIMIT}{j2_extra}</joint>
  <joint name="j3" type="revolute"><parent link="l1"/><child link="l3"/>
    <origin xyz="0 -0.2 0" rpy="0 0 0"/><axis xyz="0 1 0"/>{LIMIT}</joint>
  <joint name="fl" type="fixed"><parent link="l2"/><child link="tip_l"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/></joint>
  <joint name="fr" type="fixed"><parent link="l3"/><child link="tip_r"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/></joint>
  {extra_joint}
</robot>"""
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return path


def load(path, **kw):
    return torchrc.load_robot(path, left_tip="tip_l", right_tip="tip_r", **kw)


def test_plain_arm_loads(tmp_path):
    r = load(arm_urdf(tmp_path))
    assert r.joint_names == ["j1", "j2", "j3"]
    e = r.tool_tips(torch.zeros(3, dtype=torch.float64), torch.zeros(2, 3, dtype=torch.float64))
    assert torch.allclose(e, torch.tensor([[0.3, 0.2, 0.5], [0.3, -0.2, 0.5]], dtype=torch.float64))


def test_mimic_joint_follows_its_master(tmp_path):
    path = arm_urdf(tmp_path, j2_extra="", name="mimic")
    text = path.read_text().replace(
        '<joint name="j3" type="revolute"><parent link="l1"/><child link="l3"/>',
        '<joint name="j3" type="revolute"><parent link="l1"/><child link="l3"/>'
        '<mimic joint="j2" multiplier="-0.5" offset="0.1"/>')
    path.write_text(text)
    r = load(path)
    assert r.joint_names == ["j1", "j2"] and r.mimic == {"j3": ("j2", -0.5, 0.1)}
    g = torch.Generator().manual_seed(0)
    q = (torch.rand(8, 2, generator=g, dtype=torch.float64) - 0.5) * 3
    d = 0.1 * torch.randn(8, 2, 3, generator=g, dtype=torch.float64)
    # reference: pytorch-kinematics' chain with the mimic joint set by hand
    chain = pk.build_chain_from_urdf(path.read_bytes()).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    full = {"j1": q[:, 0], "j2": q[:, 1], "j3": -0.5 * q[:, 1] + 0.1}
    T = chain.forward_kinematics(torch.stack([full[n] for n in names], -1))
    ref = torch.stack([T[t].get_matrix()[:, :3, 3] + (T[t].get_matrix()[:, :3, :3]
                       @ d[:, h, :, None])[..., 0] for h, t in enumerate(("tip_l", "tip_r"))], 1)
    for B in (1, 8):                      # numpy route (B = 1) and torch route
        assert torch.allclose(r.tool_tips(q[:B], d[:B]), ref[:B], atol=1e-12)
    # the Jacobian includes the mimic: finite differences in the actuated joints
    J = r.jacobian(q, d)
    assert torch.allclose(J[:1], r.jacobian(q[:1], d[:1]), atol=1e-12)
    h = 1e-6
    for j in range(2):
        dq = torch.zeros(2, dtype=torch.float64)
        dq[j] = h
        fd = (r.tool_tips(q + dq, d) - r.tool_tips(q - dq, d)).reshape(8, 6) / (2 * h)
        assert (J[:, :, j] - fd).abs().max() < 1e-7
    with pytest.raises(KeyError, match="'j3' mimics 'j2'"):
        load(path, joint_names=["j1", "j2", "j3"])


def test_mimic_of_unknown_joint_is_refused(tmp_path):
    path = arm_urdf(tmp_path, j2_extra='<mimic joint="nowhere"/>')
    with pytest.raises(URDFError, match="'j2' mimics 'nowhere'"):
        load(path)


@pytest.mark.parametrize("origin", ["nan 0 0.5", "0 inf 0.5"])
def test_non_finite_origin_is_refused_at_load(tmp_path, origin):
    with pytest.raises(URDFError, match=r"joint 'j1' <origin xyz> is not finite"):
        load(arm_urdf(tmp_path, j1_origin=origin))


def test_non_finite_limit_is_refused(tmp_path):
    lim = "<limit lower='-nan' upper='2' effort='1' velocity='1'/>"
    with pytest.raises(URDFError, match=r"joint 'j1' <limit lower> is not finite"):
        load(arm_urdf(tmp_path, j1_limit=lim))


@pytest.mark.parametrize("dtype", [torch.int64, torch.bool, torch.complex128])
def test_dtype_must_be_floating(robot, dtype):
    with pytest.raises(KinematicsError, match="dtype must be floating"):
        torchrc.load_robot("asimo", dtype=dtype)
    with pytest.raises(KinematicsError, match="dtype must be floating"):
        torchrc.load_robot("asimo").to(dtype=dtype)


def test_bool_joint_angles_are_rejected(robot):
    d = torch.zeros(2, 3, dtype=torch.float64)
    q = torch.zeros(15, dtype=torch.bool)
    for call in (robot.tool_tips, robot.jacobian):
        with pytest.raises(ValueError, match="q must be real numbers, got dtype torch.bool"):
            call(q, d)
    with pytest.raises(ValueError, match="q must be real numbers"):
        robot.tool_tips([True] * 15, d)
    with pytest.raises(ValueError, match="q must be real numbers"):
        robot.clamp(q)
    with pytest.raises(ValueError, match="q must be real numbers"):
        torchrc.tool_tip_error(robot, q[None], torch.zeros(1, 2, 3), d)
    with pytest.raises(ValueError, match="targets must be real numbers"):
        WholeBodyController(robot).track([[[True] * 3] * 2], d)


def test_complex_values_are_rejected_naming_the_argument(robot):
    d = torch.zeros(2, 3, dtype=torch.float64)
    q = torch.zeros(15, dtype=torch.complex128)
    with pytest.raises(ValueError, match="q must be real numbers, got dtype torch.complex128"):
        robot.tool_tips(q, d)
    with pytest.raises(ValueError, match="offsets must be real numbers"):
        robot.tool_tips(torch.zeros(15, dtype=torch.float64), d.to(torch.complex128))
    with pytest.raises(ValueError, match="q must be real numbers"):
        robot.wrists(q.numpy())


def test_floating_base_is_fixed_with_a_warning(tmp_path):
    base = ('<link name="world"/><joint name="float" type="floating"><parent link="world"/>'
            '<child link="base"/><origin xyz="0 0 1"/></joint>')
    with pytest.warns(KinematicsWarning, match="floating joint 'float' fixed at its origin"):
        r = load(arm_urdf(tmp_path, base=base))
    assert r.joint_names == ["j1", "j2", "j3"] and len(r.notes) == 1
    e = r.tool_tips(torch.zeros(3, dtype=torch.float64), torch.zeros(2, 3, dtype=torch.float64))
    assert torch.allclose(e[:, 2], torch.full((2,), 1.5, dtype=torch.float64))


def test_floating_joint_inside_the_tree_is_refused(tmp_path):
    extra = ('<link name="x"/><joint name="loose" type="floating"><parent link="l1"/>'
             '<child link="x"/></joint>')
    with pytest.raises(URDFError, match="joint 'loose' is floating below the root"):
        load(arm_urdf(tmp_path, extra_joint=extra))


def test_unsupported_joint_type_is_refused(tmp_path):
    extra = ('<link name="x"/><joint name="slide" type="planar"><parent link="l1"/>'
             '<child link="x"/></joint>')
    with pytest.raises(URDFError, match="joint 'slide' has type 'planar'"):
        load(arm_urdf(tmp_path, extra_joint=extra))


def test_duplicate_link_name_is_refused_naming_it(tmp_path):
    with pytest.raises(URDFError, match="duplicate link name 'l2'"):
        load(arm_urdf(tmp_path, links_extra='<link name="l2"/>'))


def test_duplicate_joint_name_is_refused_naming_it(tmp_path):
    extra = ('<link name="x"/><joint name="j2" type="fixed"><parent link="l1"/>'
             '<child link="x"/></joint>')
    with pytest.raises(URDFError, match="duplicate joint name 'j2'"):
        load(arm_urdf(tmp_path, extra_joint=extra))


def test_joint_to_a_missing_link_is_refused(tmp_path):
    extra = '<joint name="dangling" type="fixed"><parent link="l1"/><child link="ghost"/></joint>'
    with pytest.raises(URDFError, match="joint 'dangling': <child link='ghost'>"):
        load(arm_urdf(tmp_path, extra_joint=extra))


def test_kinematics_only_parsing_ignores_visuals_and_extensions(tmp_path):
    """A <texture> without filename (iCub), gazebo, transmission and broken visuals load."""
    top = ('<material name="skin"><texture/></material>'
           '<gazebo reference="l1"><material>Gazebo/Red</material></gazebo>'
           '<transmission name="t"><type>x</type><joint name="j1"/></transmission>')
    links = ('<link name="decor"><visual><geometry><mesh/></geometry>'
             '<material name="m"><texture/></material></visual>'
             '<collision><geometry><box size="a b c"/></geometry></collision>'
             '<inertial><mass value="heavy"/></inertial></link>')
    extra = '<joint name="fd" type="fixed"><parent link="l1"/><child link="decor"/></joint>'
    plain = load(arm_urdf(tmp_path, name="plain"))
    r = load(arm_urdf(tmp_path, top=top, links_extra=links, extra_joint=extra, name="icubish"))
    q = torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64)
    d = torch.full((2, 3), 0.05, dtype=torch.float64)
    assert torch.equal(r.tool_tips(q, d), plain.tool_tips(q, d))
    assert r.urdf_bytes != plain.urdf_bytes    # the raw file still identifies the robot


def test_continuous_joint_gets_explicit_limits_with_a_warning(tmp_path):
    with pytest.warns(KinematicsWarning, match=r"continuous joint 'j1' given the limits \[-pi, pi\]"):
        r = load(arm_urdf(tmp_path, j1_type="continuous", j1_limit=""))
    i = r.joint_names.index("j1")
    assert float(r.lower[i]) == -math.pi and float(r.upper[i]) == math.pi
    assert float(r.velocity_limit[i]) == 2.0          # no velocity given: the default
    with pytest.warns(KinematicsWarning):
        r2 = load(arm_urdf(tmp_path, j1_type="continuous", name="c2"))  # limit with velocity 1
    assert float(r2.velocity_limit[i]) == 1.0 and float(r2.upper[i]) == math.pi


def test_tip_not_below_any_joint_is_refused(tmp_path):
    extra = '<link name="fixed_tip"/><joint name="ft" type="fixed"><parent link="base"/>' \
            '<child link="fixed_tip"/></joint>'
    path = arm_urdf(tmp_path, extra_joint=extra)
    with pytest.raises(KinematicsError, match="left_tip link 'fixed_tip' is not below any"):
        ToolKinematics(path, "fixed_tip", "tip_r")


def test_velocity_limits_on_the_robot_are_the_controllers(robot):
    ctrl = WholeBodyController(robot)
    assert torch.equal(ctrl.max_speed, robot.velocity_limit)
    assert robot.velocity_limit[robot.joint_names.index("hip_z")] == 0.3
    assert robot.velocity_limit[robot.joint_names.index("hip_yaw")] == 1.0
