"""``--robot PATH.yaml`` works wherever a name works: a robot is its description's ``name``."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from torchrc import cli

ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def _copy_asimo(folder: Path, name: str = "myrobot") -> Path:
    """The shipped ASIMO-like robot under another name, in a folder outside ``robots/``."""
    folder.mkdir(parents=True)
    shutil.copy(ROBOTS / "asimo" / "asimo.urdf", folder / "asimo.urdf")
    text = (ROBOTS / "asimo" / "robot.yaml").read_text().replace("name: asimo", f"name: {name}")
    assert f"name: {name}" in text
    (folder / "robot.yaml").write_text(text)
    return folder / "robot.yaml"


def test_identity_is_the_description_name(tmp_path):
    from torchrc.robot.load import robot_identity, robot_spec

    yaml = _copy_asimo(tmp_path / "x")
    assert robot_identity(yaml) == robot_identity(yaml.parent) == "myrobot"
    assert robot_identity("asimo") == robot_identity(ROBOTS / "asimo" / "robot.yaml") == "asimo"
    assert robot_spec(yaml) == str(yaml.resolve()) and robot_spec("asimo") == "asimo"


def test_hybrid_accepts_a_model_of_the_yaml_path(tmp_path):
    """A model trained with ``robot=<path>/robot.yaml`` belongs to the robot of that name."""
    from torchrc.baselines.mlp import MLPIK

    import torchrc

    yaml = _copy_asimo(tmp_path / "x")
    robot = torchrc.load_robot(str(yaml))
    assert robot.name == "myrobot"
    torchrc.HybridIK(MLPIK(robot=str(yaml)), robot)   # refused before: the path is not 'myrobot'
    with pytest.raises(ValueError, match="trained for robot 'myrobot', not 'asimo'"):
        torchrc.HybridIK(MLPIK(robot=str(yaml)), torchrc.load_robot("asimo"))


def test_reproduce_quick_with_a_robot_yaml_from_outside_the_repo(tmp_path):
    yaml = _copy_asimo(tmp_path / "x")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "torchrc.cli", "reproduce", "--quick", "--robot",
                        str(yaml), "--models", "mlp", "--seeds", "1", "--out", str(out),
                        "--no-progress"], cwd=elsewhere, capture_output=True, text=True,
                       timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    report = (out / "report.md").read_text()
    assert "Closed loop" in report                   # the section that refused the path
    import torchrc

    model = torchrc.load_model(out / "checkpoints" / "mlp-seed0.ckpt", robot="myrobot")
    assert model.robot.name == "myrobot"             # the recorded path loads from anywhere


def test_an_error_line_starts_on_its_own_line(monkeypatch, capsys, tmp_path):
    """An error raised while a progress bar is open is printed below it, not glued onto it."""
    import torchrc.paper.reproduce as rp

    def failing(*args, **kwargs):
        from tqdm.auto import tqdm

        bar = tqdm(total=10, desc="mlp seed 0 sweeps", leave=False)
        bar.update(3)
        raise ValueError("the workspace is not reachable")

    monkeypatch.setattr(rp, "_reproduce", failing)
    assert cli.main(["reproduce", "--quick", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    before, sep, _ = err.partition("torchrc reproduce: error: the workspace is not reachable")
    assert sep and (before == "" or before.endswith("\n")), repr(err)
