"""Summaries of sweep rows and the markdown report of ``torchrc reproduce``.

Rows come from ``torchrc.eval.sweeps`` (one per model, sweep, parameter, offset, seed). Statistics
follow one rule throughout: for each seed, average the selected rows' eq. (6) errors; then report
mean ± std over seeds. "worst" is the maximum over the selected (parameter, offset) points of the
seed-mean error.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

__all__ = ["select", "seed_stat", "worst", "fmt_cm", "write_csv", "main_table", "comparison_table",
           "targets_table", "heldout_table", "train_table", "write_report",
           "paper_checks", "TARGETS"]

#: issue targets (m) for the reservoir: (label, sweep, parameter filter, target)
TARGETS = [
    ("spatial, every training offset, r ≤ 15 cm", "spatial", lambda p: p <= 0.15 + 1e-9, 0.015),
    ("spatial, r = 20 cm", "spatial", lambda p: abs(p - 0.20) < 1e-9, 0.02),
    ("tool, every direction, length ≤ 10 cm", "tool", lambda p: p <= 0.10 + 1e-9, 0.015),
    ("tool, every direction, length 15 cm", "tool", lambda p: abs(p - 0.15) < 1e-9, 0.02),
    ("Table II test offsets, circle", "test-circle", None, 0.015),
    ("Table II test offsets, line", "test-line", None, 0.015),
    ("Table II test offsets, static", "test-static", None, 0.015),
]


def select(rows, model, sweep, params=None, offsets=None):
    """Rows of one model and sweep; ``params`` a predicate or a collection; ``offsets`` names."""
    out = []
    for r in rows:
        if r["model"] != model or r["sweep"] != sweep:
            continue
        p = r["parameter"]
        if params is not None:
            ok = params(p) if callable(params) else any(abs(p - v) < 1e-9 for v in params)
            if not ok:
                continue
        if offsets is not None and r["offset"] not in offsets:
            continue
        out.append(r)
    return out


def seed_stat(rows, key="error"):
    """Mean over rows per seed, then (mean, std, n_seeds) over seeds; (nan, nan, 0) if empty;
    std is nan for a single seed (an ensemble, the controller)."""
    per = defaultdict(list)
    for r in rows:
        per[r["seed"]].append(r[key])
    if not per:
        return math.nan, math.nan, 0
    vals = np.array([np.mean(v) for v in per.values()])
    std = float(vals.std()) if len(vals) > 1 else math.nan  # one seed: no spread to report
    return float(vals.mean()), std, len(vals)


def worst(rows, key="error"):
    """Max over (parameter, offset) points of the seed-mean error; nan if empty."""
    pts = defaultdict(list)
    for r in rows:
        pts[(r["parameter"], r["offset"])].append(r[key])
    return max((float(np.mean(v)) for v in pts.values()), default=math.nan)


def fmt_cm(mean, std=None) -> str:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "–"
    s = f"{mean * 100:.2f}"
    if std is not None and not math.isnan(std):
        s += f" ± {std * 100:.2f}"
    return s


def write_csv(rows, path) -> Path:
    path = Path(path)
    keys = ["model", "sweep", "parameter", "offset", "seed", "error", "error_unclamped", "max_error"]
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k) for k in keys})
    return path


def main_table(rows, model: str) -> str:
    """The issue's main table for one model: spatial r = 10/14/16/20 cm (mean over the training
    offsets; 15 cm is not on the paper's 2 cm grid), tool length 5/10/15 cm per direction,
    Table II tests; cm, mean ± std over seeds."""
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


def comparison_table(rows, models, timings: dict) -> str:
    """One line per model: the key sweep figures and training wall time."""
    cols = [("spatial r ≤ 15", "spatial", lambda p: p <= 0.15 + 1e-9),
            ("spatial r = 20", "spatial", [0.20]),
            ("tool ≤ 10", "tool", lambda p: p <= 0.10 + 1e-9),
            ("tool 15", "tool", [0.15]),
            ("Table II tests", None, None),
            ("held-out shapes", "heldout-shape", None),
            ("held-out offsets", "heldout-offset", None)]
    head = "| model | " + " | ".join(c[0] + " [cm]" for c in cols) + " | train time / seed [s] |"
    lines = [head, "|---|" + "---:|" * (len(cols) + 1)]
    for model in list(models) + ["controller"]:
        cells = []
        for _, sweep, params in cols:
            if sweep is None:
                sel = [r for s in ("test-circle", "test-line", "test-static")
                       for r in select(rows, model, s)]
            else:
                sel = select(rows, model, sweep, params)
            cells.append(fmt_cm(*seed_stat(sel)[:2]))
        t = timings.get(model)
        tcell = f"{np.mean(t):.1f}" if t else "–"
        lines.append(f"| {model} | " + " | ".join(cells) + f" | {tcell} |")
    return "\n".join(lines)


def targets_table(rows, model: str) -> str:
    """The generalization targets: mean and worst point (seed-mean), against the target."""
    lines = ["| sweep | target [cm] | mean ± std [cm] | worst point [cm] | met |",
             "|---|---:|---:|---:|:---:|"]
    for label, sweep, params, target in TARGETS:
        sel = select(rows, model, sweep, params)
        m, s, _ = seed_stat(sel)
        w = worst(sel)
        met = "–" if math.isnan(w) else ("yes" if w <= target else "no")
        lines.append(f"| {label} | {target * 100:.1f} | {fmt_cm(m, s)} | {fmt_cm(w)} | {met} |")
    return "\n".join(lines)


def heldout_table(rows, models) -> str:
    """Validation never trained or tuned on: each held-out shape / offset direction, per model."""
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


def paper_checks(rows, model: str) -> list[str]:
    """Plain sentences comparing ``model`` with what the paper states."""
    out = []
    lo = select(rows, model, "spatial", lambda p: p <= 0.15 + 1e-9)
    at20 = select(rows, model, "spatial", [0.20])
    if lo and at20:
        w15, w20 = worst(lo), worst(at20)
        verdict = "matches" if w20 < 0.04 else "falls short of"
        out.append(f"Fig. 5 (paper: error 'rather constant and very low up to 15 cm', 'clearly below "
                   f"4 cm' at r = 20 cm, every training offset): worst training offset at r ≤ 15 cm "
                   f"{w15 * 100:.2f} cm, at r = 20 cm {w20 * 100:.2f} cm — {verdict} the 4 cm claim.")
    t10 = select(rows, model, "tool", lambda p: p <= 0.10 + 1e-9)
    t15 = select(rows, model, "tool", [0.15])
    if t10:
        w10 = worst(t10)
        verdict = "matches" if w10 <= 0.015 else "falls short of"
        out.append(f"Fig. 7 (paper: 'very good up to a scaling length of 10 cm'; we read 'very good' "
                   f"as ≤ 1.5 cm): worst direction at length ≤ 10 cm {w10 * 100:.2f} cm — {verdict} "
                   f"it" + (f"; at 15 cm {worst(t15) * 100:.2f} cm." if t15 else "."))
    tests = [r for s in ("test-circle", "test-line", "test-static") for r in select(rows, model, s)]
    if tests:
        wt = worst(tests)
        verdict = "matches" if wt <= 0.015 else "falls short of"
        out.append(f"Table II / Fig. 6 (paper: test offsets reached 'very accurately'; read as "
                   f"≤ 1.5 cm): worst test case {wt * 100:.2f} cm — {verdict} it.")
    return out


def train_table(rows, models, timings: dict) -> str:
    """Training error (eq. 6 on the training pattern, per training offset) and wall time."""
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


def write_report(path, rows, models, timings, figures: dict, *, seeds: int, quick: bool,
                 wall_s: float, machine: str, ablation: str | None = None) -> Path:
    """The markdown report of a reproduction (written last: its presence marks a complete run)."""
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
        L.append(f"`{model}`: " + fig(f"fig5_bottom_{model}", f"Fig. 5 {model}")
                 + fig(f"fig7_bottom_{model}", f"Fig. 7 {model}"))
    L += ["", "All rows: `rows.csv`; checkpoints: `checkpoints/`; TensorBoard: "
          "`tensorboard --logdir tb`.", ""]
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text("\n".join(L))
    tmp.replace(path)
    return path
