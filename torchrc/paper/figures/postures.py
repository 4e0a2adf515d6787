"""3-D stick figures of the robot with its tools, like the paper's Fig. 1, 2 and 6."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib.pyplot as plt
import numpy as np
import torch

from torchrc.robot.kinematics import ToolKinematics
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["draw_postures", "ground_height", "save"]


def save(fig: Figure, path: str | os.PathLike) -> Path:
    """Save a figure as PNG (creating the folder, atomically) and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or os.PathLike
        The PNG file.

    Returns
    -------
    Path
        ``path``.
    """
    from torchrc.paper.outputs import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:  # never half a PNG under the output name
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)
    return path


def ground_height(robot: ToolKinematics, q: TensorLike | None = None) -> float:
    """The ground under the robot: the lowest point of its skeleton.

    E.g. the soles of locked legs; 0 for a robot whose root is on the ground (the ASIMO-like
    one). Figures stand the robot on it instead of on z = 0.

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    q : TensorLike, shape (n,), optional
        The posture (default: every joint at 0, clamped).

    Returns
    -------
    float
        The height (m).
    """
    if q is None:
        q = robot.clamp(torch.zeros(robot.dof, dtype=robot.dtype))
    with torch.no_grad():
        pts, _ = robot.skeleton(torch.as_tensor(q, dtype=robot.dtype))
    return float(pts[..., 2].min())


def _set_limits(ax, robot, pts: np.ndarray, extra: list) -> None:
    """Axis limits from what is drawn: the robot stands on ``ground_height``, equal scales."""
    allp = np.concatenate([pts.reshape(-1, 3)] + [e.reshape(-1, 3) for e in extra])
    ground = min(ground_height(robot), float(allp[:, 2].min()))
    top = float(allp[:, 2].max()) + 0.15
    lo, hi = allp[:, :2].min(0), allp[:, :2].max(0)
    half = max(float((hi - lo).max()) / 2 + 0.1, 0.3)
    cx, cy = (lo + hi) / 2
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_zlim(ground, top)
    ax.set_box_aspect((1.0, 1.0, (top - ground) / (2 * half)))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):   # few, small ticks: none overlap
        axis.set_major_locator(plt.MaxNLocator(4))
    ax.tick_params(labelsize=7, pad=0)


def draw_postures(robot: ToolKinematics, q: TensorLike, offsets: TensorLike,
                  targets: TensorLike | None = None, *,
                  paths: Mapping[str, TensorLike] | None = None, ax: Axes | None = None,
                  title: str | None = None, colors: Sequence[Any] | None = None,
                  view: tuple[float, float] = (15, -60), path: str | os.PathLike | None = None,
                  labels: Sequence[str] | None = None) -> Figure:
    """Draw one or several postures overlaid.

    The axes fit what is drawn, with the ground at ``ground_height(robot)`` (not z = 0).

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    q : TensorLike, shape (n,) or (P, n)
        Joint angles.
    offsets : TensorLike, shape (2, 3) or (P, 2, 3)
        Tool-tip offsets; drawn in red from wrist to tool tip.
    targets : TensorLike, shape (..., 2, 3) or (..., 3), optional
        Target points, drawn as black crosses.
    paths : mapping of str to TensorLike (T, 3), optional
        Trajectories by label (e.g. the wrist path in green and the tool-tip path in blue, as in
        Fig. 2b); a label may end in ``":color"`` to pick the colour.
    ax : matplotlib.axes.Axes, optional
        An existing 3-D axes to draw into; otherwise a new figure is made.
    title : str, optional
        The axes' title.
    colors : sequence of matplotlib colours, optional
        One per posture.
    view : tuple of (float, float), default (15, -60)
        Elevation and azimuth (degrees).
    path : str or os.PathLike, optional
        Save the PNG there.
    labels : sequence of str, optional
        One legend entry per posture (its colour), e.g. the offsets' names.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    q = torch.as_tensor(q, dtype=robot.dtype)
    if q.ndim == 1:
        q = q.unsqueeze(0)
    if q.ndim != 2:
        raise ValueError(f"q must have shape (15,) or (P, 15), got {tuple(q.shape)}")
    P = q.shape[0]
    d = torch.as_tensor(offsets, dtype=robot.dtype)
    if d.ndim == 2:
        d = d.expand(P, 2, 3)
    if d.shape != (P, 2, 3):
        raise ValueError(f"offsets must have shape (2, 3) or ({P}, 2, 3), got {tuple(d.shape)}")
    with torch.no_grad():
        pts, edges = robot.skeleton(q)
        wrists = robot.wrists(q)
        tips = robot.tool_tips(q, d)
    pts, wrists, tips = pts.cpu().numpy(), wrists.cpu().numpy(), tips.cpu().numpy()
    names = robot.frame_names
    head = names.index("head") if "head" in names else None

    if ax is None:
        fig = plt.figure(figsize=(6, 6))
        ax = fig.add_subplot(projection="3d")
    else:
        fig = ax.figure
    colors = colors or plt.cm.viridis(np.linspace(0.1, 0.8, P)) if P > 1 else ["0.25"]
    if labels is not None and len(labels) != P:
        raise ValueError(f"labels must name each of the {P} postures, got {len(labels)}")
    for p in range(P):
        c = colors[p]
        alpha = 1.0 if P == 1 else 0.75
        if labels is not None:
            ax.plot([], [], "-", color=c, lw=3, label=str(labels[p]))
        for a, b in edges:
            seg = pts[p, [a, b]]
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "-", color=c, lw=3, alpha=alpha,
                    solid_capstyle="round")
        ax.scatter(*pts[p].T, color=c, s=8, alpha=alpha)
        if head is not None:
            hp = pts[p, head]
            ax.scatter([hp[0]], [hp[1]], [hp[2] + 0.1], color=c, s=300, alpha=0.5)
        for h in range(2):
            seg = np.stack([wrists[p, h], tips[p, h]])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "-", color="red", lw=2.5)
            ax.scatter(*tips[p, h], color="red", s=12)
    extra = [tips]
    if targets is not None:
        t = np.asarray(torch.as_tensor(targets).detach().cpu(), dtype=float).reshape(-1, 3)
        ax.scatter(t[:, 0], t[:, 1], t[:, 2], marker="x", color="black", s=40, label="targets")
        extra.append(t)
    for label, pth in (paths or {}).items():
        label, _, color = label.partition(":")
        pth = np.asarray(torch.as_tensor(pth).detach().cpu(), dtype=float).reshape(-1, 3)
        ax.plot(pth[:, 0], pth[:, 1], pth[:, 2], "-", lw=1.5, color=color or None, label=label)
        extra.append(pth)
    if targets is not None or paths or labels is not None:
        ax.legend(loc="upper left", fontsize=8)
    _set_limits(ax, robot, pts, extra)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(*view)
    if title:
        ax.set_title(title)
    if path is not None:
        save(fig, path)
    return fig
