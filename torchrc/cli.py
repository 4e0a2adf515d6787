"""The ``torchrc`` command line: ``torchrc <command> [options]``.

Commands are looked up lazily so ``torchrc --help`` is fast. Every command turns the library's
``ValueError``/``KeyError``/``FileNotFoundError``/``OSError`` into one clear error line (exit 2), no
traceback, printed on its own line (open progress bars are closed first). SIGINT and SIGTERM stop a
command within a few seconds (exit 130 / 143): files are written atomically and ``report.md``
last, so nothing half-written looks complete, and rerunning the same ``reproduce`` continues
from the checkpoints already saved. ``reproduce``, ``fit`` and ``sweep`` run with one intra-op
thread unless ``--threads N`` or ``TORCHRC_THREADS`` says otherwise (``torchrc.threads``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from torchrc.errors import TorchrcError

__all__ = ["COMMANDS", "main", "run"]

COMMANDS = {
    "reproduce": "the main job: data, training of every model, every sweep, figures, report.md",
    "fit": "train one model from a config (LightningCLI): torchrc fit --config reservoir "
           "[--robot talos: its preset]",
    "sweep": "run every generalization sweep on a checkpoint: torchrc sweep --ckpt PATH",
    "export": "write a model's single step for a control loop: torchrc export --ckpt PATH "
              "--format torchscript|onnx|pt2 --out FILE",
    "demo": "load the robot and draw a few postures (a quick look at the kinematics)",
    "robot": "write or check a robot.yaml for any URDF: torchrc robot init URDF --left-tip L "
             "--right-tip R; torchrc robot check robot.yaml",
    "tune": "hyper-parameter search (Optuna, trials on Ray): torchrc tune --config reservoir",
}
# the viewer's commands (torchrc.viz.commands, needs the viz extra)
COMMANDS["view"] = "the robot in a 3-D browser viewer, the learned IK under the mouse"
COMMANDS["animate"] = "a GIF/MP4 of the robot tracking a motion, learned vs controller"

THREADS_HELP = ("intra-op threads per process (default: $TORCHRC_THREADS, else 1: the small "
                "networks run fastest on one; 0 = torch's default)")


def _threads_arg(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--threads", type=int, default=None, help=THREADS_HELP)


def _pop_threads(argv: list[str]) -> tuple[list[str], str | None]:
    """``--threads N`` / ``--threads=N`` taken out of a LightningCLI argument list."""
    out, threads, it = [], None, iter(argv)
    for a in it:
        if a == "--threads":
            threads = next(it, None)
            if threads is None:
                raise ValueError("--threads needs a value")
        elif a.startswith("--threads="):
            threads = a.split("=", 1)[1]
        else:
            out.append(a)
    return out, threads


def _demo(argv):
    ap = argparse.ArgumentParser(prog="torchrc demo", description=COMMANDS["demo"])
    ap.add_argument("--robot", default="asimo", help="shipped robot name or URDF path")
    ap.add_argument("--left-tip", default=None, help="left wrist link of a URDF (--robot file.urdf)")
    ap.add_argument("--right-tip", default=None, help="right wrist link of a URDF")
    ap.add_argument("--out", default="runs/demo", help="output folder (default: runs/demo)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing robot.png")
    args = ap.parse_args(argv)
    path = Path(args.out) / "robot.png"
    if (path.exists() or path.is_symlink()) and not args.overwrite:
        raise FileExistsError(f"{path} exists; choose another --out or pass --overwrite")
    import torch

    import torchrc
    from torchrc.paper.figures import draw_postures

    if args.robot.endswith(".urdf") and (args.left_tip is None or args.right_tip is None):
        raise ValueError(f"--robot {args.robot} is a URDF: name its wrist links with --left-tip LINK "
                         "--right-tip LINK")
    tips = {k: v for k, v in (("left_tip", args.left_tip), ("right_tip", args.right_tip)) if v}
    robot = torchrc.load_robot(args.robot, **tips)
    q = torch.zeros(3, robot.dof, dtype=robot.dtype)
    names = robot.joint_names

    def setq(i, **kw):  # joints of the shipped humanoid; another robot keeps what it lacks at 0
        for k, v in kw.items():
            if k in names:
                q[i, names.index(k)] = v

    arm = dict(l_shoulder_pitch=-0.5, l_shoulder_roll=0.2, l_elbow=-1.4,
               r_shoulder_pitch=-0.5, r_shoulder_roll=-0.2, r_elbow=-1.4)
    setq(1, **arm)
    setq(2, **{**arm, "hip_z": -0.1, "hip_pitch": 0.3, "r_shoulder_pitch": -1.2, "r_elbow": -0.6,
               "r_wrist": 1.0})
    q = robot.clamp(q)
    offsets = torch.tensor([[0.05, 0.0, 0.0], [0.15, 0.0, 0.05]], dtype=robot.dtype)
    draw_postures(robot, q, offsets, title=f"{robot.name}: three postures, tool offsets in red",
                  path=path)
    tips = robot.tool_tips(q, offsets)
    print(f"{robot.name}: {robot.dof} joints {names}")
    for i in range(q.shape[0]):
        print(f"posture {i}: tool tips left {tips[i, 0].tolist()} right {tips[i, 1].tolist()}")
    print(f"wrote {path}")


def _reproduce(argv):
    from torchrc.paper.reproduce import DEFAULT_MODELS, MODELS

    ap = argparse.ArgumentParser(prog="torchrc reproduce", description=COMMANDS["reproduce"])
    ap.add_argument("--out", default=None, help="output folder (default: runs/paper, or "
                    "runs/quick with --quick)")
    ap.add_argument("--seeds", type=int, default=3, help="networks per model (default 3)")
    ap.add_argument("--models", default=",".join(DEFAULT_MODELS),
                    help=f"comma-separated, from {sorted(MODELS)} (default: %(default)s)")
    ap.add_argument("--quick", action="store_true", help="smoke run: tiny trainings, reduced sweeps")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    ap.add_argument("--robot", default="asimo", help="shipped robot (asimo, talos, icub, g1) or "
                    "a robot.yaml (default: asimo)")
    ap.add_argument("--ablation", action="store_true", help="also run the reservoir ablation "
                    "(torchrc.paper.ablation, --seeds seeds per variant) and put it in the report")
    ap.add_argument("--overwrite", action="store_true", help="write into a folder that is not a "
                    "previous torchrc output, replacing same-named files (others are kept)")
    ap.add_argument("--no-hybrid", action="store_true", help="skip the closed-loop (HybridIK "
                    "refinement) section of the report")
    _threads_arg(ap)
    _add_scale_out_args(ap, "the (model, seed) trainings and their sweeps")
    args = ap.parse_args(argv)
    from torchrc.paper.report import comparison_table
    from torchrc.paper.reproduce import reproduce

    models = [m.strip() for m in args.models.split(",") if m.strip()]
    out = args.out or ("runs/quick" if args.quick else "runs/paper")
    executor = None
    if args.workers is not None or args.address is not None:   # Ray only when asked for
        from torchrc.distributed import make_executor

        executor = make_executor(workers=args.workers, address=args.address)
    try:
        res = reproduce(out, models, seeds=args.seeds, quick=args.quick,
                        progress=not args.no_progress, ablation=args.ablation,
                        overwrite=args.overwrite, hybrid=not args.no_hybrid, robot=args.robot,
                        threads=args.threads, executor=executor)
    finally:
        if executor is not None:
            executor.close()
    print()
    print(comparison_table(res["rows"], res["models"], res["timings"]))
    print(f"\nwrote {Path(out) / 'report.md'} in {res['wall_s']:.0f} s")


def _add_scale_out_args(ap, what: str) -> None:
    """``--workers K | --address ADDR``: run ``what`` as Ray tasks (extra ``torchrc[distributed]``)."""
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None, metavar="K",
                   help=f"run {what} as Ray tasks on K local cores (needs torchrc[distributed])")
    g.add_argument("--address", default=None, metavar="ADDR",
                   help=f"run {what} on the Ray cluster at ADDR (host:port of its head, or auto)")


def _tune(argv):
    from torchrc.distributed.cli import tune_main

    tune_main(argv, COMMANDS["tune"], _add_scale_out_args)


def _sweep(argv):
    ap = argparse.ArgumentParser(prog="torchrc sweep", description=COMMANDS["sweep"])
    ap.add_argument("--ckpt", required=True, help="a checkpoint written by fit or reproduce")
    ap.add_argument("--out", default=None, help="folder for rows.csv and TensorBoard "
                    "(default: next to the checkpoint)")
    ap.add_argument("--name", default=None, help="model name in the rows (default: file stem)")
    ap.add_argument("--overwrite", action="store_true", help="write into a folder that is not a "
                    "previous torchrc output, replacing same-named files (others are kept)")
    _threads_arg(ap)
    args = ap.parse_args(argv)
    from torchrc.threads import threads_scope

    with threads_scope(args.threads):
        _sweep_run(args)


def _sweep_run(args):
    import torchrc
    from torchrc.eval.sweeps import all_cases, evaluate, reference
    from torchrc.paper.outputs import OutputFolder
    from torchrc.paper.report import comparison_table, write_csv
    from torchrc.paper.reproduce import log_sweeps

    ckpt = Path(args.ckpt)
    model = torchrc.load_model(ckpt)
    name = args.name or ckpt.stem
    out = Path(args.out) if args.out else ckpt.parent / f"sweep-{ckpt.stem}"
    with OutputFolder(out, "torchrc sweep", overwrite=args.overwrite, planned=["rows.csv"]):
        robot = torchrc.load_robot(getattr(model.hparams, "robot", "asimo"))
        cases = all_cases(ws=torchrc.data.placement(robot))
        rows, _ = reference(cases, robot)
        rows += evaluate(model, robot, cases, name, seed=0)
        from torch.utils.tensorboard import SummaryWriter
        w = SummaryWriter(str(out / "tb" / name))
        log_sweeps(w, [r for r in rows if r["model"] == name])
        w.close()
        write_csv(rows, out / "rows.csv")
    print(comparison_table(rows, [name], {}))
    print(f"wrote {out / 'rows.csv'} and {out / 'tb'}")


def _export(argv):
    from torchrc.models.export import FORMATS

    ap = argparse.ArgumentParser(prog="torchrc export", description=COMMANDS["export"])
    ap.add_argument("--ckpt", required=True, help="a checkpoint written by fit or reproduce")
    ap.add_argument("--format", default="torchscript", choices=FORMATS)
    ap.add_argument("--out", required=True, help="file to write (its metadata goes to FILE.json)")
    args = ap.parse_args(argv)
    import torchrc
    from torchrc.models.export import export_step

    out = Path(args.out)
    if out.exists() or out.with_name(out.name + ".json").exists():
        raise FileExistsError(f"{out} (or its .json) exists; choose another --out")
    model = torchrc.load_model(args.ckpt)
    path = export_step(model, out, args.format)
    print(f"wrote {path} and {path.name}.json ({args.format}: step(u (12,), state) -> "
          "(q, state_next))")


def _fit(argv):
    from torchrc.threads import threads_scope
    from torchrc.training import run_cli

    argv, threads = _pop_threads(list(argv))
    from torchrc.configs.presets import fit_args  # --robot X: the robot's preset config

    argv, note = fit_args(argv)
    if note:
        print(note, file=sys.stderr)
    with threads_scope(threads):
        run_cli(["fit", *argv])


def _robot(argv):
    from torchrc.threads import threads_scope
    from torchrc.wizard import main as robot_main

    argv, threads = _pop_threads(list(argv))
    with threads_scope(threads):
        robot_main(argv)


def _view(argv):
    from torchrc.viz.commands import view_command

    view_command(argv)


def _animate(argv):
    from torchrc.viz.commands import animate_command

    animate_command(argv)


def _usage() -> str:
    lines = ["usage: torchrc <command> [options]", "", "commands:"]
    lines += [f"  {name:<10} {text}" for name, text in COMMANDS.items()]
    lines += ["", "Run 'torchrc <command> --help' for a command's options. 'fit', 'reproduce' and "
              "'sweep' take --threads N (default: $TORCHRC_THREADS, else 1)."]
    return "\n".join(lines)


def _close_progress_bars() -> None:
    """Close every open tqdm bar, so that what is printed next starts on a line of its own."""
    tq = sys.modules.get("tqdm")
    if tq is None:
        return
    bars = list(getattr(tq.tqdm, "_instances", ()))
    for bar in bars:
        with contextlib.suppress(Exception):
            bar.leave = False
            bar.close()
    if bars:
        sys.stderr.write("\n")
        sys.stderr.flush()


class _Stop:
    """SIGINT / SIGTERM -> ``KeyboardInterrupt`` in the main thread, remembering the signal.

    Python runs a signal handler only between bytecodes of the main thread (a long native call
    delays it), and an exception raised while the main thread is inside a C callback (numba's
    compiler calling back into Python, for one) is printed and dropped. So a watchdog thread
    hears every signal at once through ``signal.set_wakeup_fd`` (written by the C-level handler,
    whatever the main thread is doing): if the command has not returned ``grace_s`` seconds after
    the first signal, it prints the stop line and ends the process (``os._exit``); a second signal
    ends it at once. That is safe because every torchrc file is written atomically and enters the
    output manifest when it is written (``torchrc.paper.outputs``): what is on disk is
    complete, and a rerun continues. ``grace_s``: ``$TORCHRC_STOP_GRACE`` seconds, default 5
    (``tune``: 60, see ``GRACE``).
    Once ``main`` has returned (``finished``), the watchdog stands down.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)
    #: Commands that stop themselves (``tune`` acts on a flag within a second, or a serial trial
    #: within one training batch, then cancels its Ray tasks and marks their trials failed): the
    #: watchdog only backs them up.
    GRACE = {"tune": 60.0}

    def __init__(self, cmd: str = "", grace_s: float | None = None):
        self.cmd = cmd
        self.signum: int | None = None
        if grace_s is None:
            grace_s = float(os.environ.get("TORCHRC_STOP_GRACE", self.GRACE.get(cmd, 5.0)))
        self.grace_s = grace_s
        self.printed = False
        self.finished = threading.Event()
        self._old: dict = {}
        self._old_fd: int | None = None
        self._pair: tuple | None = None

    def message(self, signum: int | None = None) -> str:
        """The one line printed when the command stops on a signal."""
        name = signal.Signals(signum or self.signum).name
        more = " rerun the same command to continue." if self.cmd == "reproduce" else ""
        return (f"torchrc {self.cmd}: stopped by {name}; every file written is complete "
                f"(report.md comes last).{more}")

    def _exit_now(self, signum: int) -> None:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            if not self.printed:
                sys.stderr.write("\n" + self.message(signum) + "\n")
            sys.stderr.flush()
        os._exit(128 + signum)

    def _watchdog(self, sock) -> None:
        first = None                                  # (signal, deadline) of the first one
        while not self.finished.is_set():
            if first is not None and time.monotonic() >= first[1]:
                self._exit_now(first[0])              # the grace is over
            try:
                sock.settimeout(None if first is None else max(1e-3, first[1] - time.monotonic()))
                data = sock.recv(64)
            except TimeoutError:
                continue
            except OSError:
                return                                # closed: main() has returned
            if self.finished.is_set() or not data:
                return
            data = bytes(b for b in data if b in self.SIGNALS)   # not other handlers' signals
            if data and (first is not None or len(data) > 1):
                self._exit_now(first[0] if first else data[0])   # a second signal: now
            if data:
                first = (data[0], time.monotonic() + self.grace_s)

    def _handler(self, signum, frame):
        if self.signum is None:
            self.signum = signum
            raise KeyboardInterrupt(signal.Signals(signum).name)

    def __enter__(self):
        if threading.current_thread() is not threading.main_thread():
            return self                              # not the main thread: leave them alone
        for s in self.SIGNALS:
            self._old[s] = signal.signal(s, self._handler)
        self._pair = socket.socketpair()
        self._pair[0].setblocking(False)
        self._old_fd = signal.set_wakeup_fd(self._pair[0].fileno(), warn_on_full_buffer=False)
        threading.Thread(target=self._watchdog, args=(self._pair[1],), name="torchrc-stop",
                         daemon=True).start()
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        if self._pair is not None:
            signal.set_wakeup_fd(self._old_fd if self._old_fd is not None else -1)
        return False

    def close(self) -> None:
        """The command has returned: stand the watchdog down."""
        self.finished.set()
        if self._pair is not None:
            for sock in self._pair:
                with contextlib.suppress(OSError):
                    sock.close()
            self._pair = None


def main(argv: Sequence[str] | None = None) -> int:
    """The ``torchrc`` command line: run one command (``COMMANDS``).

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments, the command first (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0 done, 2 a usage or input error (printed as one line naming the
        command), 128 + the signal after a stop by SIGINT/SIGTERM.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    cmd, rest = argv[0], argv[1:]
    os.environ.setdefault("MPLBACKEND", "Agg")   # the command draws into files, never windows
    handlers = {"demo": _demo, "reproduce": _reproduce, "fit": _fit, "sweep": _sweep,
                "export": _export, "robot": _robot, "tune": _tune}
    handlers.update(view=_view, animate=_animate)
    if cmd not in handlers:
        print(f"torchrc: unknown command '{cmd}'\n\n{_usage()}", file=sys.stderr)
        return 2
    stop = _Stop(cmd)
    try:
        with stop:
            handlers[cmd](rest)
    except (ValueError, KeyError, FileNotFoundError, OSError, ImportError, TorchrcError) as exc:
        _close_progress_bars()
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"torchrc {cmd}: error: {msg}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemExit):
        # Lightning turns a KeyboardInterrupt during fit into sys.exit(1) after its own cleanup
        if stop.signum is None or cmd == "tune":   # tune prints its own line and exit status
            raise
        _close_progress_bars()
        print(stop.message(), file=sys.stderr)
        stop.printed = True
        return 128 + stop.signum
    finally:
        stop.close()
    return 0


def _end_stopped(code: list) -> None:
    """atexit handler of ``run``: after a stop by a signal, end the process here."""
    if code:
        if "logging" in sys.modules:
            sys.modules["logging"].shutdown()
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code[0])


def run() -> None:
    """The ``torchrc`` console command: ``main``, then exit with its code.

    After a stop by SIGINT/SIGTERM (exit code 128 + signal) the atexit handlers of everything
    the command imported still run (Ray and multiprocessing shut down, writers flush), then the
    process ends (``os._exit``) without the interpreter's teardown, which spends seconds of CPU
    freeing torch/Lightning/numba objects (9 s of wall time on a loaded 2-core machine) and, on
    Python 3.11, turns the exit code into a SIGINT death when the interrupt landed inside an
    ``exec``. The handler is registered before ``main`` imports anything heavy, so it runs
    after theirs (atexit runs last-in, first-out). Every other exit is the normal one, with the
    objects alive at the end frozen (``gc.freeze``): the interpreter's teardown still runs the
    atexit handlers, flushes and frees everything by reference count, but its final cyclic
    collections no longer traverse every torch/Lightning/numba object (they took most of the
    time between a command's last line and the end of its process; only unreachable cycles
    alive at the end are left to the operating system).
    """
    import atexit
    import gc

    code: list = []
    atexit.register(_end_stopped, code)
    try:
        rc = main()
    finally:   # (also when main raises SystemExit: tune's stop by a signal)
        gc.freeze()
    if rc > 128 and rc - 128 in (signal.SIGINT, signal.SIGTERM):
        code.append(rc)
    sys.exit(rc)


if __name__ == "__main__":
    run()
