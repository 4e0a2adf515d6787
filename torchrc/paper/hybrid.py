"""The report's hybrid section: eq. (6) after 0, 1, 2, 3, 5 feedback refinement steps.

For the first seed of every trained model and for "no model" (``HybridIK(None, robot)``: the
default posture for the first sample, then the previous solution), every sweep case is refined
by ``torchrc.HybridIK`` (``torchrc.eval.refinement.refinement_rows``). Writes
``refinement.csv`` and ``figures/refinement.png`` and returns the markdown section. On the
ASIMO-like robot the section also carries feedback-error learning on the two demonstration
cases (``adaptation_section``: ``adaptation.csv``, ``figures/adaptation.png``) and the
batch-1 speed table (``speed_section``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from torchrc.eval.refinement import STEP_COUNTS, refinement_rows

if TYPE_CHECKING:
    from torchrc.eval.sweeps import Case
    from torchrc.models.protocol import IKModel
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["GROUPS", "TARGET_M", "adaptation_section", "hybrid_section", "speed_section"]

#: report groups: name -> sweeps
GROUPS = {
    "training pattern": ("train",),
    "spatial (Fig. 5, r ≤ 20 cm)": ("spatial",),
    "tool (Fig. 7, ≤ 15 cm)": ("tool",),
    "Table II tests": ("test-circle", "test-line", "test-static"),
    "held-out shapes": ("heldout-shape",),
    "held-out offsets": ("heldout-offset",),
}
#: the issue's target: ≤ 1 mm mean AND max on every case with k ≤ 3 steps
TARGET_M = 1e-3


def _group_stats(rows, model, sweeps, k):
    sel = [r for r in rows if r["model"] == model and r["sweep"] in sweeps and r["steps"] == k]
    if not sel:
        return None
    return sum(r["error"] for r in sel) / len(sel), max(r["max_error"] for r in sel)


def _table(rows, model) -> str:
    head = "| sweep | " + " | ".join(f"k = {k}" for k in STEP_COUNTS) + " |"
    L = [head, "|---|" + "---:|" * len(STEP_COUNTS)]
    for g, sweeps in GROUPS.items():
        cells = []
        for k in STEP_COUNTS:
            s = _group_stats(rows, model, sweeps, k)
            cells.append("–" if s is None else f"{s[0] * 1e3:.3g} / {s[1] * 1e3:.3g}")
        L.append(f"| {g} | " + " | ".join(cells) + " |")
    return "\n".join(L)


def _target_check(rows, model) -> list[str]:
    bad = [r for r in rows if r["model"] == model and r["steps"] == 3
           and (r["error"] > TARGET_M or r["max_error"] > TARGET_M)]
    n = sum(1 for r in rows if r["model"] == model and r["steps"] == 3)
    if not bad:
        return [f"**Target met** for `{model}`: all {n} cases ≤ 1 mm mean and max after 3 steps."]
    L = [f"**Target missed** for `{model}` on {len(bad)} of {n} cases after 3 steps "
         "(mean / max mm):"]
    L += [f"- {r['sweep']} {r['parameter']:g} {r['offset']}: {r['error'] * 1e3:.3g} / "
          f"{r['max_error'] * 1e3:.3g}" for r in bad]
    return L


def _figure(rows, models, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for name in models:
        means, maxs = [], []
        for k in STEP_COUNTS:
            sel = [r for r in rows if r["model"] == name and r["steps"] == k]
            means.append(1e3 * sum(r["error"] for r in sel) / len(sel))
            maxs.append(1e3 * max(r["max_error"] for r in sel))
        style = "k--" if name == "no model" else "-o"
        ax[0].semilogy(STEP_COUNTS, means, style, label=name, ms=4)
        ax[1].semilogy(STEP_COUNTS, maxs, style, label=name, ms=4)
    for a, t in zip(ax, ("mean over all sweep cases", "max over all sweep cases")):
        a.axhline(1.0, color="gray", lw=0.8, ls=":")
        a.set_xlabel("refinement steps k")
        a.set_title(t)
        a.grid(alpha=0.3, which="both")
    ax[0].set_ylabel("tool-tip error, eq. (6) [mm]")
    ax[1].legend(fontsize=8)
    fig.suptitle("HybridIK: learned guess + controller steps (dotted: 1 mm)")
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return path


def hybrid_section(out: Path, robot: ToolKinematics, models: dict, cases: Iterable[Case], *,
                   progress: bool = True, echo: Callable[[str], object] = print
                   ) -> tuple[str, list[dict], Path]:
    """Refinement rows (``torchrc.eval.refinement.refinement_rows``) of every model and of
    "no model", written to ``refinement.csv``.

    Parameters
    ----------
    out : Path
        The output folder.
    robot : ToolKinematics
        The models' robot.
    models : dict of str to IKModel
        Name -> model.
    cases : iterable of Case
        The sweep cases.
    progress : bool, default True
        Show a progress bar.
    echo : callable, default print
        Progress lines.

    Returns
    -------
    tuple of (str, list of dict, Path)
        The markdown section, the rows and the CSV's path.
    """
    from tqdm.auto import tqdm

    from torchrc.paper.outputs import atomic_path
    from torchrc.paper.report import write_csv

    rows = []
    entries = list(models.items()) + [("no model", None)]
    for name, model in entries:
        bar = tqdm(total=len(cases), desc=f"hybrid {name}", leave=False, disable=not progress)
        rows += refinement_rows(model, robot, cases, name, progress=bar)
        bar.close()
    write_csv(rows, out / "refinement.csv", keys=("model", "seed", "sweep", "parameter", "offset",
                                                  "steps", "error", "max_error"))
    fig_path = out / "figures" / "refinement.png"
    with atomic_path(fig_path) as tmp:
        _figure(rows, [n for n, _ in entries], Path(tmp))
    L = ["## Closed loop: learned guess + feedback refinement (HybridIK)", "",
         "`torchrc.HybridIK(model, robot, steps=k, tol=0.1 mm)`: the model's answer, then up to k "
         "steps of the whole-body controller's own damped least-squares step (both tool tips, "
         "null-space posture, joint limits). Eq. (6) in **mm**, mean / max over all cases of a "
         "sweep (max over samples and hands), first seed of each model. `no model` starts from the "
         "default posture and then from the previous sample's solution (warm start).", ""]
    for name, _ in entries:
        L += [f"### `{name}`", "", _table(rows, name), ""]
    main = next(iter(models), None)
    if main is not None:
        L += _target_check(rows, main) + [""]
    L += ["![refinement](figures/refinement.png)", ""]
    echo(f"      hybrid: {len(entries)} models x {len(cases)} cases refined")
    return "\n".join(L), rows, fig_path


def adaptation_section(out: Path, robot: ToolKinematics, models: dict, *, revs: int = 20,
                       echo: Callable[[str], object] = print) -> tuple[str, list[dict]]:
    """Feedback-error learning on the two demonstration cases (``torchrc.eval.adaptation``).

    For the first seed of ``reservoir`` (RLS with the old-skill prior, and the paper's BPDC)
    and ``rnn`` (Adam, the gradient peer), each on a copy of the model, with a reset every
    revolution. Writes ``adaptation.csv``, ``figures/adaptation.png`` and TensorBoard scalars
    (``tb/adapt/<rule>-<case>``).

    Parameters
    ----------
    out : Path
        The output folder.
    robot : ToolKinematics
        The models' robot.
    models : dict of str to IKModel
        Model name (``"reservoir"``, ``"rnn"``) -> its first-seed model; others are ignored.
    revs : int, default 20
        Revolutions per case.
    echo : callable, default print
        Progress lines.

    Returns
    -------
    tuple of (str, list of dict)
        The markdown section and the rows.
    """
    import copy

    from torch.utils.tensorboard import SummaryWriter

    from torchrc.eval.adaptation import CASES, adaptation_run, old_skills, plot_adaptation
    from torchrc.hybrid import GradientAdapter, ReservoirAdapter
    from torchrc.paper.outputs import atomic_path
    from torchrc.paper.report import write_csv

    rules = []
    if "reservoir" in models:
        rules += [("reservoir, RLS + prior", models["reservoir"],
                   lambda m: ReservoirAdapter(m, readout="rls", protect=old_skills(),
                                              reset_every=256)),
                  ("reservoir, BPDC", models["reservoir"],
                   lambda m: ReservoirAdapter(m, bpdc_lr=0.01, reset_every=256))]
    if "rnn" in models:
        rules += [("rnn, Adam", models["rnn"],
                   lambda m: GradientAdapter(m, lr=3e-5, reset_every=256))]
    if not rules:
        return "", []
    rows, curves = [], {}
    for name, model, make in rules:
        for case in CASES:
            m = copy.deepcopy(model)
            tag = name.replace(", ", "-").replace(" + ", "+").replace(" ", "_")
            w = SummaryWriter(str(out / "tb" / "adapt" / f"{tag}-{case}"))
            r = adaptation_run(m, robot, case, make(m), revs=revs, writer=w)
            w.close()
            curves[(name, case)] = r["per_rev"]
            rows.append({"rule": name, "case": case, "ff_rev1": r["per_rev"][0],
                         "ff_last": r["per_rev"][-1], "first_rev_below_1cm":
                         r["first_rev_below_1cm"] or "", "predict_before": r["predict_before"],
                         "predict_after": r["predict_after"], "worst_change": r["worst_change"],
                         "train_before": " ".join(f"{v:.5f}" for v in r["train_before"]),
                         "train_after": " ".join(f"{v:.5f}" for v in r["train_after"]),
                         "refined_max": r["refined_max"]})
    write_csv(rows, out / "adaptation.csv", keys=tuple(rows[0]))
    with atomic_path(out / "figures" / "adaptation.png") as tmp:
        plot_adaptation(curves, Path(tmp))
    L = ["### Feedback-error learning (`hybrid.track(..., adapt=True)`)", "",
         f"{revs} revolutions (256 samples) of each case the networks never saw, in the hybrid loop "
         "(`HybridIK(model, robot, steps=3)`); the teacher is the refined answer, the network is "
         "reset and settled once per revolution. ff = feed-forward error (eq. 6, before "
         "refinement) per revolution; predict = the test protocol on the case; training offsets "
         "= predict on the training pattern with the four training offsets (forgetting; targets: "
         "ff < 1 cm within 20 revolutions, training offsets at most 20 % worse).", "",
         "| model, rule | case | ff rev 1 → last [cm] | first rev < 1 cm | predict before → after "
         "[cm] | training offsets, worst change |",
         "|---|---|---|---:|---|---:|"]
    for r in rows:
        L.append(f"| {r['rule']} | {r['case']} | {100 * r['ff_rev1']:.2f} → "
                 f"{100 * r['ff_last']:.2f} | {r['first_rev_below_1cm'] or '–'} | "
                 f"{100 * r['predict_before']:.2f} → {100 * r['predict_after']:.2f} | "
                 f"{100 * r['worst_change']:+.0f} % |")
    L += ["", "![adaptation](figures/adaptation.png)", ""]
    echo(f"      adaptation: {len(rules)} rules x {len(CASES)} cases x {revs} revolutions")
    return "\n".join(L), rows


def speed_section(robot: ToolKinematics, model: IKModel) -> str:
    """The batch-1 speed table (``torchrc.eval.speed.hybrid_speed``) for a reservoir model.

    Parameters
    ----------
    robot : ToolKinematics
        The model's robot.
    model : IKModel
        A reservoir model.

    Returns
    -------
    str
        The markdown table.
    """
    from torchrc.eval.speed import hybrid_speed

    rows = hybrid_speed(model, robot)
    L = ["### Speed (this machine, this run; `scripts/bench_hybrid.py` measures the same)", "",
         "| measure | HybridIK µs | anchor | anchor µs | ratio | target |",
         "|---|---:|---|---:|---:|---|"]
    for m, ours, an, a, target in rows:
        L.append(f"| {m} | {ours:.1f} | {an} | {a:.1f} | {a / ours:.1f}× | {target} |")
    return "\n".join(L + [""])
