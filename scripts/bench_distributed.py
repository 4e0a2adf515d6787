"""Scaling of ``torchrc tune`` and ``torchrc reproduce`` on Ray, measured on this machine.

    python scripts/bench_distributed.py [--trials 16] [--epochs 3] [--neurons 100] [--workers 1 2]
                                        [--reproduce]

1. Ray start-up: ``ray.init(num_cpus=K)`` to a finished no-op task, per K.
2. A ``--trials``-trial reservoir study (``--neurons`` neurons, ``--epochs`` epochs, one learning
   cycle per epoch: small on purpose) with 1 and 2 workers, each on a fresh SQLite study and a
   fresh local Ray with K CPUs; pruning off so every run trains the same number of epochs. Reports
   wall time, the mean per-trial time measured inside the workers, and the overhead per trial
   (wall x K / trials - per-trial time).
3. ``--reproduce``: ``reproduce --quick`` (reservoir, mlp; 2 seeds; no closed-loop section) serial
   and with 2 Ray workers, and whether ``rows.csv`` is byte-identical.

Prints a markdown table (docs/distributed.md quotes it).
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import yaml


def _space(dirpath: Path, epochs: int, neurons: int) -> Path:
    spec = {"seeds": [0],
            "fixed": {"model.init_args.n_reservoir": neurons, "model.init_args.learn_cycles": 1,
                      "trainer.max_epochs": epochs},
            "params": {"model.init_args.input_gain": {"type": "float", "low": 0.03, "high": 0.3,
                                                      "log": True},
                       "model.init_args.bpdc_lr.1": {"type": "float", "low": 0.003,
                                                     "high": 0.1, "log": True}},
            "sampler": {"n_startup_trials": 8, "seed": 0},
            "pruner": {"n_startup_trials": 10_000}}
    path = dirpath / "space.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--neurons", type=int, default=100)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--reproduce", action="store_true")
    args = ap.parse_args(argv)
    import optuna
    import ray

    from torchrc.distributed.executor import RayExecutor
    from torchrc.distributed.study import tune

    print(f"machine: {platform.machine()}, {__import__('os').cpu_count()} cores; "
          f"{args.trials} trials, reservoir {args.neurons} neurons, {args.epochs} epochs")
    print("\n| workers | Ray start (s) | study wall (s) | per trial in worker (s) | "
          "overhead per trial (s) | trials/min |")
    print("|---|---|---|---|---|---|")
    base = None
    for k in args.workers:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            ex = RayExecutor(workers=k)
            ray.get(ray.remote(lambda: None).remote())
            start = time.perf_counter() - t0
            res = tune("reservoir", trials=args.trials, space=_space(Path(tmp), args.epochs,
                                                                      args.neurons),
                       out=tmp, executor=ex, progress=False)
            ex.close()
            study = optuna.load_study(study_name=res.study,
                                      storage=f"sqlite:///{Path(tmp).resolve()}/optuna.db")
            per = [t.user_attrs["seconds"] for t in study.trials if "seconds" in t.user_attrs]
            mean = sum(per) / len(per)
            over = res.wall_s * k / args.trials - mean
            base = base or res.wall_s
            print(f"| {k} | {start:.1f} | {res.wall_s:.1f} (x{base / res.wall_s:.2f}) | "
                  f"{mean:.2f} | {over:.2f} | {60 * args.trials / res.wall_s:.1f} |", flush=True)
    if args.reproduce:
        from torchrc.paper.reproduce import reproduce

        kw = dict(models=["reservoir", "mlp"], seeds=2, quick=True, progress=False,
                  echo=lambda *a: None, hybrid=False)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            reproduce(Path(tmp) / "serial", **kw)
            serial = time.perf_counter() - t0
            t0 = time.perf_counter()
            with RayExecutor(workers=2) as ex:
                start = time.perf_counter() - t0
                reproduce(Path(tmp) / "ray", executor=ex, **kw)
            par = time.perf_counter() - t0
            same = ((Path(tmp) / "serial" / "rows.csv").read_bytes()
                    == (Path(tmp) / "ray" / "rows.csv").read_bytes())
        print("\n| reproduce --quick (reservoir, mlp, 2 seeds, no closed loop) | wall (s) |")
        print("|---|---|")
        print(f"| serial | {serial:.1f} |")
        print(f"| Ray, 2 workers (incl. {start:.1f} s Ray start) | {par:.1f} |")
        print(f"\nrows.csv byte-identical: {same}")


if __name__ == "__main__":
    main()
