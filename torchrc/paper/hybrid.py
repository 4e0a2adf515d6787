"""The report's hybrid section: eq. (6) after 0, 1, 2, 3, 5 feedback refinement steps (issue 12).

For the first seed of every trained model and for "no model" (``HybridIK(None, robot)``: the
default posture for the first sample, then the previous solution), every sweep case is refined
by :class:`torchrc.HybridIK` (:func:`torchrc.eval.refinement.refinement_rows`). Writes
``refinement.csv`` and ``figures/refinement.png`` and returns the markdown section.
"""

from __future__ import annotations

from pathlib import Path

from torchrc.eval.refinement import STEP_COUNTS, refinement_rows

__all__ = ["GROUPS", "hybrid_section", "TARGET_M"]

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


def hybrid_section(out: Path, robot, models: dict, cases, *, progress: bool = True,
                   echo=print) -> tuple[str, list[dict], Path]:
    """Refinement rows of every model in ``models`` (name -> model) and of "no model"."""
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
