"""Per-robot presets: tune a config on a robot's hold-out data, then compare the tuned config with
the default on that robot's test sweeps (which the search never saw).

    python scripts/tune_presets.py [--robots talos icub g1] [--config reservoir] [--trials 12]
                                   [--workers 2] [--seeds 0 1] [--out runs/presets]

For each robot: ``torchrc tune --config CONFIG --robot ROBOT`` (study ``CONFIG-ROBOT`` in
``<out>/optuna.db``), then the default config, the tuned one and the default MLP are trained with
``--seeds`` and evaluated on every sweep. Prints, per robot, the issue's targets: spatial r = 20 cm
(2x) and tool 15 cm (3x) errors divided by the robot's scale (ASIMO's: 2.67 and 2.57 cm) and the
Table II tests against the MLP. A tuned config is worth shipping only if it beats the default.
"""

from __future__ import annotations

import argparse
import logging
import time
import warnings
from pathlib import Path


def train_and_sweep(config: str, robot_name: str, seeds: list[int]) -> list[dict]:
    """Rows of every sweep for ``config`` trained on ``robot_name`` with each seed."""
    import torchrc
    from torchrc.data import placement
    from torchrc.eval.sweeps import all_cases, evaluate
    from torchrc.training import build, seed_overrides

    robot = torchrc.load_robot(robot_name)
    cases = all_cases(ws=placement(robot))
    rows = []
    for seed in seeds:
        cli = build(config, seed_overrides(config, seed) + [
            "--trainer.callbacks=[]", "--trainer.logger=false",
            "--trainer.enable_checkpointing=false", "--trainer.enable_progress_bar=false",
            f"--model.init_args.robot={robot_name}", f"--data.init_args.robot={robot_name}"])
        cli.trainer.fit(cli.model, cli.datamodule)
        rows += evaluate(cli.model.eval(), robot, cases, "m", seed)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["talos", "icub", "g1"])
    ap.add_argument("--config", default="reservoir")
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--out", default="runs/presets")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)
    import torchrc
    from torchrc.data import placement
    from torchrc.distributed.study import tune
    from torchrc.eval.summaries import SPATIAL_20, TESTS, TOOL_15

    print("| robot | model | hold-out (mm) | spatial 20 / scale (cm) | tool 15 / scale (cm) | "
          "tests (cm) | tune (s) | eval (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for robot in args.robots:
        scale = placement(torchrc.load_robot(robot)).scale
        res = tune(args.config, robot=robot, trials=args.trials, workers=args.workers,
                   out=args.out, progress=False)
        for label, cfg, hold in ((f"{args.config} (default)", args.config, None),
                                 (f"{args.config} (tuned)", str(res.best_config),
                                  res.best_value), ("mlp (default)", "mlp", None)):
            t0 = time.perf_counter()
            rows = train_and_sweep(cfg, robot, args.seeds)
            sp, tl, te = (s.stat(rows, "m")[0] * 100 for s in (SPATIAL_20, TOOL_15, TESTS))
            print(f"| {robot} | {label} | {'' if hold is None else f'{hold * 1e3:.2f}'} | "
                  f"{sp / scale:.2f} | {tl / scale:.2f} | {te:.2f} | "
                  f"{res.wall_s:.0f} | {time.perf_counter() - t0:.0f} |", flush=True)
    print(f"\nstudies in {Path(args.out) / 'optuna.db'}; seeds {args.seeds}")


if __name__ == "__main__":
    main()
