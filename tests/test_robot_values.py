"""Absurd finite URDF / robot.yaml numbers and wrong YAML value types: one clear error naming the
file and the entry, never NaN/inf tool tips, never a TypeError/AttributeError."""

from __future__ import annotations

import pytest
import torchrc.robots

import torchrc
from torchrc.errors import KinematicsError, URDFError

BASE = """urdf: asimo.urdf
tips: {left: l_wrist_point, right: r_wrist_point}
active: [hip_yaw, l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow,
         r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow]
"""
WS = "workspace: {left_center: [0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75], scale: 1.0}\n"


def _urdf(tmp_path, old: str, new: str):
    text = torchrc.robots.urdf_path("asimo").read_text()
    assert old in text
    p = tmp_path / "asimo.urdf"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize("old, new, words", [
    ('<origin xyz="0 0 0.60" rpy="0 0 0"/>', '<origin xyz="0 1e308 0.4" rpy="0 0 0"/>',
     ["hip_z", "origin xyz", "absurdly large"]),
    ('<origin xyz="0 0 0.60" rpy="0 0 0"/>', '<origin xyz="0 0 0.60" rpy="0 1e200 0"/>',
     ["hip_z", "origin rpy", "absurdly large"]),
    ('<axis xyz="0 0 1"/>', '<axis xyz="0 1e-300 0"/>', ["hip_z", "axis", "normalised"]),
    ('<axis xyz="0 0 1"/>', '<axis xyz="0 1e300 0"/>', ["hip_z", "axis", "normalised"]),
])
def test_absurd_urdf_numbers_are_refused(tmp_path, old, new, words):
    p = _urdf(tmp_path, old, new)
    with pytest.raises(URDFError) as exc:
        torchrc.load_robot(p, left_tip="l_wrist_point", right_tip="r_wrist_point")
    assert all(w in str(exc.value) for w in words) and "asimo.urdf" in str(exc.value)


def _yaml(tmp_path, text):
    (tmp_path / "asimo.urdf").write_bytes(torchrc.robots.urdf_path("asimo").read_bytes())
    p = tmp_path / "robot.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("extra, words", [
    ("tool_frame: {left: {xyz: [0, 0, 1e300]}, right: {}}\n" + WS,
     ["tool_frame.left.xyz[2]", "magnitude"]),
    ("tool_frame: {left: [1, 2, 3], right: {}}\n" + WS, ["tool_frame.left", "mapping"]),
    ("tool_frame: {left: {xyz: '0 0 1'}, right: {}}\n" + WS, ["tool_frame.left.xyz", "3 numbers"]),
    ("exact_origins: 'false'\n" + WS, ["exact_origins", "YAML boolean"]),
    ("exact_origins: 1\n" + WS, ["exact_origins", "YAML boolean"]),
    ("locked: {l_wrist: 'zero'}\n" + WS, ["locked.l_wrist", "must be a number"]),
    ("locked: {l_wrist: 1e300}\n" + WS, ["locked.l_wrist", "magnitude"]),
    ("locked: [l_wrist]\n" + WS, ["locked", "mapping"]),
    ("weights: {hip_yaw: true}\n" + WS, ["weights.hip_yaw", "must be a number"]),
    ("controller: [1, 2]\n" + WS, ["controller", "mapping"]),
    ("workspace: [1, 2]\n", ["workspace", "mapping"]),
    ("workspace: {left_center: [0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75], "
     "scale: [1]}\n", ["workspace.scale", "must be a number"]),
    ("workspace: {left_center: [0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75], "
     "scale: 'one'}\n", ["workspace.scale", "must be a number"]),
    ("workspace: {left_center: [0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75], "
     "arm_length: 1e300}\n", ["workspace.arm_length", "magnitude"]),
    ("workspace: {left_center: [0.3, 0.25, 1e300], right_center: [0.3, -0.25, 0.75]}\n",
     ["workspace.left_center[2]", "magnitude"]),
    ("workspace: {left_center: [0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75], "
     "centre: [0, 0, 0]}\n", ["workspace: unknown keys ['centre']"]),
    ("workspace: {left_centre: [0.3, 0.25, 0.75], left_center: [0.3, 0.25, 0.75], "
     "right_center: [0.3, -0.25, 0.75]}\n", ["unknown keys ['left_centre']"]),
])
def test_yaml_value_errors_name_the_file(tmp_path, extra, words):
    p = _yaml(tmp_path, BASE + extra)
    with pytest.raises(KinematicsError) as exc:
        torchrc.load_robot(p)
    msg = str(exc.value)
    assert str(p) in msg and all(w in msg for w in words), msg


def test_yaml_wrong_types_for_names(tmp_path):
    for text, words in ((BASE.replace("urdf: asimo.urdf", "urdf: [asimo.urdf]") + WS, "urdf"),
                        (BASE.replace("active: [hip_yaw,", "active: [1,") + WS, "active"),
                        ("name: [x]\n" + BASE + WS, "name")):
        p = _yaml(tmp_path, text)
        with pytest.raises(KinematicsError, match=words) as exc:
            torchrc.load_robot(p)
        assert str(p) in str(exc.value)


def test_valid_values_still_load(tmp_path):
    p = _yaml(tmp_path, BASE + "exact_origins: true\nlocked: {l_wrist: 0.3}\n"
              "tool_frame: {left: {xyz: [0.01, 0, 0]}, right: {rpy: [0, 0, 0.1]}}\n" + WS)
    r = torchrc.load_robot(p)
    assert r.dof == 9 and r.description.exact_origins is True
