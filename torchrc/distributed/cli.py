"""The ``torchrc tune`` command (its arguments and output; the work is ``tune``)."""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable

__all__ = ["tune_main"]


def tune_main(argv: list[str], description: str, add_scale_out_args: Callable) -> None:
    """Parse ``torchrc tune`` arguments, run the study, print where the best config went.

    Parameters
    ----------
    argv : list of str
        The arguments after ``torchrc tune``.
    description : str
        The command's one-line help.
    add_scale_out_args : callable
        Adds ``--workers`` / ``--address`` to a parser (shared with ``reproduce``).

    Raises
    ------
    SystemExit
        128 + the signal number when a signal stopped the study (one line on stderr).
    """
    ap = argparse.ArgumentParser(prog="torchrc tune", description=description)
    ap.add_argument("--config", default="reservoir", help="packaged config, echo-state task "
                    "(esn-mackey-glass, esn-narma10) or YAML to tune (default: reservoir)")
    ap.add_argument("--robot", default="asimo", help="shipped robot (asimo, talos, icub, g1)")
    ap.add_argument("--trials", type=int, default=20, help="finished trials the study should "
                    "hold (rerunning continues it; default 20)")
    ap.add_argument("--timeout", type=float, default=None, metavar="S",
                    help="start no trial after S seconds")
    ap.add_argument("--storage", default=None, metavar="URL", help="SQLAlchemy URL of the study "
                    "(default sqlite:///<out>/optuna.db; postgresql://... to share one study)")
    ap.add_argument("--study", default=None, metavar="NAME",
                    help="study name (default <config>-<robot>)")
    ap.add_argument("--space", default=None, metavar="FILE", help="search space YAML (default: "
                    "torchrc/configs/search/<config>.yaml)")
    ap.add_argument("--out", default="runs/tune", help="folder of the default storage and of "
                    "the best config <study>.yaml (default runs/tune)")
    ap.add_argument("--seed", type=int, default=None, help="seed of the TPE sampler")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--enqueue-default", action="store_true", help="a new study's first trial "
                    "is the config's own values (the shipped default as the baseline)")
    ap.add_argument("--threads", type=int, default=None, help="intra-op torch threads of each "
                    "trial (default: $TORCHRC_THREADS, else 1)")
    ap.add_argument("--objective", default=None, metavar="KIND", help="validation scheme: "
                    "holdout (the last 12.5 %% of each training offset) or offset-out[:NAME,...] "
                    "(leave a training tool out and predict it; without names the tools whose "
                    "removal keeps every direction of variation) or extrapolate[:NAME,...][;caps=up,out]"
                    "[;cap=0.8][;free_run=W][;tool_fold=largest] (also hold out the right target's outer "
                    "caps; free_run adds W times the worst free run of a whole training segment, a "
                    "stability term; tool_fold=largest leaves the longest training tool out); "
                    "default: the search space's "
                    "objective, else holdout")
    ap.add_argument("--no-preset", action="store_true", help="start from the packaged config "
                    "even where the robot has a preset (torchrc/configs/presets/ROBOT/)")
    ap.add_argument("--serial", action="store_true", help="run the trials one after another in "
                    "this process, without Ray")
    add_scale_out_args(ap, "the trials (default: Ray on all local cores)")
    args = ap.parse_args(argv)
    if args.serial and (args.workers is not None or args.address is not None):
        ap.error("--serial runs without Ray: not with --workers / --address")
    from torchrc.distributed.executor import SerialExecutor
    from torchrc.distributed.study import tune

    try:
        res = tune(args.config, robot=args.robot, trials=args.trials, timeout=args.timeout,
                   storage=args.storage, study=args.study, workers=args.workers,
                   address=args.address, space=args.space, out=args.out,
                   progress=not args.no_progress, sampler_seed=args.seed,
                   executor=SerialExecutor() if args.serial else None,
                   enqueue_default=args.enqueue_default, threads=args.threads,
                   objective=args.objective, preset=not args.no_preset)
    except KeyboardInterrupt as exc:
        signum = _signum(exc)
        print(f"torchrc tune: stopped by {signal.Signals(signum).name}; finished trials are kept "
              "in the study and running ones marked failed: rerun the same command to continue",
              file=sys.stderr, flush=True)
        raise SystemExit(128 + signum) from None
    print(f"study '{res.study}' (from {res.base}) in {res.storage}: {res.complete} complete, "
          f"{res.pruned} pruned, "
          f"{res.failed} failed ({res.ran} run now, {res.wall_s:.0f} s)")
    if res.best_config is not None:
        score = (f"validation NRMSE {res.best_value:.6g}" if res.objective == "validation-nrmse"
                 else f"tool-tip error {res.best_value * 1000:.3f} mm ({res.objective})")
        print(f"best {score} with {res.best_params}")
        use = ("an echo-state task config: torchrc.distributed.rc_task.fit_esn"
               if res.objective == "validation-nrmse" else f"torchrc fit --config {res.best_config}")
        print(f"wrote {res.best_config}  ({use})")
    print(f"inspect: optuna-dashboard {res.storage}")


def _signum(exc: KeyboardInterrupt) -> int:
    """The signal behind an interrupt: ``RunInterrupted.signum``, a signal name as the message
    (the CLI's own handler), else SIGINT (Ctrl-C)."""
    if hasattr(exc, "signum"):
        return int(exc.signum)
    name = exc.args[0] if exc.args else ""
    return int(signal.Signals[name]) if name in signal.Signals.__members__ else int(signal.SIGINT)
