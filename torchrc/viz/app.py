"""``torchrc view``: the robot in a browser, the learned IK answering under the mouse.

``Viewer`` serves a viser scene on 127.0.0.1:

* the robot with its meshes (``RobotDrawing``), both tools as red
  segments wrist -> tool tip; the feed-forward posture as a transparent ghost;
* a draggable target gizmo per hand and three tool-offset sliders per hand (wrist frame W);
* a readout of the feed-forward and refined error (mm, eq. 6), refinement steps and solve time;
* buttons that play the motions of ``torchrc.viz.motions`` (training circle, 2x circle,
  line, figure-eight, Table II tests);
* a solver selector (the checkpoint's model, "no model", the controller) and an ``adapt``
  toggle: the model learns online while it runs (feedback-error learning), its feed-forward
  error plotted live.

The control loop is ``Viewer.run``: every ``period`` seconds ``Viewer.tick`` reads the
gizmos, sliders and selectors (so a target moved through viser's server API is answered the same
way as one dragged in the browser), solves when something changed (every tick while adapting or
playing), and redraws. ``run(seconds=...)`` stops by itself; without it, at Ctrl-C.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import torch

from torchrc.types import TensorLike
from torchrc.viz.camera import view_of
from torchrc.viz.motions import MOTIONS, motion
from torchrc.viz.scene import GHOST_COLOR, RobotDrawing, require_viz
from torchrc.viz.solvers import Answer, Solvers

if TYPE_CHECKING:
    from torchrc.models.protocol import IKModel
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["Viewer"]

HANDS = ("left", "right")


class Viewer:
    """The viewer's server, scene, GUI and control loop (module docstring).

    Parameters
    ----------
    robot : ToolKinematics
        The robot to show.
    model : IKModel, optional
        A trained model of the protocol for ``robot`` (None: "no model" and the controller).
    port : int, default 8080
        The port to serve on (127.0.0.1); if it is taken the next free one is used and
        ``port_note`` says so.
    steps : int, default 3
        ``HybridIK``'s refinement steps.
    tol : float, default 1e-4
        ``HybridIK``'s tolerance (m).
    play_samples : int, default 128
        Samples per motion played by the buttons.
    """

    def __init__(self, robot: ToolKinematics, model: IKModel | None = None, *, port: int = 8080,
                 steps: int = 3, tol: float = 1e-4, play_samples: int = 128) -> None:
        viser = require_viz()
        self.robot = robot
        self.solvers = Solvers(robot, model, steps=steps, tol=tol)
        self.server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
        self.port = self.server.get_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.port_note = None if self.port == port else \
            f"port {port} is in use; serving on {self.url}"
        self.play_samples = int(play_samples)
        ctrl = self.solvers.controller
        pl_targets, pl_offsets = motion("circle", robot, n=4)
        self.offsets = pl_offsets[0].clone()
        q0 = ctrl.default_posture.clone()
        self.drawing = RobotDrawing(self.server, robot, "/robot")
        self.ghost = RobotDrawing(self.server, robot, "/ghost", urdf=self.drawing.urdf,
                                  color=GHOST_COLOR)
        self._build_scene(pl_targets, q0)
        self._build_gui(robot)
        self.answer = None
        self._last = None
        self._playing = None
        self._frame = 0
        self._closed = False
        self.targets = self._read_targets()
        self.update(force=True)

    # ------------------------------------------------------------------ construction
    def _build_scene(self, pl_targets, q0) -> None:
        sc = self.server.scene
        self.drawing.show(q0, self.offsets)
        with torch.no_grad():
            pts, _ = self.robot.skeleton(q0)
        # the posed meshes' bounds (yourdfpy's scene at q0): the floor under the feet
        pts = np.concatenate([pts.cpu().numpy(), np.asarray(self.drawing.urdf.scene.bounds)])
        self.camera = view_of(np.concatenate([pts, pl_targets.reshape(-1, 3).numpy()]))
        self.server.initial_camera.position = self.camera.position
        self.server.initial_camera.look_at = self.camera.target
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        sc.set_up_direction("+z")
        sc.add_grid("/floor", width=2.0, height=2.0, position=(0.0, 0.0, float(pts[:, 2].min())))
        scale = float(np.ptp(pts, axis=0).max()) * 0.15
        start = pl_targets[0].numpy()
        self.gizmos = [sc.add_transform_controls(f"/target/{h}", scale=scale,
                                                 disable_rotations=True,
                                                 position=tuple(start[i]))
                       for i, h in enumerate(HANDS)]
        self._target_marks = sc.add_point_cloud("/target/points", points=start.astype(np.float32),
                                                colors=(20, 20, 20), point_size=0.02,
                                                point_shape="diamond")

    def _build_gui(self, robot) -> None:
        gui = self.server.gui
        gui.add_markdown(f"**{robot.name}**: {robot.dof} joints; drag the targets")
        self.solver = gui.add_dropdown("solver", options=self.solvers.names,
                                       initial_value=self.solvers.names[0])
        self.adapt = gui.add_checkbox("adapt (learn online)", initial_value=False,
                                      disabled=not self.solvers.can_adapt)
        self.show_ghost = gui.add_checkbox("feed-forward ghost", initial_value=True)
        self.readout = gui.add_markdown("")
        self.sliders = []
        lim = 0.3 * max(1.0, float(getattr(getattr(robot, "workspace", None), "scale", 1.0)))
        for i, h in enumerate(HANDS):
            with gui.add_folder(f"{h} tool offset (m, wrist frame)"):
                self.sliders.append([gui.add_slider(f"{h} {a}", min=-lim, max=lim, step=0.005,
                                                    initial_value=float(self.offsets[i, k]))
                                     for k, a in enumerate("xyz")])
        with gui.add_folder("motions"):
            for name, label in MOTIONS.items():
                gui.add_button(label).on_click(lambda _, n=name: self.play(n))
            self.stop_button = gui.add_button("stop")
            self.stop_button.on_click(lambda _: self.play(None))
        self.plot = gui.add_uplot(
            data=(np.zeros(1), np.zeros(1)),
            series=({"label": "sample"}, {"label": "feed-forward error (mm)", "stroke": "red"}),
            title="feed-forward error while adapting", aspect=1.6)

    # ------------------------------------------------------------------ state
    def _read_targets(self) -> torch.Tensor:
        return torch.tensor(np.array([g.position for g in self.gizmos]), dtype=self.robot.dtype)

    def _read_offsets(self) -> torch.Tensor:
        return torch.tensor([[s.value for s in hand] for hand in self.sliders],
                            dtype=self.robot.dtype)

    def set_targets(self, targets: TensorLike) -> None:
        """Move both target gizmos (what dragging them does).

        Parameters
        ----------
        targets : TensorLike, shape (2, 3)
            Targets (m).
        """
        t = np.asarray(torch.as_tensor(targets), dtype=float).reshape(2, 3)
        for g, p in zip(self.gizmos, t):
            g.position = tuple(p)

    def set_offsets(self, offsets: TensorLike) -> None:
        """Set the tool-offset sliders.

        Parameters
        ----------
        offsets : TensorLike, shape (2, 3)
            Tool offsets (m).
        """
        d = np.asarray(torch.as_tensor(offsets), dtype=float).reshape(2, 3)
        for hand, row in zip(self.sliders, d):
            for s, v in zip(hand, row):
                s.value = float(v)

    def play(self, name: str | None) -> None:
        """Start playing a motion, or stop.

        Parameters
        ----------
        name : str or None
            One of ``MOTIONS``; ``None`` stops.
        """
        if name is None:
            self._playing = None
            return
        n = max(2, self.play_samples // 3) if name == "table2" else self.play_samples
        self._playing = motion(name, self.robot, n=n)
        self._frame = 0

    @property
    def playing(self) -> bool:
        """Whether a motion is playing."""
        return self._playing is not None

    # ------------------------------------------------------------------ loop
    def tick(self) -> bool:
        """One control cycle: advance a playing motion, read the inputs, solve if needed,
        redraw. Returns True when it solved."""
        if self._playing is not None:
            xs, ds = self._playing
            if self._frame >= xs.shape[0]:
                self._playing = None
            else:
                self.set_targets(xs[self._frame])
                self.set_offsets(ds[self._frame])
                self._frame += 1
        return self.update()

    def update(self, force: bool = False) -> bool:
        """Solve and redraw if the targets, offsets or selectors changed.

        Parameters
        ----------
        force : bool, default False
            Solve even if nothing changed (it always solves while adapting).

        Returns
        -------
        bool
            Whether it solved.
        """
        x, d = self._read_targets(), self._read_offsets()
        adapt = bool(self.adapt.value) and self.solver.value == "model"
        key = (tuple(x.flatten().tolist()), tuple(d.flatten().tolist()), self.solver.value)
        if not force and not adapt and key == self._last:
            return False
        self._last = key
        self.targets, self.offsets = x, d
        a = self.solvers.solve(self.solver.value, x, d, adapt=adapt)
        self.answer = a
        self.drawing.show(a.q, d)
        self._target_marks.points = x.numpy().astype(np.float32)
        ghost = a.q_ff is not None and bool(self.show_ghost.value)
        if ghost:
            self.ghost.show(a.q_ff, d)
        self.ghost.visible = ghost
        self.readout.content = self.readout_text(a)
        if adapt and self.solvers.history:
            h = np.asarray(self.solvers.history) * 1e3
            self.plot.data = (np.arange(h.size, dtype=float), h)
        return True

    @staticmethod
    def readout_text(a: Answer) -> str:
        """The readout's markdown for an answer.

        Parameters
        ----------
        a : Answer
            A solved query.

        Returns
        -------
        str
            A markdown table (errors in mm, steps, time in ms).
        """
        mm = [f"{1e3 * float(e):.1f}" for e in a.error]
        ff = "—" if a.ff_mean is None else (
            " / ".join(f"{1e3 * float(e):.1f}" for e in a.error_ff) if a.error_ff is not None
            else f"{1e3 * a.ff_mean:.1f} (mean)")
        what = "iterations" if a.solver == "controller" else "refinement steps"
        return (f"| | left / right |\n|---|---|\n| feed-forward error (mm) | {ff} |\n"
                f"| refined error (mm) | {mm[0]} / {mm[1]} |\n| {what} | {a.steps} |\n"
                f"| solve time (ms) | {1e3 * a.seconds:.1f} |")

    def run(self, seconds: float | None = None, period: float = 0.05) -> int:
        """The control loop: ``tick`` every ``period`` s.

        Parameters
        ----------
        seconds : float, optional
            How long to run (None: until Ctrl-C).
        period : float, default 0.05
            Seconds per tick.

        Returns
        -------
        int
            The number of ticks that solved.
        """
        solved = 0
        end = None if seconds is None else time.monotonic() + float(seconds)
        try:
            while end is None or time.monotonic() < end:
                t0 = time.monotonic()
                solved += bool(self.tick())
                time.sleep(max(0.0, period - (time.monotonic() - t0)))
        except KeyboardInterrupt:
            pass
        return solved

    def close(self) -> None:
        """Stop the server (once; later calls do nothing)."""
        if not self._closed:
            self._closed = True
            self.server.stop()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
