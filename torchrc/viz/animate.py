"""``torchrc animate``: the robot tracking a motion with its tools, learned vs controller.

For a motion (targets x*(t), offsets d(t), ``torchrc.viz.motions``) two trajectories::

    learned     q̂(t) = clamp(model.predict(x*, d))     the network's feed-forward answer
    controller  q(t)  = controller.track(x*, d)          the ground truth (WholeBodyController)

are drawn side by side as stick figures with their tools (red, wrist -> tool tip, as the paper's
figures), the targets and the tool-tip paths so far, and
each panel's eq. (6) error in mm. Frames are rendered off-screen by matplotlib's Agg canvas (CPU
only, no display, no GPU) and written by imageio: a ``.gif`` (Pillow) or an ``.mp4``
(imageio-ffmpeg). ``frames`` samples of the motion are drawn, evenly spaced.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from torchrc.errors import ExtraNotInstalledError
from torchrc.viz.motions import ANIMATIONS, motion

if TYPE_CHECKING:
    from torchrc.models.protocol import IKModel
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["FORMATS", "animate", "check_out", "render_frames"]

FORMATS = (".gif", ".mp4")


def _trajectories(robot, model, targets, offsets):
    from torchrc.robot import WholeBodyController

    ctrl = WholeBodyController(robot, backend="auto")
    with torch.no_grad():
        q_ctrl = ctrl.track(targets, offsets)
        q_hat = robot.clamp(torch.as_tensor(model.predict(targets, offsets)).to(q_ctrl))
    return {"learned": q_hat, "controller": q_ctrl}


def _segments(pts, pairs) -> np.ndarray:
    """Line segments (pairs of point indices) as one polyline broken by NaN rows: (3·P, 3)."""
    out = np.full((3 * len(pairs), 3), np.nan)
    for k, (a, b) in enumerate(pairs):
        out[3 * k], out[3 * k + 1] = pts[a], pts[b]
    return out


def render_frames(robot: ToolKinematics, runs: dict, targets: torch.Tensor,
                  offsets: torch.Tensor, frames: int, *, title: str = "",
                  size: tuple[float, float] = (9.6, 4.8), dpi: int = 100) -> np.ndarray:
    """Draw ``frames`` evenly spaced samples of each run side by side.

    Each panel: the stick figure (grey), both tools (red, wrist -> tool tip), the targets
    (black crosses), the right target's path (grey) and tool-tip path (blue) so far, and the
    eq. (6) error per hand in the title. The artists are made once and moved per frame.

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    runs : dict of str to Tensor (T, n)
        Panel label -> joint angles.
    targets : Tensor, shape (T, 2, 3)
        Targets (m).
    offsets : Tensor, shape (T, 2, 3)
        Tool offsets (m).
    frames : int
        Frames to draw.
    title : str, optional
        The figure's title.
    size : tuple of (float, float), default (9.6, 4.8)
        Figure size (in).
    dpi : int, default 100
        Resolution.

    Returns
    -------
    ndarray, shape (frames, H, W, 3)
        The frames, uint8.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    T = targets.shape[0]
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= T:
        raise ValueError(f"frames must be an int in [1, {T}] (the motion's samples), got {frames!r}")
    idx = np.linspace(0, T - 1, frames).round().astype(int)
    x = targets.cpu().numpy()
    with torch.no_grad():
        geo = {}
        for k, q in runs.items():
            pts, edges = robot.skeleton(q)
            geo[k] = (pts.cpu().numpy(), robot.wrists(q).cpu().numpy(),
                      robot.tool_tips(q, offsets).cpu().numpy())
    allp = np.concatenate([g[0].reshape(-1, 3) for g in geo.values()] + [x.reshape(-1, 3)])
    lo, hi = allp.min(0), allp.max(0)
    c, half = (lo + hi) / 2, float((hi - lo).max()) / 2 * 1.05
    fig = Figure(figsize=size, dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    panels = []
    for i, label in enumerate(runs):
        ax = fig.add_subplot(1, len(runs), i + 1, projection="3d")
        ax.set_xlim(c[0] - half, c[0] + half)
        ax.set_ylim(c[1] - half, c[1] + half)
        ax.set_zlim(c[2] - half, c[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(15, 30)
        ax.set_xticklabels([])
        ax.set_yticklabels([])
        ax.set_zticklabels([])
        art = {"body": ax.plot([], [], [], "-", color="0.3", lw=3, solid_capstyle="round")[0],
               "tools": ax.plot([], [], [], "-", color="red", lw=2.5)[0],
               "tips": ax.plot([], [], [], "o", color="red", ms=3)[0],
               "targets": ax.plot([], [], [], "x", color="black", ms=7, label="targets")[0],
               "tpath": ax.plot([], [], [], "-", color="0.6", lw=1.5, label="target path")[0],
               "epath": ax.plot([], [], [], "-", color="tab:blue", lw=1.5,
                                label="tool tip")[0]}
        ax.legend(loc="upper left", fontsize=7)
        panels.append((label, ax, art))
    out = []
    for t in idx:
        for label, ax, art in panels:
            pts, wr, tips = (g[t] for g in geo[label])
            art["body"].set_data_3d(*_segments(pts, edges).T)
            seg = np.concatenate([wr[:, None], tips[:, None], np.full((2, 1, 3), np.nan)], 1)
            art["tools"].set_data_3d(*seg.reshape(-1, 3).T)
            art["tips"].set_data_3d(*tips.T)
            art["targets"].set_data_3d(*x[t].T)
            art["tpath"].set_data_3d(*x[: t + 1, 1].T)
            art["epath"].set_data_3d(*geo[label][2][: t + 1, 1].T)
            e = np.linalg.norm(tips - x[t], axis=-1) * 1e3
            ax.set_title(f"{label}: error {e[0]:.1f} / {e[1]:.1f} mm", fontsize=10)
        fig.suptitle(f"{title}  (sample {t + 1}/{T})", fontsize=11)
        canvas.draw()
        out.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return np.stack(out)


def check_out(out: str | os.PathLike) -> Path:
    """The output path, checked.

    Parameters
    ----------
    out : str or os.PathLike
        The animation file.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValueError
        It does not end in one of ``FORMATS``.
    """
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ValueError(f"--out must end in {' or '.join(FORMATS)}, got '{out.name}'")
    return out


def animate(model: IKModel, robot: ToolKinematics, motion_name: str, out: str | os.PathLike, *,
            frames: int = 48, fps: float = 12.0, n: int | None = None, dpi: int = 100) -> Path:
    """Write the animation of a motion to a .gif or .mp4 file.

    Parameters
    ----------
    model : IKModel
        A trained model of the protocol for ``robot``.
    robot : ToolKinematics
        Its robot.
    motion_name : str
        One of ``ANIMATIONS``.
    out : str or os.PathLike
        The file (.gif or .mp4).
    frames : int, default 48
        Frames.
    fps : float, default 12.0
        Frames per second.
    n : int, optional
        Samples of the motion (default: the paper's length, ``torchrc.viz.motions.motion``).
    dpi : int, default 100
        Resolution of the 9.6 x 4.8 in frames.

    Returns
    -------
    Path
        The path written.
    """
    out = check_out(out)
    if motion_name not in ANIMATIONS:
        raise KeyError(f"unknown motion '{motion_name}'; animate offers {list(ANIMATIONS)}")
    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps must be finite and > 0, got {fps}")
    if isinstance(dpi, bool) or not isinstance(dpi, int) or not 10 <= dpi <= 400:
        raise ValueError(f"dpi must be an int in [10, 400], got {dpi!r}")
    try:
        import imageio.v3 as iio
    except ImportError:
        raise ExtraNotInstalledError("animate needs imageio: pip install 'torchrc[viz]'") from None
    targets, offsets = motion(motion_name, robot, n=n)
    runs = _trajectories(robot, model, targets, offsets)
    imgs = render_frames(robot, runs, targets, offsets, frames,
                         title=f"{robot.name}, {motion_name}", dpi=dpi)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.part{out.suffix}")
    try:
        if out.suffix.lower() == ".gif":
            iio.imwrite(tmp, imgs, extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            try:
                import imageio_ffmpeg  # noqa: F401
            except ImportError:
                raise ExtraNotInstalledError("an .mp4 needs imageio-ffmpeg: pip install "
                                        "'torchrc[viz]' (or write a .gif)") from None
            import imageio.v2 as iio2

            with iio2.get_writer(tmp, format="FFMPEG", fps=fps, macro_block_size=1) as w:
                for im in imgs:
                    w.append_data(im)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return out
