"""The robot wizard on a robot torchrc does not ship: example-robot-data's Romeo."""

import importlib.util
from importlib import metadata
from pathlib import Path

import pytest

import torchrc
from torchrc.cli import main


def _romeo() -> Path:
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data not installed (the robots extra)")
    f = [f for f in dist.files or () if str(f).endswith("romeo_description/urdf/romeo.urdf")]
    return Path(str(dist.locate_file(f[0])))


@pytest.fixture(scope="module")
def romeo_yaml(tmp_path_factory):
    from torchrc.wizard import init

    out = tmp_path_factory.mktemp("wizard") / "romeo"
    return init(_romeo(), "l_wrist", "r_wrist", out, echo=lambda *a: None)


def test_the_wizard_yaml_passes_training_set_as_written(romeo_yaml):
    text = romeo_yaml.read_text()
    assert "{package: example-robot-data, path: romeo_description/urdf/romeo.urdf}" in text
    robot = torchrc.load_robot(str(romeo_yaml))      # default posture inside the limits
    assert robot.name == "romeo" and robot.dof == 15
    assert robot.joint_names[0] == "TrunkYaw" and "LElbowRoll" in robot.joint_names
    ts = torchrc.data.training_set(robot)             # refuses an unreachable workspace
    assert ts.d.shape == (1024, 15) and float(ts.residual.max()) <= 1e-3


def test_check_against_pinocchio_and_the_controller(romeo_yaml):
    if importlib.util.find_spec("pinocchio") is None:
        pytest.skip("pinocchio not installed")
    from torchrc.wizard import check

    lines = []
    res = check(romeo_yaml, echo=lines.append)
    assert res["fk_max"] is not None and res["fk_max"] < 1e-6    # independent FK
    assert set(res["residual"]) == {"default", "x-off", "y-off", "z-off"}
    assert res["reachable"] and max(max(v) for v in res["residual"].values()) <= 1e-3
    assert any("FK vs pinocchio" in line for line in lines)


def test_init_refuses_to_replace_a_robot_yaml(romeo_yaml, capsys):
    assert main(["robot", "init", str(_romeo()), "--left-tip", "l_wrist", "--right-tip",
                 "r_wrist", "--out", str(romeo_yaml.parent)]) == 2
    assert "exists" in capsys.readouterr().err


def test_init_names_a_wrong_tip(tmp_path, capsys):
    assert main(["robot", "init", str(_romeo()), "--left-tip", "l_wristt", "--right-tip",
                 "r_wrist", "--out", str(tmp_path / "r")]) == 2
    assert "left tip link 'l_wristt' is not a link" in capsys.readouterr().err


def test_the_proposal_for_the_paper_robot_is_its_hand_written_description():
    """On the ASIMO-like robot the wizard's rules give what the paper's numbers say: arm 0.43 m
    (scale 1), circle centres (0.30, ±0.25, 0.75), W already the wrist frame, torso + arms."""
    import torchrc.robots

    from torchrc.wizard import propose

    d = propose(torchrc.robots.urdf_path("asimo"), "l_wrist_point", "r_wrist_point")
    assert d["workspace"]["arm_length"] == pytest.approx(0.43, abs=1e-4)
    assert d["workspace"]["left_center"] == pytest.approx([0.30, 0.25, 0.75], abs=1e-4)
    assert d["workspace"]["right_center"] == pytest.approx([0.30, -0.25, 0.75], abs=1e-4)
    assert "tool_frame" not in d
    shipped = torchrc.load_robot("asimo").joint_names
    assert d["active"] == [j for j in shipped if j != "head_pan"]   # the head moves no hand
    assert set(d["weights"]) == {"hip_z", "hip_yaw", "hip_pitch", "hip_roll"}
