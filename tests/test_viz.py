"""The viewer and the animations: the URDF posed by yourdfpy agrees with torchrc's kinematics,
a real (headless Chromium) browser shows the robot where the camera projects it, a target moved
through viser's server API changes the joint angles and the displayed error, the solvers answer
what the forward kinematics says, ``animate`` writes the frames it was asked for, and bad input
is one error line."""

import os
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

import torchrc
from torchrc.cli import main

pytest.importorskip("viser")   # the viz extra; `make setup` installs it (dev)
pytest.importorskip("imageio")

from torchrc.viz.motions import MOTIONS, motion  # noqa: E402
from torchrc.viz.scene import urdf_config  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    """An (untrained, small) reservoir checkpoint for the ASIMO-like robot."""
    import lightning as L

    from torchrc.models.reservoir_ik import ReservoirIK

    path = tmp_path_factory.mktemp("viz") / "tiny.ckpt"
    trainer = L.Trainer(logger=False, enable_checkpointing=False, max_epochs=0,
                        enable_progress_bar=False, enable_model_summary=False)
    trainer.strategy.connect(ReservoirIK(robot="asimo", n_reservoir=30, seed=0))
    trainer.save_checkpoint(path)
    return path


@pytest.fixture(scope="module")
def viewer(ckpt, robot):
    from torchrc.viz.app import Viewer

    with Viewer(robot, torchrc.load_model(ckpt), port=_free_port(), play_samples=6) as v:
        yield v


@pytest.fixture(scope="module")
def browser(viewer, tmp_path_factory):
    """A headless Chromium showing the viewer; -> its viser client handle."""
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium): no browser "
                    "test of the viewer")
    profile = tmp_path_factory.mktemp("chromium")
    p = subprocess.Popen([CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu",
                          "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                          "--window-size=1100,800", f"--user-data-dir={profile}",
                          "--no-first-run", "--disable-background-timer-throttling",
                          "--disable-renderer-backgrounding",
                          "--disable-backgrounding-occluded-windows", viewer.url],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)   # Debian's chromium is a wrapper script: the
    # browser is its child, so the whole process group is stopped at the end
    try:
        end = time.monotonic() + 90
        while not viewer.server.get_clients() and time.monotonic() < end and p.poll() is None:
            time.sleep(0.2)
        clients = list(viewer.server.get_clients().values())
        if not clients:
            pytest.fail("headless chromium did not connect to the viewer within 90 s")
        yield clients[0]
    finally:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


def _render(viewer, client, hw=(240, 320)):
    cam = viewer.camera
    return client.get_render(*hw, wxyz=cam.wxyz, position=cam.position, fov=cam.fov,
                             timeout=120).astype(float)


def _robot_box(viewer, hw):
    """The pixel bounding box (u0, v0), (u1, v1) of the posed robot: its URDF meshes (posed by
    yourdfpy as the viewer poses them) and tool tips, through the camera's projection."""
    rb, dr = viewer.robot, viewer.drawing
    dr.urdf.update_cfg(dr.config(dr.q))
    verts = dr.urdf.scene.dump(concatenate=True).vertices
    with torch.no_grad():
        tips = rb.tool_tips(dr.q, viewer.offsets).numpy()
    uv = viewer.camera.project(np.concatenate([verts, tips]), *hw)
    return uv.min(0), uv.max(0)


# ---------------------------------------------------------------- without a browser
def test_import_torchrc_loads_no_viewer_package():
    code = ("import sys, torchrc, torchrc.viz.app, torchrc.viz.animate, torchrc.viz.commands; "
            "print(sorted(m for m in ('viser', 'yourdfpy', 'imageio', 'trimesh') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("name", ["asimo", "talos"])
def test_urdf_posed_by_yourdfpy_matches_torchrc(name):
    # the meshes are posed by yourdfpy's own forward kinematics from urdf_config(q): its wrist
    # frames (times the description's tool frames) must be torchrc's
    import yourdfpy

    try:
        rb = torchrc.load_robot(name)
    except torchrc.errors.MissingPackageError as exc:
        pytest.skip(str(exc))
    u = yourdfpy.URDF.load(rb.path, load_meshes=False, build_collision_scene_graph=False,
                           load_collision_meshes=False)
    limits = {n: (j.limit.lower, j.limit.upper) if j.limit is not None else (None, None)
              for n, j in zip(u.actuated_joint_names, u.actuated_joints)}
    g = torch.Generator().manual_seed(1)
    tools = rb.adaptations.get("tools")
    for _ in range(3):
        q = rb.lower + (rb.upper - rb.lower) * torch.rand(rb.dof, generator=g, dtype=rb.dtype)
        u.update_cfg(urdf_config(rb, u.actuated_joint_names, q, limits))
        ours = rb.wrist_frames(q).numpy()
        for h, link in enumerate(rb.wrist_links):
            T = u.get_transform(link)
            if tools is not None:
                T = T @ tools[h].numpy()
            np.testing.assert_allclose(T[:3, :4], ours[h, :3, :4], atol=1e-6)


def test_solvers_answer_what_the_kinematics_says(viewer):
    s, rb = viewer.solvers, viewer.robot
    x = motion("circle", rb, n=4)[0][1].clone()
    d = torch.tensor([[0.05, 0.0, 0.0], [0.10, 0.0, 0.0]], dtype=rb.dtype)
    for name in s.names:
        a = s.solve(name, x, d)
        err = torch.linalg.vector_norm(rb.tool_tips(a.q, d) - x, dim=-1)
        torch.testing.assert_close(a.error, err)
        if a.q_ff is not None:
            torch.testing.assert_close(
                a.error_ff, torch.linalg.vector_norm(rb.tool_tips(a.q_ff, d) - x, dim=-1))
            assert float(a.error.max()) <= float(a.error_ff.max()) + 1e-12   # refinement helps
    ctrl = s.solve("controller", x, d)
    assert float(ctrl.error.max()) < 1e-4 and ctrl.q_ff is None
    with pytest.raises(ValueError, match="unknown solver"):
        s.solve("oracle", x, d)


def test_motions_lie_in_the_workspace(robot):
    pl = torchrc.data.placement(robot)
    for name in MOTIONS:
        x, d = motion(name, robot, n=12)
        assert x.shape == d.shape and x.shape[1:] == (2, 3) and torch.isfinite(x).all()
        torch.testing.assert_close(x[..., 0], torch.full_like(x[..., 0], pl.plane_x))
    x, _ = motion("eight", robot, n=8)   # the figure-eight crosses the centre at θ = 0 and π
    torch.testing.assert_close(x[0, 1], torch.tensor(pl.right_center, dtype=x.dtype))
    torch.testing.assert_close(x[4, 1], torch.tensor(pl.right_center, dtype=x.dtype))
    assert motion("table2", robot, n=5)[1].unique(dim=0).shape[0] == 3
    with pytest.raises(KeyError, match="unknown motion"):
        motion("spiral", robot)


def test_moving_a_target_changes_joints_and_readout(viewer):
    viewer.solver.value = "model"
    viewer.adapt.value = False
    viewer.run(seconds=0.2)
    q0, text0 = viewer.drawing.q.clone(), viewer.readout.content
    x = viewer.targets.clone()
    x[1] += torch.tensor([0.0, 0.06, 0.08], dtype=x.dtype)
    viewer.gizmos[1].position = tuple(x[1].tolist())      # viser's server API, as a drag would
    t0 = time.monotonic()
    solved = viewer.run(seconds=0.5)                       # bounded: returns by itself
    assert time.monotonic() - t0 >= 0.5 and solved == 1    # one change, one solve
    assert (viewer.drawing.q - q0).abs().max() > 1e-3
    assert viewer.readout.content != text0
    err = torch.linalg.vector_norm(viewer.robot.tool_tips(viewer.drawing.q, viewer.offsets) - x,
                                   dim=-1)
    assert f"| refined error (mm) | {1e3 * err[0]:.1f} / {1e3 * err[1]:.1f} |" in \
        viewer.readout.content


def test_adapt_learns_online_and_plots(viewer):
    viewer.solver.value = "model"
    viewer.adapt.value = True
    w0 = viewer.solvers.model.reservoir.weight.detach().clone()
    try:
        for _ in range(5):
            assert viewer.tick()          # adapting: every cycle is a network step and update
    finally:
        viewer.adapt.value = False
    assert len(viewer.solvers.history) == 5
    assert viewer.plot.data[1].shape == (5,)
    np.testing.assert_allclose(viewer.plot.data[1], np.asarray(viewer.solvers.history) * 1e3)
    assert (viewer.solvers.model.reservoir.weight - w0).abs().max() > 0


def test_play_a_motion_moves_the_targets(viewer):
    x, _ = motion("line", viewer.robot, n=viewer.play_samples)
    viewer.play("line")
    for t in range(x.shape[0]):
        viewer.tick()
        torch.testing.assert_close(viewer.targets, x[t])
    viewer.tick()
    assert not viewer.playing


# ---------------------------------------------------------------- in a browser
def test_browser_shows_the_robot_in_its_projected_box(viewer, browser, tmp_path):
    import imageio.v3 as iio

    viewer.solver.value = "controller"
    viewer.update(force=True)
    hw = (240, 320)
    time.sleep(1.0)
    with_robot = _render(viewer, browser, hw)
    iio.imwrite(tmp_path / "viewer.png", with_robot.astype(np.uint8))
    assert with_robot.std() > 10                    # not blank
    viewer.drawing.visible = False
    viewer.ghost.visible = False
    try:
        time.sleep(0.5)
        without = _render(viewer, browser, hw)
    finally:
        viewer.drawing.visible = True
    changed = np.abs(with_robot - without).max(-1) > 40      # (H, W): the robot's pixels
    iio.imwrite(tmp_path / "without.png", without.astype(np.uint8))
    iio.imwrite(tmp_path / "changed.png", (changed * 255).astype(np.uint8))
    (u0, v0), (u1, v1) = _robot_box(viewer, hw)
    pad = 4                                          # pixels: antialiasing, the tools' width
    uu, vv = np.meshgrid(np.arange(hw[1]), np.arange(hw[0]))
    inside = (uu >= u0 - pad) & (uu <= u1 + pad) & (vv >= v0 - pad) & (vv <= v1 + pad)
    assert changed[inside].mean() > 0.15             # the robot fills part of its box
    assert changed.sum() > 250
    assert changed[~inside].sum() < 0.02 * changed.sum()   # and is (almost) nowhere else


def test_browser_sees_a_moved_target(viewer, browser):
    viewer.solver.value = "no model"
    viewer.update(force=True)
    time.sleep(0.5)
    before = _render(viewer, browser)
    x = viewer.targets.clone()
    x[0] += torch.tensor([0.0, 0.05, 0.10], dtype=x.dtype)
    viewer.gizmos[0].position = tuple(x[0].tolist())
    viewer.run(seconds=0.3)
    time.sleep(0.5)
    after = _render(viewer, browser)
    assert (np.abs(after - before).max(-1) > 40).sum() > 100


# ---------------------------------------------------------------- command line
def test_animate_writes_the_frames(ckpt, tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "eight.gif"
    assert main(["animate", "--ckpt", str(ckpt), "--motion", "eight", "--out", str(out),
                 "--frames", "4", "--dpi", "40"]) == 0
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 4 and frames.shape[-1] in (3, 4)
    assert frames.std() > 5
    assert "wrote" in capsys.readouterr().out


def test_animate_mp4(ckpt, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as iio2

    out = tmp_path / "line.mp4"
    assert main(["animate", "--ckpt", str(ckpt), "--motion", "line", "--out", str(out),
                 "--frames", "3", "--dpi", "40"]) == 0
    with iio2.get_reader(out, format="FFMPEG") as r:
        assert r.count_frames() == 3


@pytest.mark.parametrize("argv, message", [
    (["view", "--robot", "nao"], "unknown robot 'nao'"),
    (["animate", "--ckpt", "CKPT", "--motion", "line", "--robot", "talos", "--out", "x.gif"],
     "trained for robot 'asimo', not 'talos'"),
    (["view", "--ckpt", "CKPT", "--robot", "talos"], "trained for robot 'asimo', not 'talos'"),
    (["animate", "--ckpt", "CKPT", "--motion", "line", "--out", "x.avi"], "must end in .gif"),
])
def test_bad_input_is_one_error_line(argv, message, ckpt, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [str(ckpt) if a == "CKPT" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.gif").exists()


def test_view_on_a_port_in_use_takes_the_next(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["view", "--port", str(port), "--seconds", "0.2"]) == 0
    out = capsys.readouterr().out
    assert f"port {port} is in use; serving on http://127.0.0.1:" in out
    served = int(out.split("serving on http://127.0.0.1:")[1].split()[0])
    assert served != port
