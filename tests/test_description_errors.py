"""robot.yaml mistakes a new user makes are errors naming the file and the problem."""

import re
import warnings
from importlib import metadata

import pytest
import torchrc.robots

import torchrc
from torchrc.errors import KinematicsError
from torchrc.robot.description import load_description

BASE = """urdf: asimo.urdf
tips: {left: l_wrist_point, right: r_wrist_point}
active: [hip_yaw, l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow,
         r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow]
workspace: {left_center: [0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75], scale: 1.0}
"""


def _write(tmp_path, text):
    (tmp_path / "asimo.urdf").write_bytes(torchrc.robots.urdf_path("asimo").read_bytes())
    p = tmp_path / "robot.yaml"
    p.write_text(text)
    return p


def _load(p):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return torchrc.load_robot(str(p))


def test_default_posture_outside_the_limits_is_an_error(tmp_path):
    p = _write(tmp_path, BASE + "default_posture: {l_elbow: 0.5, hip_yaw: 0.1}\n")
    with pytest.raises(KinematicsError, match=r"robot\.yaml: default_posture outside the joint "
                                              r"limits: l_elbow = 0\.5"):
        _load(p)
    _load(_write(tmp_path, BASE + "default_posture: {l_elbow: -0.5}\n"))   # inside: fine


def test_weights_must_be_positive(tmp_path):
    with pytest.raises(KinematicsError, match=r"weights of \['hip_yaw'\] must be > 0"):
        _load(_write(tmp_path, BASE + "weights: {hip_yaw: 0}\n"))


def test_locked_out_of_limits_names_the_yaml(tmp_path):
    p = _write(tmp_path, BASE + "locked: {hip_pitch: 2.0}\n")
    with pytest.raises(KinematicsError, match=re.escape(str(p)) + r": locked: hip_pitch = 2\.0 is "
                                              "outside its limits"):
        load_description(p)


def test_a_missing_urdf_file_is_named(tmp_path):
    p = _write(tmp_path, BASE.replace("urdf: asimo.urdf", "urdf: nowhere/asimo.urdf"))
    with pytest.raises(KinematicsError, match="relative to the yaml's folder"):
        load_description(p)


def _erd_files():
    try:
        return [str(f) for f in metadata.distribution("example-robot-data").files or ()]
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data not installed")


@pytest.mark.parametrize("path, words", [
    ("/talos_data/robots/talos_reduced.urdf", "must be relative"),
    ("talos_data/../talos_data/robots/talos_reduced.urdf", "must be relative"),
    ("talos_data//robots/talos_reduced.urdf", "must be relative"),
    ("talos_data/robots/no_such.urdf", "has no file"),
    ("", "must be a file path"),
])
def test_wrong_package_path_forms_are_errors(tmp_path, path, words):
    _erd_files()
    p = _write(tmp_path, BASE.replace("urdf: asimo.urdf",
                                      f"urdf: {{package: example-robot-data, path: '{path}'}}"))
    with pytest.raises(KinematicsError, match=words):
        load_description(p)


def test_an_ambiguous_package_path_is_an_error(tmp_path):
    names = [f.rsplit("/", 1)[-1] for f in _erd_files() if f.endswith(".urdf")]
    twice = sorted({n for n in names if names.count(n) > 1})
    assert twice, "example-robot-data has no two URDFs of one name"
    p = _write(tmp_path, BASE.replace("urdf: asimo.urdf",
                                      f"urdf: {{package: example-robot-data, path: {twice[0]}}}"))
    with pytest.raises(KinematicsError, match="matches [0-9]+ files"):
        load_description(p)


def test_the_shipped_package_paths_still_resolve():
    for name in ("talos", "icub", "g1"):
        try:
            d = load_description(name)
        except torchrc.errors.MissingPackageError:
            pytest.skip("example-robot-data not installed")
        assert d.urdf.is_file()


def test_unreachable_workspace_names_hand_offset_and_binding_limits(tmp_path):
    p = _write(tmp_path, BASE.replace("[0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75]",
                                      "[0.45, 0.25, 0.75], right_center: [0.45, -0.25, 0.75]"))
    with pytest.raises(KinematicsError) as exc:
        torchrc.data.training_set(_load(p), cache=False)
    msg = str(exc.value)
    assert re.search(r"(left|right) hand, offset (default|x-off|y-off|z-off) \[", msg), msg
    assert re.search(r"misses by up to [0-9.]+ mm on [0-9]+/256 samples", msg), msg
    assert re.search(r"[lr]_elbow at its upper limit 0\.000", msg), msg   # the arm is stretched
