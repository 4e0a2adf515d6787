"""Hyper-parameter search for a model kind: a call of ``torchrc tune``, then its trials as a table.

    python scripts/search_baselines.py {reservoir,mlp,rnn,esn} [--robot talos] [--trials 20]
                                       [--workers K | --address ADDR] [--storage URL]

The search itself is ``torchrc tune --config KIND`` (torchrc/distributed/study.py): an Optuna
study over ``torchrc/configs/search/KIND.yaml`` with the hold-out objective of
``torchrc.distributed.holdout`` (the last 12.5 % of each training offset's segment, predicted like
the sweeps predict; the test sweeps are never touched). This script adds a markdown table of every
finished trial (the format of docs/hyperparameters.md). The grids used before the study existed,
and their measured results, are kept in docs/hyperparameters.md.
"""

from __future__ import annotations

import argparse

from torchrc.distributed.study import tune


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
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None)
    g.add_argument("--address", default=None)
    args = ap.parse_args(argv)
    res = tune(args.kind, robot=args.robot, trials=args.trials, timeout=args.timeout,
               storage=args.storage, study=args.study, workers=args.workers,
               address=args.address, space=args.space, out=args.out)
    import optuna

    from torchrc.distributed.storage import default_storage, open_storage

    url = args.storage or default_storage(args.out)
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


if __name__ == "__main__":
    main()
