"""Ablation of the reservoir's generalization: what each change from the paper's configuration buys.

    python scripts/ablation.py [--seeds 5] [--out runs/ablation] [--variants a,b,...]
    torchrc reproduce --ablation            # the same, embedded in report.md

Each variant is the packaged ``reservoir-paper`` or ``reservoir`` config with command-line style
overrides (the same path as ``torchrc fit``), trained for every seed and run on every sweep
(``torchrc.eval.sweeps.all_cases``: training pattern, Fig. 5, Fig. 7, Table II tests, held-out shapes and
offset directions). Writes ``ablation.md`` (the table, mean ± std over seeds, and the closed-loop
diagnostics of ``torchrc.eval.diagnostics``) and ``rows.csv`` into ``--out``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import torch

from torchrc.data import TRAIN_OFFSETS, circle, training_pattern
from torchrc.eval import summaries as sm
from torchrc.eval.diagnostics import loop_spectral_radius
from torchrc.eval.summaries import seed_stat, worst
from torchrc.eval.sweeps import all_cases, evaluate, reference
from torchrc.paper.outputs import atomic_write_text
from torchrc.paper.report import fmt_cm, write_csv
from torchrc.robot.load import load_robot
from torchrc.training import build, seed_overrides

__all__ = ["COLS", "VARIANTS", "main", "run"]

E = "--trainer.max_epochs"
STD = ["--model.init_args.input_encoding", "standard", "--model.init_args.input_gain", "0.1"]

#: name -> (config, overrides, what changes)
VARIANTS = {
    "paper": ("reservoir-paper", [], "the paper's configuration, 100 epochs"),
    "paper-15ep": ("reservoir-paper", [E, "15"], "… trained 15 epochs"),
    "std-gain1": ("reservoir-paper", [E, "15", "--model.init_args.input_encoding", "standard"],
                  "… inputs standardised (zero mean, unit std)"),
    "std-gain0.1": ("reservoir-paper", [E, "15", *STD], "… standardised to std 0.1 instead"),
    "default": ("reservoir", [], "… BPDC end rate 0.03 (the default preset)"),
    "default-100ep": ("reservoir", [E, "100"], "default, trained 100 epochs"),
    "default-noIP": ("reservoir", ["--model.init_args.ip_lr", "null"], "default without IP"),
    "default-mu0.2": ("reservoir", ["--model.init_args.mu", "0.2"], "default, IP μ = 0.2"),
}
#: table columns: (header, summary of torchrc.eval.summaries)
COLS = [("train", sm.TRAIN), ("spatial ≤15", sm.SPATIAL_LE_15), ("spatial 20", sm.SPATIAL_20),
        ("tool ≤10", sm.TOOL_LE_10), ("tool 15", sm.TOOL_15), ("tests", sm.TESTS),
        ("held-out shapes", sm.HELDOUT_SHAPES), ("held-out offsets", sm.HELDOUT_OFFSETS)]


def run(out: str | os.PathLike, seeds: int = 5, names: Iterable[str] = tuple(VARIANTS),
        echo: Callable[[str], object] = print) -> str:
    """Train every variant for every seed and run all sweeps.

    Parameters
    ----------
    out : str or os.PathLike
        The folder that gets ``ablation.md`` and ``rows.csv``.
    seeds : int, default 5
        Seeds per variant.
    names : iterable of str, default every variant
        Names of ``VARIANTS``.
    echo : callable, default print
        Progress lines.

    Returns
    -------
    str
        The markdown of ``ablation.md``.

    Raises
    ------
    KeyError
        An unknown variant.
    """
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        raise KeyError(f"unknown ablation variant(s) {unknown}; known: {list(VARIANTS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    robot = load_robot("asimo")
    cases = all_cases()
    rows, _ = reference(cases, robot)
    diag, times = {}, {}
    probe = torch.cat([training_pattern()[::16], circle(0.20, n=16)])
    for name in names:
        config, overrides, _ = VARIANTS[name]
        for seed in range(seeds):
            cli = build(config, [*overrides, *seed_overrides(config, seed),
                                 "--trainer.callbacks=[]"],
                        trainer_defaults={"logger": False, "enable_checkpointing": False,
                                          "enable_progress_bar": False})
            t0 = time.perf_counter()
            cli.trainer.fit(cli.model, cli.datamodule)
            times.setdefault(name, []).append(time.perf_counter() - t0)
            model = cli.model.eval()
            rows += evaluate(model, robot, cases, name, seed)
            rho = loop_spectral_radius(model.reservoir, probe, TRAIN_OFFSETS["x-off"])
            diag.setdefault(name, []).append((float(rho[:16].max()), float(rho[16:].max())))
            echo(f"{name} seed {seed}: {times[name][-1]:.1f} s, ρ max (pattern, 20 cm) "
                  f"{diag[name][-1][0]:.3f}, {diag[name][-1][1]:.3f}")
    write_csv(rows, out / "rows.csv")
    head = "| variant | change | " + " | ".join(c[0] + " [cm]" for c in COLS) + \
        " | ρ(A) max: pattern / 20 cm | train s |"
    lines = [head, "|---|---|" + "---:|" * (len(COLS) + 2)]
    for name in names:
        cells = []
        for _, summary in COLS:
            sel = summary.rows(rows, name)
            m, s, _ = seed_stat(sel)
            cells.append(f"{fmt_cm(m, s)} ({fmt_cm(worst(sel))})")
        d = torch.tensor(diag[name])
        lines.append(f"| {name} | {VARIANTS[name][2]} | " + " | ".join(cells)
                     + f" | {d[:, 0].mean():.3f} / {d[:, 1].mean():.3f} | "  # noqa: E501
                     f"{sum(times[name]) / len(times[name]):.0f} |")
    text = (f"# Ablation ({seeds} seeds each)\n\nError eq. (6) in cm, mean ± std over seeds "
            "(in brackets: the worst sweep point's seed-mean). ρ(A): spectral radius of the "
            "closed loop linearised at the settled state (`torchrc.eval.diagnostics`), seed mean of the "
            "max over probe inputs (16 training-pattern samples; 16 points of a 20 cm circle).\n\n"
            + "\n".join(lines) + "\n")
    atomic_write_text(out / "ablation.md", text)
    return text


def main() -> None:
    """The command line of ``scripts/ablation.py`` (``--seeds``, ``--out``, ``--variants``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default="runs/ablation")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(run(args.out, args.seeds, [v for v in args.variants.split(",") if v],
              echo=lambda msg: print(msg, flush=True)))


if __name__ == "__main__":
    main()
