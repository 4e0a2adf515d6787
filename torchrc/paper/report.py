"""Summaries of sweep rows and the markdown report of ``torchrc reproduce``.

Rows come from ``torchrc.eval.sweeps`` (one per model, sweep, parameter, offset, seed); the named
summaries and their statistics (``select``, ``seed_stat``, ``worst``) are those of
``torchrc.eval.summaries``.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from torchrc.eval.summaries import (
    HELDOUT_OFFSETS,
    HELDOUT_SHAPES,
    SPATIAL_20,
    SPATIAL_LE_15,
    TEST_CIRCLE,
    TEST_LINE,
    TEST_STATIC,
    TESTS,
    TOOL_15,
    TOOL_LE_10,
    seed_stat,
    select,
    worst,
)
from torchrc.paper.outputs import atomic_path, atomic_write_text

__all__ = ["select", "seed_stat", "worst", "fmt_cm", "write_csv", "main_table", "comparison_table",
           "targets_table", "heldout_table", "train_table", "write_report",
           "paper_checks", "TARGETS", "COMPARISON"]

#: issue targets (m) for the reservoir: (label, summary, target)
TARGETS = [
    ("spatial, every training offset, r ≤ 15 cm", SPATIAL_LE_15, 0.015),
    ("spatial, r = 20 cm", SPATIAL_20, 0.02),
    ("tool, every direction, length ≤ 10 cm", TOOL_LE_10, 0.015),
    ("tool, every direction, length 15 cm", TOOL_15, 0.02),
    ("Table II test offsets, circle", TEST_CIRCLE, 0.015),
    ("Table II test offsets, line", TEST_LINE, 0.015),
    ("Table II test offsets, static", TEST_STATIC, 0.015),
]
#: columns of the model comparison
COMPARISON = (SPATIAL_LE_15, SPATIAL_20, TOOL_LE_10, TOOL_15, TESTS, HELDOUT_SHAPES, HELDOUT_OFFSETS)


def fmt_cm(mean: float | None, std: float | None = None) -> str:
    """A length in metres as centimetres for the tables.

    Parameters
    ----------
    mean : float or None
        The value (m); ``None`` or nan gives ``"–"``.
    std : float, optional
        Its spread (m), added as ``" ± s"`` unless nan.

    Returns
    -------
    str
        E.g. ``"1.23 ± 0.04"`` (cm, two decimals).
    """
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "–"
    s = f"{mean * 100:.2f}"
    if std is not None and not math.isnan(std):
        s += f" ± {std * 100:.2f}"
    return s


ROW_KEYS = ("model", "sweep", "parameter", "offset", "seed", "error", "error_unclamped", "max_error")


def write_csv(rows: Iterable[dict], path: str | os.PathLike,
              keys: Iterable[str] = ROW_KEYS) -> Path:
    """Write rows as a CSV file, atomically.

    Parameters
    ----------
    rows : iterable of dict
        The rows (a missing key is an empty cell; other keys are left out).
    path : str or os.PathLike
        The file.
    keys : iterable of str, default ROW_KEYS
        The columns (the sweep rows' by default).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    keys = list(keys)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k) for k in keys})
    return path


def main_table(rows: Sequence[dict], model: str) -> str:
    """The main table for one model.

    Spatial r = 10/14/16/20 cm (mean over the training offsets; 15 cm is not on the paper's 2 cm
    grid), tool length 5/10/15 cm per direction, Table II tests; cm, mean ± std over seeds.

    Parameters
    ----------
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    model : str
        The model's name.

    Returns
    -------
    str
        The markdown table.
    """
    lines = ["| sweep | point | error [cm] (mean ± std over seeds) | controller floor [cm] |",
             "|---|---|---:|---:|"]
    for r in (0.10, 0.14, 0.16, 0.20):
        m, s, _ = seed_stat(select(rows, model, "spatial", [r]))
        f, _, _ = seed_stat(select(rows, "controller", "spatial", [r]))
        lines.append(f"| spatial (mean of 4 training offsets) | r = {r * 100:.0f} cm | "
                     f"{fmt_cm(m, s)} | {fmt_cm(f)} |")
    for d in ("x", "y", "z", "xyz"):
        for L in (0.05, 0.10, 0.15):
            m, s, _ = seed_stat(select(rows, model, "tool", [L], [d]))
            f, _, _ = seed_stat(select(rows, "controller", "tool", [L], [d]))
            lines.append(f"| tool, Δ = {d} | length {L * 100:.0f} cm | {fmt_cm(m, s)} | {fmt_cm(f)} |")
    for sweep in ("test-circle", "test-line", "test-static"):
        for off in ("x-test", "y-test", "z-test"):
            m, s, _ = seed_stat(select(rows, model, sweep, None, [off]))
            f, _, _ = seed_stat(select(rows, "controller", sweep, None, [off]))
            lines.append(f"| {sweep} | {off} | {fmt_cm(m, s)} | {fmt_cm(f)} |")
    return "\n".join(lines)


def comparison_table(rows: Sequence[dict], models: Iterable[str], timings: dict) -> str:
    """One line per model: the key sweep figures and training wall time.

    Parameters
    ----------
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    models : iterable of str
        Model names, in table order.
    timings : dict
        Model name -> its training wall times (s).

    Returns
    -------
    str
        The markdown table.
    """
    head = "| model | " + " | ".join(c.name + " [cm]" for c in COMPARISON) + " | train time / seed [s] |"
    lines = [head, "|---|" + "---:|" * (len(COMPARISON) + 1)]
    for model in list(models) + ["controller"]:
        cells = [fmt_cm(*summary.stat(rows, model)[:2]) for summary in COMPARISON]
        t = timings.get(model)
        tcell = f"{np.mean(t):.1f}" if t else "–"
        lines.append(f"| {model} | " + " | ".join(cells) + f" | {tcell} |")
    return "\n".join(lines)


def targets_table(rows: Sequence[dict], model: str) -> str:
    """The generalization targets: mean and worst point (seed-mean), against the target.

    Parameters
    ----------
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    model : str
        The model's name.

    Returns
    -------
    str
        The markdown table.
    """
    lines = ["| sweep | target [cm] | mean ± std [cm] | worst point [cm] | met |",
             "|---|---:|---:|---:|:---:|"]
    for label, summary, target in TARGETS:
        sel = summary.rows(rows, model)
        m, s, _ = seed_stat(sel)
        w = worst(sel)
        met = "–" if math.isnan(w) else ("yes" if w <= target else "no")
        lines.append(f"| {label} | {target * 100:.1f} | {fmt_cm(m, s)} | {fmt_cm(w)} | {met} |")
    return "\n".join(lines)


def heldout_table(rows: Sequence[dict], models: Iterable[str]) -> str:
    """Validation never trained or tuned on: each held-out shape / offset direction, per model.

    Parameters
    ----------
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    models : iterable of str
        Model names, in column order.

    Returns
    -------
    str
        The markdown table.
    """
    keys = sorted({(r["sweep"], r["offset"].split("/")[0]) for r in rows
                   if r["sweep"].startswith("heldout")})
    lines = ["| model | " + " | ".join(f"{k[1]}" for k in keys) + " |",
             "|---|" + "---:|" * len(keys)]
    for model in list(models) + ["controller"]:
        cells = []
        for sweep, what in keys:
            sel = [r for r in select(rows, model, sweep) if r["offset"].split("/")[0] == what]
            cells.append(fmt_cm(*seed_stat(sel)[:2]))
        lines.append(f"| {model} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def paper_checks(rows: Sequence[dict], model: str) -> list[str]:
    """Plain sentences comparing ``model`` with what the paper states.

    Parameters
    ----------
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    model : str
        The model's name.

    Returns
    -------
    list of str
        The sentences.
    """
    out = []
    lo, at20 = SPATIAL_LE_15.rows(rows, model), SPATIAL_20.rows(rows, model)
    if lo and at20:
        w15, w20 = worst(lo), worst(at20)
        verdict = "matches" if w20 < 0.04 else "falls short of"
        out.append(f"Fig. 5 (paper: error 'rather constant and very low up to 15 cm', 'clearly below "
                   f"4 cm' at r = 20 cm, every training offset): worst training offset at r ≤ 15 cm "
                   f"{w15 * 100:.2f} cm, at r = 20 cm {w20 * 100:.2f} cm — {verdict} the 4 cm claim.")
    t10, t15 = TOOL_LE_10.rows(rows, model), TOOL_15.rows(rows, model)
    if t10:
        w10 = worst(t10)
        verdict = "matches" if w10 <= 0.015 else "falls short of"
        out.append(f"Fig. 7 (paper: 'very good up to a scaling length of 10 cm'; we read 'very good' "
                   f"as ≤ 1.5 cm): worst direction at length ≤ 10 cm {w10 * 100:.2f} cm — {verdict} "
                   f"it" + (f"; at 15 cm {worst(t15) * 100:.2f} cm." if t15 else "."))
    tests = TESTS.rows(rows, model)
    if tests:
        wt = worst(tests)
        verdict = "matches" if wt <= 0.015 else "falls short of"
        out.append(f"Table II / Fig. 6 (paper: test offsets reached 'very accurately'; read as "
                   f"≤ 1.5 cm): worst test case {wt * 100:.2f} cm — {verdict} it.")
    return out


def train_table(rows: Sequence[dict], models: Iterable[str], timings: dict) -> str:
    """Training error (eq. 6 on the training pattern, per training offset) and wall time.

    Parameters
    ----------
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    models : iterable of str
        Model names, in table order.
    timings : dict
        Model name -> its training wall times (s).

    Returns
    -------
    str
        The markdown table.
    """
    offs = ["default", "x-off", "y-off", "z-off"]
    lines = ["| model | " + " | ".join(f"{o} [cm]" for o in offs) + " | mean [cm] | train time / seed [s] |",
             "|---|" + "---:|" * (len(offs) + 2)]
    for model in list(models) + ["controller"]:
        cells = [fmt_cm(*seed_stat(select(rows, model, "train", None, [o]))[:2]) for o in offs]
        m, s, _ = seed_stat(select(rows, model, "train"))
        t = timings.get(model)
        lines.append(f"| {model} | " + " | ".join(cells) + f" | {fmt_cm(m, s)} | "
                     f"{f'{np.mean(t):.1f}' if t else '–'} |")
    return "\n".join(lines)


def write_report(path: str | os.PathLike, rows: Sequence[dict], models: Sequence[str],
                 timings: dict, figures: dict, *, seeds: int, quick: bool, wall_s: float,
                 machine: str, ablation: str | None = None, hybrid: str | None = None) -> Path:
    """The markdown report of a reproduction (written last: its presence marks a complete run).

    Parameters
    ----------
    path : str or os.PathLike
        The report file (``report.md``).
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    models : sequence of str
        Model names, in report order.
    timings : dict
        Model name -> its training wall times (s).
    figures : dict
        Figure name -> its file (a path below the report's folder).
    seeds : int
        Seeds per model.
    quick : bool
        Whether the quick presets were used (the report says so).
    wall_s : float
        The run's wall time (s).
    machine : str
        A description of the machine.
    ablation : str, optional
        The ablation section (markdown).
    hybrid : str, optional
        The closed-loop section (markdown).

    Returns
    -------
    Path
        ``path``.
    """
    import datetime

    path = Path(path)
    main = models[0]
    rel = {k: Path(v).relative_to(path.parent).as_posix() for k, v in figures.items()}
    fig = lambda k, alt: f"![{alt}]({rel[k]})" if k in rel else ""  # noqa: E731
    L = ["# torchrc reproduction: Rolf, Steil & Gienger, full-body tool kinematics", "",
         f"- date: {datetime.datetime.now().isoformat(timespec='seconds')}; machine: {machine}",
         f"- models: {', '.join(models)}; seeds per model: {seeds}"
         + ("; **--quick smoke run: tiny trainings and a reduced sweep, numbers are not results**"
            if quick else ""),
         f"- total wall time: {wall_s:.0f} s", "",
         "All errors are eq. (6): the mean over the trajectory of the two tool tips' Euclidean errors "
         "(averaged over both hands), in cm, with joint angles clamped to the robot's limits before "
         "forward kinematics; mean ± std over seeds. `controller` is the analytic whole-body "
         "controller that produced the training data: the floor of every curve.", "",
         "## Comparison of models", "", comparison_table(rows, models, timings), "",
         fig("comparison", "comparison"), "",
         "## Training error (training pattern, test protocol)", "",
         train_table(rows, models, timings), "",
         f"## What the paper states, and where `{main}` stands", ""]
    L += [f"- {s}" for s in paper_checks(rows, main)]
    for model in models:
        if model.startswith("reservoir"):
            L += ["", f"### Generalization targets: `{model}`", "", targets_table(rows, model)]
    L += ["", "## Held-out validation (never trained or tuned on)", "",
          "Shapes (ellipse 16×8 cm tilted 30°, figure-eight 15×8 cm, 20 cm square) with the four "
          "training offsets; the training circle with offsets 5 and 10 cm from the default along "
          "directions outside the paper's sweeps (x−y, y+z, −y, −z). Error [cm], mean ± std over "
          "seeds.", "", heldout_table(rows, models)]
    L += ["", f"## Main table: `{main}`", "", main_table(rows, main), ""]
    if hybrid:
        L += [hybrid, ""]
    if ablation:
        L += ["## " + ablation.lstrip("# "), ""]
    else:
        L += ["## Ablation", "", "Not run here (`torchrc reproduce --ablation`, or "
              "`python scripts/ablation.py`; the measured table is in the repository's "
              "`docs/ablation.md`).", ""]
    L += ["## Figures", "",
          "Ground truth (controller): " + fig("fig2a", "Fig. 2a") + fig("fig2b", "Fig. 2b"), "",
          fig("fig4", "Fig. 4"), "",
          f"Spatial generalization ({main}): " + fig("fig5_top", "Fig. 5 top")
          + fig("fig5_bottom", "Fig. 5 bottom"), "",
          f"Tool generalization ({main}): " + fig("fig7_top", "Fig. 7 top")
          + fig("fig7_bottom", "Fig. 7 bottom"), "",
          f"Test offsets ({main} vs controller): " + fig("fig6a", "Fig. 6a") + fig("fig6b", "Fig. 6b"),
          ""]
    for model in models[1:]:
        figs = (fig(f"fig5_bottom_{model}", f"Fig. 5 {model}")
                + fig(f"fig7_bottom_{model}", f"Fig. 7 {model}"))
        if figs:            # an ensemble has no figures of its own: no empty line for it
            L.append(f"`{model}`: " + figs)
    L += ["", "All rows: `rows.csv`; checkpoints: `checkpoints/`; TensorBoard: "
          "`tensorboard --logdir tb`.", ""]
    return atomic_write_text(path, "\n".join(L))
