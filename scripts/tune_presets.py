"""Per-robot presets: tune each config on a robot's training data (``torchrc tune``, the objective
of its search space; the packaged default enqueued as the first trial), then measure the default
and the tuned config on that robot's test sweeps (which the search never saw).

    python scripts/tune_presets.py [--robots talos icub g1] [--configs reservoir mlp]
                                   [--trials reservoir=12 mlp=3] [--seeds 0 1]
                                   [--out runs/presets] [--write] [--compare mlp]
                                   [--trial-seeds reservoir=5] [--no-prune]
                                   [--objective 'extrapolate;caps=up,out']
                                   [--space FILE] [--from-preset]

For each robot and config: study ``preset-CONFIG-ROBOT`` in ``<out>/optuna.db`` over
``torchrc/configs/search/presets/CONFIG.yaml`` (a narrow space around the ASIMO defaults), trials
one after another in this process (one intra-op thread), TPE seeded by the space, so rerunning the
command rebuilds (or continues) the same database. ``--write`` ships each study's best
configuration (chosen on the hold-out only) as ``torchrc/configs/presets/ROBOT/CONFIG.yaml``,
which ``torchrc reproduce --robot ROBOT`` then trains.

Then every (config, default|tuned) is trained with ``--seeds`` and evaluated on every sweep (a
tuned config whose best trial is the default itself is not trained twice), and scored with the
interpolating hold-out (seed 0) for comparison. ``--compare mlp`` also evaluates the MLP that
ships for the robot now (its preset, or the packaged config) without tuning it, for the targets. Printed, per robot: the
spatial r = 20 cm (2x) and tool 15 cm (3x) errors divided by the robot's scale (ASIMO's default
reservoir: 2.67 and 2.57 cm) and the Table II tests (circle, line, static). Rows are cached in
``<out>/eval/`` so a rerun only computes what is missing.

``--from-preset`` is a local search around what ships: each study starts from the robot's shipped
preset instead of the packaged config (trial #0 = the preset's values, so ``--space`` must hold
them), and the preset takes the place of the default in the table (row ``preset``).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PRESET_SPACES = ROOT / "torchrc" / "configs" / "search" / "presets"
#: ASIMO's default reservoir (docs/results): spatial 2x and tool 3x errors (cm)
ASIMO_SPATIAL_20, ASIMO_TOOL_15 = 2.67, 2.57
#: the median pruner's warm-up of an unpruned study (``--no-prune``): beyond any epoch count
NO_PRUNE = 1_000_000


def train_and_sweep(config: str, robot_name: str, seeds: list[int]) -> list[dict]:
    """Rows of every sweep for ``config`` trained on ``robot_name`` with each seed (1 thread)."""
    import torchrc
    from torchrc.data import placement
    from torchrc.eval.sweeps import all_cases, evaluate
    from torchrc.threads import threads_scope
    from torchrc.training import build, seed_overrides

    robot = torchrc.load_robot(robot_name)
    cases = all_cases(ws=placement(robot))
    rows = []
    with threads_scope(1):
        for seed in seeds:
            cli = build(config, seed_overrides(config, seed) + [
                "--trainer.callbacks=[]", "--trainer.logger=false",
                "--trainer.enable_checkpointing=false", "--trainer.enable_progress_bar=false",
                "--trainer.enable_model_summary=false",
                f"--model.init_args.robot={robot_name}", f"--data.init_args.robot={robot_name}"])
            cli.trainer.fit(cli.model, cli.datamodule)
            rows += evaluate(cli.model.eval(), robot, cases, "m", seed)
    return rows


def _cached_rows(path: Path, config: str, robot: str, seeds: list[int]) -> tuple[list, float]:
    if path.is_file():
        rec = json.loads(path.read_text())
        return rec["rows"], rec["seconds"]
    t0 = time.perf_counter()
    rows = train_and_sweep(config, robot, seeds)
    seconds = time.perf_counter() - t0
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"config": config, "robot": robot, "seeds": seeds,
                                "seconds": seconds, "rows": rows}))
    return rows, seconds


def _cached_holdout(path: Path, config: str, robot: str) -> float:
    """The interpolating hold-out score (m, seed 0) of ``config`` on ``robot``, cached."""
    from torchrc.distributed.objective import evaluate_config

    if path.is_file():
        return json.loads(path.read_text())["value"]
    res = evaluate_config(config, robot, "holdout", seeds=(0,), threads=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"config": config, "robot": robot, "value": res["value"],
                                "seconds": res["seconds"]}))
    return res["value"]


def space_file(config: str, n_seeds: int | None, out: Path, prune: bool = True,
               objective: str | None = None, base: Path | None = None) -> Path:
    """The preset search space of ``config``; with ``n_seeds``, ``prune=False`` or ``objective``
    a copy in ``<out>/spaces/`` whose trials are scored with seeds 0..n_seeds-1, never pruned (the
    median pruner's warm-up beyond any epoch count) and/or by another objective (an
    ``Objective.parse`` spec, checked here); same ranges and sampler. Neither the pruner nor the
    copy's place is part of the study's digest, so a study can continue unpruned. ``base``
    replaces the packaged preset space (``--space``)."""
    import yaml

    from torchrc.distributed.holdout import Objective

    path = Path(base) if base is not None else PRESET_SPACES / f"{config}.yaml"
    if n_seeds is None and prune and objective is None:
        return path
    space = yaml.safe_load(path.read_text())
    changes = []
    if objective is not None:
        space["objective"] = str(Objective.parse(objective, "--objective"))
        changes.append(f"objective {space['objective']}")
    if n_seeds is not None:
        if n_seeds < 1:
            raise SystemExit(f"--trial-seeds {config}={n_seeds}: need at least one seed")
        space["seeds"] = list(range(n_seeds))
        changes.append(f"seeds 0..{n_seeds - 1}")
    if not prune:
        space["pruner"] = {"n_warmup_steps": NO_PRUNE}
        changes.append("no pruning")
    dest = out / "spaces" / f"{config}.yaml"
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(f"# {path.name} with {', '.join(changes)} (scripts/tune_presets.py)\n"
                    + yaml.safe_dump(space, sort_keys=False))
    return dest


def ship(best: Path, robot: str, config: str, command: str) -> Path:
    """Copy a study's best config to ``torchrc/configs/presets/<robot>/<config>.yaml`` with the
    command that rebuilds its study in the header."""
    from torchrc.configs.presets import PRESET_DIR

    dest = PRESET_DIR / robot / f"{config}.yaml"
    dest.parent.mkdir(parents=True, exist_ok=True)
    text = best.read_text()
    db = (best.parent / "optuna.db").resolve()   # the recorded storage: relative to the checkout
    text = text.replace(f"sqlite:///{db}", f"sqlite:///{os.path.relpath(db, ROOT)}")
    head = (f"# Preset of '{config}' for the robot {robot}, picked by `torchrc reproduce|fit|tune "
            f"--robot {robot}`.\n# Rebuild its study: {command}\n")
    dest.write_text(head + text)
    return dest


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["talos", "icub", "g1"])
    ap.add_argument("--configs", nargs="+", default=["reservoir", "mlp"])
    ap.add_argument("--trials", nargs="+", default=["reservoir=12", "mlp=3"],
                    help="CONFIG=N finished trials per study")
    ap.add_argument("--trial-seeds", nargs="+", default=[],
                    help="CONFIG=N: score each trial with seeds 0..N-1 instead of the space's own "
                         "(the space is copied with that change to <out>/spaces/CONFIG.yaml)")
    ap.add_argument("--no-prune", action="store_true",
                    help="never prune a trial (the space copied to <out>/spaces/; a study "
                         "pruned before can continue unpruned)")
    ap.add_argument("--objective", default=None, metavar="SPEC",
                    help="score trials by this objective instead of the space's (e.g. "
                         "'extrapolate;caps=up,out'; the space is copied to <out>/spaces/)")
    ap.add_argument("--space", default=None, metavar="FILE",
                    help="search space instead of the packaged preset space (one config)")
    ap.add_argument("--from-preset", action="store_true",
                    help="start each study from the robot's shipped preset (trial #0; the space "
                         "must hold its values) instead of the packaged config")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--out", default="runs/presets")
    ap.add_argument("--write", action="store_true", help="ship the best configs as presets")
    ap.add_argument("--compare", nargs="*", default=[], help="configs evaluated as they ship for "
                    "the robot (preset or packaged), not tuned: the MLP of the targets")
    args = ap.parse_args(argv)
    trials = {k: int(v) for k, v in (t.split("=") for t in args.trials)}
    trial_seeds = {k: int(v) for k, v in (t.split("=") for t in args.trial_seeds)}
    warnings.filterwarnings("ignore")
    logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)
    import optuna

    import torchrc
    from torchrc.configs.presets import resolve
    from torchrc.data import placement
    from torchrc.distributed.executor import SerialExecutor
    from torchrc.distributed.storage import default_storage
    from torchrc.distributed.study import tune
    from torchrc.eval.summaries import SPATIAL_20, TEST_CIRCLE, TEST_LINE, TEST_STATIC, TOOL_15

    out = Path(args.out)
    t_all = time.perf_counter()
    lines = ["| robot | model | objective (mm) | hold-out (mm) | spatial 20 / scale (cm) | "
             "tool 15 / scale (cm) | circle (cm) | line (cm) | static (cm) | tune (s) | "
             "train+sweeps (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for robot in args.robots:
        scale = placement(torchrc.load_robot(robot)).scale
        stats: dict[str, list[float]] = {}
        for config in args.configs:
            study = f"preset-{config}-{robot}"
            space = space_file(config, trial_seeds.get(config), out, prune=not args.no_prune,
                               objective=args.objective, base=args.space)
            res = tune(config, robot=robot, trials=trials[config], study=study,
                       space=space, out=out, progress=False,
                       executor=SerialExecutor(), enqueue_default=True, threads=1,
                       preset=args.from_preset)
            s = optuna.load_study(study_name=study, storage=default_storage(out))
            default = next(t for t in s.trials if t.user_attrs.get("torchrc_default"))
            best_is_default = s.best_trial.number == default.number
            print(f"{robot} {config}: {res.complete} complete, {res.pruned} pruned, {res.failed} "
                  f"failed in {res.wall_s:.0f} s; default {default.value * 1e3:.3f} mm, best "
                  f"#{s.best_trial.number} {s.best_value * 1e3:.3f} mm {res.best_params} "
                  f"(objective {res.objective})",
                  flush=True)
            if args.write:
                cmd = (f"python scripts/tune_presets.py --robots {robot} --configs {config} "
                       f"--trials {config}={trials[config]} --out {args.out}"
                       + (f" --trial-seeds {config}={trial_seeds[config]}"
                          if config in trial_seeds else "")
                       + (" --no-prune" if args.no_prune else "")
                       + (f" --objective '{args.objective}'" if args.objective else "")
                       + (f" --space {args.space}" if args.space else "")
                       + (" --from-preset" if args.from_preset else ""))
                print(f"  shipped {ship(res.best_config, robot, config, cmd)}", flush=True)
            start = ("preset", resolve(config, robot)) if args.from_preset else ("default", config)
            variants = [(*start, default.value)]
            if not best_is_default:
                variants.append(("tuned", str(res.best_config), s.best_value))
            for label, cfg, hold in variants:
                rows, sec = _cached_rows(out / "eval" / f"{robot}-{config}-{label}.json", cfg,
                                         robot, args.seeds)
                interp = _cached_holdout(out / "eval" / f"{robot}-{config}-{label}-holdout.json",
                                         cfg, robot)
                sp, tl = (x.stat(rows, "m")[0] * 100 / scale for x in (SPATIAL_20, TOOL_15))
                tests = [x.stat(rows, "m")[0] * 100 for x in (TEST_CIRCLE, TEST_LINE, TEST_STATIC)]
                stats[f"{config} ({label})"] = [sp, tl, *tests]
                first = label == start[0]
                lines.append(f"| {robot} | {config} ({label}{', = best' if first and best_is_default else ''}) | "
                             f"{hold * 1e3:.3f} | {interp * 1e3:.3f} | {sp:.2f} | {tl:.2f} | "
                             + " | ".join(f"{t:.2f}" for t in tests)
                             + f" | {res.wall_s:.0f} | {sec:.0f} |")
                print(lines[-1], flush=True)
        for config in args.compare:
            cfg = resolve(config, robot)
            rows, sec = _cached_rows(out / "eval" / f"{robot}-{config}-shipped.json", cfg, robot,
                                     args.seeds)
            sp, tl = (x.stat(rows, "m")[0] * 100 / scale for x in (SPATIAL_20, TOOL_15))
            tests = [x.stat(rows, "m")[0] * 100 for x in (TEST_CIRCLE, TEST_LINE, TEST_STATIC)]
            stats[f"{config} (tuned)"] = [sp, tl, *tests]
            lines.append(f"| {robot} | {config} (shipped: {Path(cfg).name}) | - | - | {sp:.2f} | "
                         f"{tl:.2f} | " + " | ".join(f"{t:.2f}" for t in tests) + f" | - | {sec:.0f} |")
            print(lines[-1], flush=True)
        _targets(robot, stats, args.configs + args.compare)
    print("\n" + "\n".join(lines))
    print(f"\nseeds {args.seeds}; trials {trials}; studies in {default_storage(out)}; "
          f"total {time.perf_counter() - t_all:.0f} s")


def _targets(robot: str, stats: dict, configs: list[str]) -> None:
    """The issue's targets for the shipped (best-on-hold-out) reservoir against the MLP."""
    if "reservoir" not in configs or "mlp" not in configs:
        return
    res = (stats.get("reservoir (tuned)") or stats.get("reservoir (preset)")
           or stats["reservoir (default)"])
    mlp = stats.get("mlp (tuned)") or stats["mlp (default)"]
    ok = [res[0] <= ASIMO_SPATIAL_20, res[1] <= ASIMO_TOOL_15,
          *(r <= 1.1 * m for r, m in zip(res[2:], mlp[2:]))]
    print(f"{robot} targets: spatial-20/scale {res[0]:.2f} <= {ASIMO_SPATIAL_20}: {ok[0]}; "
          f"tool-15/scale {res[1]:.2f} <= {ASIMO_TOOL_15}: {ok[1]}; Table II within 10 % of "
          f"the MLP (circle, line, static): {ok[2:]} (ratios "
          + ", ".join(f"{r / m:.2f}" for r, m in zip(res[2:], mlp[2:])) + ")", flush=True)


if __name__ == "__main__":
    main()
