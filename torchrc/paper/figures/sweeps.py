"""Figures of the generalization sweeps: error curves (Fig. 5/7 bottom) and trajectories (top)."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
import torch

from torchrc.robot.kinematics import ToolKinematics

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["aggregate", "plot_error_curves", "plot_model_comparison", "plot_trajectories"]

_XLABEL = {"spatial": "circle radius [cm]", "tool": "offset length [cm]"}


def aggregate(rows: Iterable[dict], sweep: str, model: str, by: str | None = "offset") -> dict:
    """One curve per group of a sweep's rows: mean and std over seeds per parameter.

    Parameters
    ----------
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    sweep : str
        The sweep.
    model : str
        The model's name.
    by : {"offset", None}
        ``"offset"``: one curve per offset/direction; ``None``: one curve, averaged over the
        offsets first (per seed), then mean/std over seeds.

    Returns
    -------
    dict
        group -> (parameters (P,), mean (P,), std (P,)) arrays (m).
    """
    per = defaultdict(list)  # (group, parameter, seed) -> errors
    for r in rows:
        if r["sweep"] != sweep or r["model"] != model:
            continue
        group = r["offset"] if by == "offset" else "all"
        per[(group, r["parameter"], r["seed"])].append(r["error"])
    curves = defaultdict(lambda: defaultdict(list))
    for (group, p, _seed), errs in per.items():
        curves[group][p].append(float(np.mean(errs)))
    out = {}
    for group, pts in curves.items():
        ps = np.array(sorted(pts))
        out[group] = (ps, np.array([np.mean(pts[p]) for p in ps]),
                      np.array([np.std(pts[p]) for p in ps]))
    return out


def _band(ax, x, m, s, label, **kw):
    line, = ax.plot(x, m, marker="o", ms=3, label=label, **kw)
    if np.any(s > 0):
        ax.fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.2)
    return line


def plot_error_curves(rows: Sequence[dict], sweep: str, model: str, *,
                      reference: str | None = "controller", title: str | None = None,
                      paper_marks: Iterable[tuple[float, float, str]] | None = None,
                      ax: Axes | None = None) -> Figure:
    """Fig. 5 / 7 bottom: error [cm] vs radius / length, one line (± std band) per offset.

    Parameters
    ----------
    rows : sequence of dict
        Sweep rows.
    sweep : str
        ``"spatial"`` or ``"tool"``.
    model : str
        The model's name.
    reference : str or None, default "controller"
        A model drawn as a dotted floor line (``None``: none).
    title : str, optional
        The axes' title.
    paper_marks : iterable of (x, y, text), optional
        Values the paper states (x, y in the plotted cm), drawn as red stars.
    ax : matplotlib.axes.Axes, optional
        An axes to draw into.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 4))
    else:
        fig = ax.figure
    for group, (p, m, s) in sorted(aggregate(rows, sweep, model).items()):
        _band(ax, p * 100, m * 100, s * 100, group)
    if reference:
        ref = aggregate(rows, sweep, reference, by=None).get("all")
        if ref is not None:
            ax.plot(ref[0] * 100, ref[1] * 100, "k:", lw=1, label=f"{reference} (floor)")
    for x, y, text in paper_marks or ():
        ax.plot([x], [y], "r*", ms=10)
        ax.annotate(text, (x, y), textcoords="offset points", xytext=(5, 5), color="r", fontsize=8)
    ax.set_xlabel(_XLABEL.get(sweep, "parameter"))
    ax.set_ylabel("tool-tip error, eq. (6) [cm]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"{model}: {sweep} sweep (mean ± std over seeds)")
    return fig


def plot_model_comparison(rows: Sequence[dict], models: Iterable[str], *,
                          reference: str | None = "controller") -> Figure:
    """Spatial and tool sweeps side by side, one line per model (averaged over offsets/directions,
    ± std over seeds).

    Parameters
    ----------
    rows : sequence of dict
        Sweep rows.
    models : iterable of str
        Model names.
    reference : str or None, default "controller"
        A model drawn as a dotted floor line (``None``: none).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, sweep in zip(axes, ("spatial", "tool")):
        low = np.inf                                   # the lowest model value on this axis
        for model in models:
            cur = aggregate(rows, sweep, model, by=None).get("all")
            if cur is None:
                continue
            p, m, s = cur
            _band(ax, p * 100, m * 100, s * 100, model)
            low = min(low, float(np.min(m)) * 100)
        ref = aggregate(rows, sweep, reference, by=None).get("all") if reference else None
        bottom = low / 3 if np.isfinite(low) and low > 0 else None
        if ref is not None:
            p, m, _ = ref
            m = m * 100
            # the controller's floor (~1e-5 cm) would stretch the log axis over four empty
            # decades: it is drawn at the axis' bottom when below it, its value in the legend
            below = bottom is not None and float(np.max(m)) < bottom
            ax.plot(p * 100, np.maximum(m, bottom) if below else m, color="k", ls=":",
                    label=f"{reference} (floor{f', ≤ {float(np.max(m)):.0e} cm, drawn at the axis bottom' if below else ''})")
        ax.set_xlabel(_XLABEL[sweep])
        ax.set_ylabel("tool-tip error [cm]")
        ax.set_yscale("log")
        if bottom is not None:
            ax.set_ylim(bottom=bottom)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        ax.set_title(f"{sweep} sweep, mean over {'offsets' if sweep == 'spatial' else 'directions'}")
    fig.tight_layout()
    return fig


def plot_trajectories(robot: ToolKinematics, runs: Sequence[tuple], *, title: str,
                      ax: Axes | None = None) -> Figure:
    """Fig. 5 / 7 top: target and reached tool-tip paths in the target plane (y–z).

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    runs : sequence of tuple
        (label, q (T, n), targets (T, 2, 3), offsets (2, 3)) per run.
    title : str
        The axes' title.
    ax : matplotlib.axes.Axes, optional
        An axes to draw into.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 4.5))
    else:
        fig = ax.figure
    colors = plt.cm.viridis(np.linspace(0.05, 0.9, max(len(runs), 1)))
    for (label, q, targets, offsets), c in zip(runs, colors):
        with torch.no_grad():
            tips = robot.tool_tips(robot.clamp(torch.as_tensor(q, dtype=robot.dtype)),
                                   torch.as_tensor(offsets, dtype=robot.dtype)).numpy()
        t = torch.as_tensor(targets).numpy()
        for h in range(2):
            closed_t = np.concatenate([t[:, h], t[:1, h]])
            ax.plot(closed_t[:, 1], closed_t[:, 2], "--", color="0.6", lw=0.8)
            ax.plot(tips[:, h, 1], tips[:, h, 2], "-", color=c, lw=1.2,
                    label=label if h == 1 else None)
    ax.set_xlabel("y [m] (left +)")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal")
    ax.invert_xaxis()  # seen from behind the robot: its left hand on the left
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title)
    return fig
