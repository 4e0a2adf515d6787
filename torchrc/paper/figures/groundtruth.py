"""Figures of the ground truth: Fig. 2a (one target, several tools), Fig. 2b (a straight-line
tool-tip motion and the wrist's path), Fig. 4 (the training pattern).

Each function returns a matplotlib Figure and saves a PNG when ``path`` is given. The postures
come from the whole-body controller (``torchrc.robot.control``): passed in (``reproduce`` gives the
sweep reference postures it already holds) or solved here.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
import torch

from torchrc.data import (
    LEFT_CENTER,
    LINE_END,
    LINE_START,
    RIGHT_CENTER,
    TEST_OFFSETS,
    default_controller,
    ground_truth,
    line,
    training_pattern,
)
from torchrc.paper.figures.postures import draw_postures, save
from torchrc.robot.control import WholeBodyController
from torchrc.robot.kinematics import ToolKinematics
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["figure_2a", "figure_2b", "figure_4"]

#: samples of the Fig. 2b line: those of the ``test-line`` sweep (Fig. 6b)
LINE_SAMPLES = 50


def figure_2a(robot: ToolKinematics | None = None,
              controller: WholeBodyController | None = None, *,
              target: TensorLike | None = None, offsets: Mapping[str, TensorLike] | None = None,
              postures: Mapping[str, TensorLike] | None = None,
              path: str | os.PathLike | None = None,
              view: tuple[float, float] = (18, -105)) -> Figure:
    """Fig. 2a: the same target reached with different tool-tip offsets.

    The legend shows each posture's tool-tip residual (max over the hands).

    Parameters
    ----------
    robot : ToolKinematics, optional
        Default the controller's, else ASIMO.
    controller : WholeBodyController, optional
        Solves the postures (default ``WholeBodyController(robot)``).
    target : TensorLike, shape (2, 3), optional
        [left, right] target (m); default the two circle centres.
    offsets : mapping of str to TensorLike (2, 3), optional
        Default Table II's test offsets x-test, y-test, z-test on the right hand (the left hand
        holds its target).
    postures : mapping of str to TensorLike, optional
        Offset name -> joint angles (n,) or (T, n) (the last sample is drawn) already solved for
        ``target`` (e.g. the ``test-static`` sweep's reference postures); default: the
        controller solves them here.
    path : str or os.PathLike, optional
        Save the PNG there.
    view : tuple of (float, float), default (18, -105)
        Elevation and azimuth (degrees).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (closed when saved).
    """
    ctrl = default_controller(robot, controller) if postures is None or robot is None else None
    robot = ctrl.robot if ctrl is not None else robot
    offsets = dict(TEST_OFFSETS if offsets is None else offsets)
    tgt = torch.tensor([LEFT_CENTER, RIGHT_CENTER], dtype=torch.float64) if target is None \
        else torch.as_tensor(target, dtype=torch.float64)
    if tgt.shape != (2, 3):
        raise ValueError(f"target must have shape (2, 3) [left, right], got {tuple(tgt.shape)}")
    O = torch.stack([torch.as_tensor(o, dtype=torch.float64) for o in offsets.values()])
    if postures is None:
        q, res = ctrl.solve(tgt.expand(len(O), 2, 3), O, return_residual=True)
    else:
        missing = [n for n in offsets if n not in postures]
        if missing:
            raise KeyError(f"postures has no entry for offset(s) {missing}")
        q = torch.stack([torch.as_tensor(postures[n], dtype=robot.dtype).reshape(-1, robot.dof)[-1]
                         for n in offsets])
        with torch.no_grad():
            res = torch.linalg.vector_norm(robot.tool_tips(q, O.to(robot.dtype)) - tgt.to(robot.dtype),
                                           dim=-1)
    colors = plt.cm.tab10(np.arange(len(O)))
    fig = draw_postures(robot, q, O, targets=tgt, colors=list(colors), view=view,
                        title="Fig. 2a: one target, offsets " + ", ".join(offsets))
    ax = fig.axes[0]
    for c, name, r in zip(colors, offsets, res.amax(-1).tolist()):
        ax.plot([], [], "-", color=c, lw=3, label=f"{name} (residual {r * 1e3:.2g} mm)")
    ax.legend(loc="upper left", fontsize=8)
    if path is not None:
        save(fig, path)
    return fig


def figure_2b(robot: ToolKinematics | None = None,
              controller: WholeBodyController | None = None, *,
              start: TensorLike = LINE_START, end: TensorLike = LINE_END,
              offset: TensorLike | None = None, n: int = LINE_SAMPLES, postures: int = 5,
              q: TensorLike | None = None, path: str | os.PathLike | None = None,
              view: tuple[float, float] = (22, -40), left: TensorLike = LEFT_CENTER) -> Figure:
    """Fig. 2b: the right tool tip moves along a straight line (blue) with a constant offset;
    the wrist point's path (green) is strongly curved.

    Parameters
    ----------
    robot : ToolKinematics, optional
        Default the controller's, else ASIMO.
    controller : WholeBodyController, optional
        Tracks the line (default ``WholeBodyController(robot)``).
    start : TensorLike, shape (3,)
        The right target's line starts here (m).
    end : TensorLike, shape (3,)
        And ends here (m).
    offset : TensorLike, shape (2, 3), optional
        The constant offset (default z-test, as in Fig. 6b).
    n : int, default LINE_SAMPLES
        Samples of the motion.
    postures : int, default 5
        Evenly spaced postures drawn.
    q : TensorLike, shape (n, n_joints), optional
        The motion's joint angles already tracked (e.g. the ``test-line`` sweep's reference
        postures); default: the controller tracks the line here.
    path : str or os.PathLike, optional
        Save the PNG there.
    view : tuple of (float, float), default (22, -40)
        Elevation and azimuth (degrees).
    left : TensorLike, shape (3,)
        The left hand's fixed target (m).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (closed when saved).
    """
    ctrl = default_controller(robot, controller) if q is None or robot is None else None
    robot = ctrl.robot if ctrl is not None else robot
    off = TEST_OFFSETS["z-test"] if offset is None else torch.as_tensor(offset, dtype=torch.float64)
    L = line(start, end, n, left=left)
    if q is None:
        q = ground_truth(L, off, controller=ctrl)
    else:
        q = torch.as_tensor(q, dtype=robot.dtype)
        if q.shape != (n, robot.dof):
            raise ValueError(f"q must have shape ({n}, {robot.dof}) for the {n}-sample line, "
                             f"got {tuple(q.shape)}")
    with torch.no_grad():
        tips = robot.tool_tips(q, off)[:, 1]
        wrists = robot.wrists(q)[:, 1]
    idx = torch.linspace(0, n - 1, max(postures, 1)).round().long()
    fig = draw_postures(robot, q[idx], off, targets=L[[0, -1], 1],
                        paths={"tool-tip path:blue": tips, "wrist path:green": wrists},
                        view=view, title="Fig. 2b: straight tool-tip line, constant offset")
    if path is not None:
        save(fig, path)
    return fig


def figure_4(pattern: TensorLike | None = None, *,
             path: str | os.PathLike | None = None) -> Figure:
    """Fig. 4: the training pattern, both tool tips in the target plane (y-z, seen from the
    robot's front) with their directions and revolutions, and their coordinates over time.

    Parameters
    ----------
    pattern : TensorLike, shape (T, 2, 3), optional
        Default ``torchrc.data.training_pattern``.
    path : str or os.PathLike, optional
        Save the PNG there.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (closed when saved).
    """
    P = training_pattern() if pattern is None else torch.as_tensor(pattern, dtype=torch.float64)
    if P.ndim != 3 or P.shape[1:] != (2, 3):
        raise ValueError(f"pattern must have shape (T, 2, 3), got {tuple(P.shape)}")
    P = P.cpu().numpy()
    T = P.shape[0]
    t = np.arange(T)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 3.8), gridspec_kw={"width_ratios": [1.5, 1]})
    for h, (name, color) in enumerate((("left", "C0"), ("right", "C1"))):
        y, z = P[:, h, 1], P[:, h, 2]
        ax.plot(np.append(y, y[0]), np.append(z, z[0]), "-", color=color, lw=1.5)
        ax.plot(y, z, ".", color=color, ms=2.5)
        # direction arrows every 1/8 of the pattern and the number of revolutions
        for k in range(0, T, max(T // 8, 1)):
            k2 = (k + 1) % T
            ax.annotate("", xy=(y[k2], z[k2]), xytext=(y[k], z[k]),
                        arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.2,
                                    "mutation_scale": 12})
        ang = np.unwrap(np.arctan2(z - z.mean(), y - y.mean()))
        revs = (ang[-1] - ang[0] + (ang[1] - ang[0])) / (2 * np.pi)
        sense = "counter-clockwise" if revs > 0 else "clockwise"
        ax.text(y.mean(), z.mean(), f"{name} hand\n{abs(revs):.0f} rev.\n{sense}", ha="center",
                va="center", fontsize=8, color=color)
        ax.plot(y[0], z[0], "o", color="red", ms=5)
        ax.text(y[0], z[0] - 0.012, "start", color="red", ha="center", va="top", fontsize=8)
    # y grows to the right: the view of someone facing the robot (its left hand on the right)
    ax.set_aspect("equal")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"training pattern, {T} samples, plane x = {P[0, 0, 0]:.2f} m (front view)")
    for h, (name, ls) in enumerate((("left", "-"), ("right", "--"))):
        ax2.plot(t, P[:, h, 1], ls, color="C0", label=f"{name} y")
        ax2.plot(t, P[:, h, 2], ls, color="C3", label=f"{name} z")
    ax2.set_xlabel("sample (5 Hz)")
    ax2.set_ylabel("position [m]")
    ax2.set_title("coordinates over time")
    ax2.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig
