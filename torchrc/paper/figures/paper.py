"""The paper's figures from a reproduction: Fig. 2a, 2b, 4, 5 (top, bottom), 6a, 6b, 7 (top,
bottom) and a model comparison. ``write_figures`` saves them as PNGs and returns their paths."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import torch

from torchrc.paper.figures.postures import draw_postures, save
from torchrc.paper.figures.sweeps import plot_error_curves, plot_model_comparison, plot_trajectories
from torchrc.robot.kinematics import ToolKinematics
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from torchrc.data.groundtruth import TrainingSet

__all__ = ["fig_line", "fig_static_postures", "figure_files", "write_figures"]


def fig_static_postures(robot: ToolKinematics, q_by_offset: dict, offsets: dict,
                        target: TensorLike, title: str, ax: Axes | None = None) -> Figure:
    """Fig. 2a / 6a: the same target reached with several offsets, postures overlaid.

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    q_by_offset : dict of str to TensorLike
        Offset name -> joint angles (T, n) (the last sample is drawn).
    offsets : dict of str to TensorLike (2, 3)
        Offset name -> offsets (m).
    target : TensorLike, shape (2, 3)
        The target (m).
    title : str
        The axes' title.
    ax : matplotlib.axes.Axes, optional
        A 3-D axes to draw into.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    names = list(q_by_offset)
    q = torch.stack([torch.as_tensor(q_by_offset[n])[-1] for n in names])
    o = torch.stack([torch.as_tensor(offsets[n]) for n in names])
    return draw_postures(robot, q, o, targets=torch.as_tensor(target), ax=ax, labels=names,
                         title=title, view=(10, -35))


def fig_line(robot: ToolKinematics, q: TensorLike, targets: TensorLike, offsets: TensorLike,
             title: str, ax: Axes | None = None) -> Figure:
    """Fig. 2b / 6b: a straight-line motion: postures, tool-tip path (blue), wrist path (green).

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    q : TensorLike, shape (T, n)
        The motion's joint angles (first, middle and last posture drawn).
    targets : TensorLike, shape (T, 2, 3)
        Its targets (m).
    offsets : TensorLike, shape (2, 3)
        Its offsets (m).
    title : str
        The axes' title.
    ax : matplotlib.axes.Axes, optional
        A 3-D axes to draw into.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    q = torch.as_tensor(q, dtype=robot.dtype)
    q = robot.clamp(q)
    idx = [0, q.shape[0] // 2, q.shape[0] - 1]
    with torch.no_grad():
        tips = robot.tool_tips(q, torch.as_tensor(offsets, dtype=robot.dtype))[:, 1]
        wrist = robot.wrists(q)[:, 1]
    return draw_postures(robot, q[idx], offsets, ax=ax, title=title, view=(10, -35), paths={
        "target line:k": torch.as_tensor(targets)[:, 1], "tool tip:blue": tips,
        "wrist:green": wrist})


def _pair(draw_left, draw_right, title):
    fig = plt.figure(figsize=(11, 5.5))
    a = fig.add_subplot(1, 2, 1, projection="3d")
    b = fig.add_subplot(1, 2, 2, projection="3d")
    draw_left(a)
    draw_right(b)
    fig.suptitle(title)
    return fig


def figure_files(order: Sequence[str]) -> list[str]:
    """The file names ``write_figures`` writes.

    Parameters
    ----------
    order : sequence of str
        Model names, as given to ``write_figures``.

    Returns
    -------
    list of str
        File names relative to the figure folder.
    """
    names = ["fig4_training_pattern.png", "fig2a_controller_offsets.png",
             "fig2b_controller_line.png", "fig6a_network_offsets.png", "fig6b_network_line.png",
             "fig5_top_trajectories.png", "fig7_top_circle_ytest.png"]
    for name in order:
        sfx = "" if name == order[0] else f"_{name}"
        names += [f"fig5_bottom{sfx}.png", f"fig7_bottom{sfx}.png"]
    return names + (["comparison.png"] if len(order) > 1 else [])


def write_figures(folder: str | os.PathLike, robot: ToolKinematics, rows: Sequence[dict],
                  models: Mapping, ref_q: dict, training: TrainingSet,
                  order: Sequence[str]) -> dict:
    """Write every figure into ``folder``.

    Parameters
    ----------
    folder : str or os.PathLike
        The figure folder.
    robot : ToolKinematics
        The models' robot.
    rows : sequence of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    models : mapping of str to IKModel
        Name -> trained model (first seed).
    ref_q : dict
        Controller postures by case key (``torchrc.eval.sweeps.reference``).
    training : TrainingSet
        The training set (Fig. 4).
    order : sequence of str
        Model names; the first is the one shown in Fig. 5–7 (top) and 6.

    Returns
    -------
    dict
        Figure name -> path.
    """
    from torchrc.data import placement
    from torchrc.eval.sweeps import Case, spatial_cases, test_cases
    from torchrc.paper.figures.groundtruth import figure_2a, figure_2b, figure_4

    folder = Path(folder)
    paths = {}
    main = order[0]
    model = models[main]
    ws = placement(robot)          # the robot's workspace (the paper's for the ASIMO-like robot)
    TEST_OFFSETS, TRAIN_OFFSETS = ws.test_offsets, ws.train_offsets
    STATIC_TARGET, LINE_START, LINE_END = ws.static_target, ws.line_start, ws.line_end
    tcases = {c.key: c for c in test_cases(ws=ws)}

    paths["fig4"] = save(figure_4(None if ws.is_paper else training.targets[:training.segment_length]),
                         folder / "fig4_training_pattern.png")
    static_keys = [("test-static", 0.0, n) for n in TEST_OFFSETS]
    target = torch.tensor(STATIC_TARGET)
    gt_static = {k[2]: ref_q[k] for k in static_keys if k in ref_q}
    line_key = ("test-line", 0.0, "z-test")
    lc: Case = tcases[line_key]
    # Fig. 2a / 2b draw the reference postures the sweeps already hold (same target, offsets, line)
    paths["fig2a"] = save(figure_2a(robot, target=target, offsets=TEST_OFFSETS, postures=gt_static
                                    if len(gt_static) == len(TEST_OFFSETS) else None),
                          folder / "fig2a_controller_offsets.png")
    paths["fig2b"] = save(figure_2b(robot, start=LINE_START, end=LINE_END, offset=lc.offsets,
                                    left=ws.left_center,
                                    n=lc.targets.shape[0],
                                    q=ref_q.get(line_key)),
                          folder / "fig2b_controller_line.png")

    with torch.no_grad():
        net_static = {k[2]: model.predict(tcases[k].targets, tcases[k].offsets) for k in static_keys}
        net_line = model.predict(lc.targets, lc.offsets)
    paths["fig6a"] = save(_pair(
        lambda ax: fig_static_postures(robot, net_static, TEST_OFFSETS, target, f"{main}", ax=ax),
        lambda ax: fig_static_postures(robot, gt_static, TEST_OFFSETS, target, "controller", ax=ax),
        "Fig. 6a: one target with the three test offsets (network left, ground truth right)"),
        folder / "fig6a_network_offsets.png")
    paths["fig6b"] = save(_pair(
        lambda ax: fig_line(robot, net_line, lc.targets, lc.offsets, f"{main}", ax=ax),
        lambda ax: fig_line(robot, ref_q[line_key], lc.targets, lc.offsets, "controller", ax=ax),
        "Fig. 6b: straight line with offset z-test (network left, ground truth right)"),
        folder / "fig6b_network_line.png")

    radii = sorted({r["parameter"] for r in rows if r["sweep"] == "spatial"})
    runs = []
    with torch.no_grad():
        for c in spatial_cases(radii, {"x-off": TRAIN_OFFSETS["x-off"]}, ws=ws):
            runs.append((f"r = {c.parameter * 100:.0f} cm", model.predict(c.targets, c.offsets),
                         c.targets, c.offsets))
    paths["fig5_top"] = save(plot_trajectories(robot, runs, title=f"Fig. 5 top: {main}, offset "
                                               "x-off, right circles, left fixed (dashed: targets)"),
                             folder / "fig5_top_trajectories.png")
    yk = ("test-circle", 0.0, "y-test")
    with torch.no_grad():
        qy = model.predict(tcases[yk].targets, tcases[yk].offsets)
    paths["fig7_top"] = save(plot_trajectories(robot, [("y-test", qy, tcases[yk].targets,
                                                        tcases[yk].offsets)],
                                               title=f"Fig. 7 top: {main}, untrained offset y-test"),
                             folder / "fig7_top_circle_ytest.png")
    for name in order:
        sfx = "" if name == main else f"_{name}"
        paths[f"fig5_bottom{sfx}"] = save(plot_error_curves(
            rows, "spatial", name, paper_marks=[(20, 4, "paper: < 4 cm at 20 cm")],
            title=f"Fig. 5 bottom: {name}, error vs circle radius"),
            folder / f"fig5_bottom{sfx}.png")
        paths[f"fig7_bottom{sfx}"] = save(plot_error_curves(
            rows, "tool", name, title=f"Fig. 7 bottom: {name}, error vs offset length"),
            folder / f"fig7_bottom{sfx}.png")
    if len(order) > 1:
        paths["comparison"] = save(plot_model_comparison(rows, order),
                                   folder / "comparison.png")
    return paths
