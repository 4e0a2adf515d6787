"""Hyper-parameter search for a model kind: a call of ``torchrc tune``, then its trials as a table.

    python scripts/search_baselines.py {reservoir,mlp,rnn,esn} [--robot talos] [--trials 20]
                                       [--workers K | --address ADDR | --serial] [--storage URL]
    python scripts/search_baselines.py KIND --stamp --study default-KIND --out runs/defaults

``--stamp`` runs nothing: it reads a finished study whose first trial is the shipped default
(``torchrc tune --enqueue-default``) and writes its provenance into the packaged config's header
(``torchrc/configs/KIND.yaml``: study, storage, the command that rebuilds the study, the default's
hold-out score and the study's best); the configuration itself is not changed.

The search itself is ``torchrc tune --config KIND`` (torchrc/distributed/study.py): an Optuna
study over ``torchrc/configs/search/KIND.yaml`` with the hold-out objective of
``torchrc.distributed.holdout`` (the last 12.5 % of each training offset's segment, predicted like
the sweeps predict; the test sweeps are never touched). This script adds a markdown table of every
finished trial (the format of docs/hyperparameters.md). The grids used before the study existed,
and their measured results, are kept in docs/hyperparameters.md.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from torchrc.distributed.study import tune

#: the first line of the provenance block in a packaged config's header
MARK = "# Provenance: "


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=["reservoir", "mlp", "rnn", "esn"])
    ap.add_argument("--robot", default="asimo")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--timeout", type=float, default=None)
    ap.add_argument("--storage", default=None)
    ap.add_argument("--study", default=None)
    ap.add_argument("--out", default="runs/tune")
    ap.add_argument("--space", default=None)
    ap.add_argument("--stamp", action="store_true",
                    help="write the study's provenance into the packaged config (runs nothing)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None)
    g.add_argument("--address", default=None)
    g.add_argument("--serial", action="store_true")
    args = ap.parse_args(argv)
    import optuna

    from torchrc.distributed.storage import default_storage, open_storage

    url = args.storage or default_storage(args.out)
    if args.stamp:
        study = optuna.load_study(study_name=args.study or f"{args.kind}-{args.robot}",
                                  storage=open_storage(url))
        print(f"stamped {stamp(args.kind, study, args.out)}")
        return
    from torchrc.distributed.executor import SerialExecutor

    res = tune(args.kind, robot=args.robot, trials=args.trials, timeout=args.timeout,
               storage=args.storage, study=args.study, workers=args.workers,
               address=args.address, space=args.space, out=args.out,
               executor=SerialExecutor() if args.serial else None)
    study = optuna.load_study(study_name=res.study, storage=open_storage(url))
    keys = list(next((t.params for t in study.trials if t.params), {}))
    print(f"| # | {' | '.join(k.split('.init_args.')[-1] for k in keys)} | state | "
          "hold-out (mm) | fit (s) |")
    print("|" + "---|" * (len(keys) + 4))
    for t in sorted(study.trials, key=lambda t: (t.value is None, t.value or 0.0)):
        vals = " | ".join(f"{t.params.get(k, '')!s:.8}" for k in keys)
        score = f"{t.value * 1e3:.2f}" if t.value is not None else "-"
        print(f"| {t.number} | {vals} | {t.state.name.lower()} | {score} | "
              f"{t.user_attrs.get('seconds', '-')} |")
    print(f"\nbest: {res.best_params}  hold-out {res.best_value * 1e3:.2f} mm -> {res.best_config}")


def stamp(kind: str, study, out: str) -> Path:
    """Replace the provenance block of ``torchrc/configs/<kind>.yaml``'s header with ``study``'s:
    its name, storage, the ``torchrc tune`` command that rebuilds it (the recorded trial count and
    sampler seed), the enqueued default's hold-out score and the best trial. Only comment lines
    change."""
    from torchrc.training import CONFIG_DIR

    trials = study.trials
    default = next((t for t in trials if t.user_attrs.get("torchrc_default")), None)
    if default is None or default.number != 0 or default.value is None:
        raise ValueError(f"study '{study.study_name}': its first trial is not the completed "
                         "shipped default (run torchrc tune --enqueue-default on a new study)")
    finished = [t for t in trials if t.state.name in ("COMPLETE", "PRUNED")]
    best = study.best_trial
    seed = study.user_attrs.get("torchrc_sampler_seed", 0)
    rel = os.path.relpath(Path(out) / "optuna.db")
    cmd = (f"torchrc tune --config {kind} --serial --enqueue-default --trials {len(finished)} "
           f"--seed {seed} --study {study.study_name} --out {out}")
    verdict = ("the defaults are the best" if best.number == default.number else
               f"best #{best.number}, {best.value * 1e3:.3f} mm (defaults kept: their test-sweep "
               "numbers are the reported ones)")
    block = [f"{MARK}study '{study.study_name}' in sqlite:///{rel}, rebuilt by",
             f"#   {cmd}",
             f"# Its trial #0 is these defaults: hold-out {default.value * 1e3:.3f} mm; of "
             f"{len(finished)} finished trials {verdict}."]
    path = CONFIG_DIR / f"{kind}.yaml"
    lines = path.read_text().splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.startswith(MARK)), None)
    if start is not None:   # the old block: the marked line and its '#   ' / '# Its' lines
        end = start + 1
        while end < len(lines) and lines[end].startswith(("#   ", "# Its trial")):
            end += 1
        lines[start:end] = block
    else:
        body = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
        lines[body:body] = block
    path.write_text("\n".join(lines) + "\n")
    return path


if __name__ == "__main__":
    main()
