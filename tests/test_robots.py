"""Shipped robot descriptions (asimo; Talos, iCub, G1 through the ``robots`` extra) and bad input.

The real robots need example-robot-data (``pip install ".[robots]"``) and pinocchio (dev extra);
their tests skip with that reason when either is missing.
"""

from __future__ import annotations

import importlib.util
import warnings

import pytest
import torch
import torchrc.robots

import torchrc
from torchrc.data import placement
from torchrc.robot import KinematicsError
from torchrc.robot.description import load_description

REAL = ("talos", "icub", "g1")
HAVE_ERD = importlib.util.find_spec("example_robot_data") is not None or \
    importlib.util.find_spec("cmeel") is not None
try:
    from importlib import metadata
    metadata.distribution("example-robot-data")
except Exception:  # noqa: BLE001
    HAVE_ERD = False
HAVE_PIN = importlib.util.find_spec("pinocchio") is not None
needs_erd = pytest.mark.skipif(not HAVE_ERD, reason="example-robot-data not installed "
                               "(pip install '.[robots]')")
needs_pin = pytest.mark.skipif(not HAVE_PIN, reason="pinocchio not installed (pip install pin)")


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return torchrc.load_robot(name)


def test_asimo_description_is_the_paper_robot():
    r = _load("asimo")
    assert r.dof == 15 and r.adaptations == {}
    ws = placement(r)
    assert ws.is_paper
    assert torch.equal(ws.training_pattern(), torchrc.data.training_pattern())


@needs_erd
@needs_pin
@pytest.mark.parametrize("name", REAL)
def test_fk_matches_pinocchio_with_locked_joints(name):
    import pinocchio as pin

    r = _load(name)
    d = r.description
    model = pin.buildModelFromUrdf(str(d.urdf))
    data = model.createData()
    g = torch.Generator().manual_seed(0)
    for _ in range(5):
        q = r.lower + (r.upper - r.lower) * torch.rand(r.dof, generator=g, dtype=torch.float64)
        qp = pin.neutral(model)
        vals = {**d.locked, **dict(zip(r.joint_names, q.tolist()))}
        for jn, v in vals.items():
            j = model.getJointId(jn)
            if model.joints[j].nq == 1:
                qp[model.joints[j].idx_q] = v
            else:                       # continuous (cos, sin)
                qp[model.joints[j].idx_q:model.joints[j].idx_q + 2] = [torch.cos(torch.tensor(v)),
                                                                      torch.sin(torch.tensor(v))]
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        off = torch.tensor([[0.05, 0.02, -0.03], [0.04, -0.01, 0.02]], dtype=torch.float64)
        e = r.tool_tips(q, off)
        for h, tip in enumerate(d.tips):
            M = data.oMf[model.getFrameId(tip)]
            R = torch.tensor(M.rotation) @ d.tools[h][:3, :3]
            p = torch.tensor(M.translation) + torch.tensor(M.rotation) @ d.tools[h][:3, 3]
            ref = p + R @ off[h]
            assert (e[h] - ref).norm() <= 1e-6, (name, tip, (e[h] - ref).norm())


@needs_erd
@pytest.mark.parametrize("name", REAL)
def test_controller_reaches_scaled_training_pattern(name):
    r = _load(name)
    ts = torchrc.data.training_set(r)
    assert ts.d.shape == (1024, r.dof)
    # eq. (6) mean over the pattern (the ASIMO-like robot: 0.67 µm mean, 1.6 µm max)
    assert float(ts.residual.mean()) <= 1e-6 and float(ts.residual.max()) <= 2e-6


def _write(tmp_path, text, urdf="asimo.urdf"):
    src = torchrc.robots.urdf_path("asimo")
    (tmp_path / urdf).write_bytes(src.read_bytes())
    p = tmp_path / "robot.yaml"
    p.write_text(text)
    return p


BASE = """urdf: asimo.urdf
tips: {left: l_wrist_point, right: r_wrist_point}
active: [hip_yaw, l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow,
         r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow]
workspace: {left_center: [0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75], scale: 1.0}
"""


def test_own_description_locks_the_rest(tmp_path):
    r = _load(_write(tmp_path, BASE + "locked: {l_wrist: 0.3}\n"))
    assert r.dof == 9 and r.description.locked["l_wrist"] == 0.3
    full = _load("asimo")
    q = torch.zeros(9, dtype=torch.float64)
    qf = torch.zeros(15, dtype=torch.float64)
    qf[full.joint_names.index("l_wrist")] = 0.3
    off = torch.tensor([[0.05, 0.03, 0.0], [0.05, 0.0, 0.0]], dtype=torch.float64)
    assert torch.allclose(r.tool_tips(q, off), full.tool_tips(qf, off), atol=1e-7)


@pytest.mark.parametrize("edit, words", [
    (("tips: {left: l_wrist_point,", "tips: {left: nope_link,"), "nope_link"),
    (("active: [hip_yaw,", "active: [hip_wobble,"), "hip_wobble"),
    ((BASE, BASE + "locked: {hip_pitch: 2.0}\n"), "outside its limits"),
    (("tips: {left: l_wrist_point,", "tips: {left: base_link,"), "not below"),
])
def test_bad_descriptions_name_the_problem(tmp_path, edit, words):
    text = BASE.replace(*edit) if edit[0] != BASE else edit[1]
    with pytest.raises(KinematicsError, match=words):
        _load(_write(tmp_path, text))


def test_bad_description_from_cli_is_one_line(tmp_path, capsys):
    from torchrc.cli import main

    p = _write(tmp_path, BASE.replace("active: [hip_yaw,", "active: [hip_wobble,"))
    assert main(["demo", "--robot", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "hip_wobble" in err and "Traceback" not in err


def test_unreachable_workspace_is_refused(tmp_path):
    p = _write(tmp_path, BASE.replace("[0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75]",
                                      "[2.0, 0.25, 0.75], right_center: [2.0, -0.25, 0.75]"))
    r = _load(p)
    with pytest.raises(KinematicsError, match="not reachable"):
        torchrc.data.training_set(r, cache=False)


def test_checkpoint_of_another_robot_fails_clearly(tmp_path):
    from torchrc.training import build

    cli = build("mlp", ["--trainer.max_epochs=1", "--trainer.logger=false",
                        "--trainer.enable_checkpointing=false", "--trainer.callbacks=[]",
                        f"--trainer.default_root_dir={tmp_path}"])
    cli.trainer.fit(cli.model, cli.datamodule)
    ck = tmp_path / "m.ckpt"
    cli.trainer.save_checkpoint(ck)
    assert torchrc.load_model(ck, robot="asimo") is not None
    with pytest.raises(ValueError, match="trained for robot 'asimo', not 'talos'"):
        torchrc.load_model(ck, robot="talos")


def test_description_rejects_unknown_keys(tmp_path):
    with pytest.raises(KinematicsError, match="unknown keys"):
        load_description(_write(tmp_path, BASE + "wrkspace: {}\n"))


def test_missing_package_names_the_extra(tmp_path):
    from torchrc.robot.description import MissingPackageError

    p = _write(tmp_path, BASE.replace("urdf: asimo.urdf",
                                      "urdf: {package: no-such-robot-pkg, path: r/robot.urdf}"))
    with pytest.raises(MissingPackageError, match="no-such-robot-pkg.*torchrc\\[robots\\]"):
        load_description(p)


@needs_erd
def test_model_robot_sets_the_data_robot_and_output_width():
    from torchrc.training import build

    cli = build("mlp", ["--model.init_args.robot=g1", "--trainer.logger=false",
                        "--trainer.enable_checkpointing=false", "--trainer.callbacks=[]"])
    assert cli.datamodule.robot_name == "g1"
    assert cli.model.n_joints == 13 and cli.model.q_mean.shape == (13,)
