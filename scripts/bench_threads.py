"""Wall time of ``torchrc reproduce`` with torch's default intra-op threads and with torchrc's
default (1), while CPU hogs keep the cores busy.

    python scripts/bench_threads.py [--full] [--concurrent] [--models M] [--hogs 2] [--max-s S]

Each measurement is a fresh ``torchrc reproduce`` process into a temporary folder, threads set by
``--threads``: ``0`` (torch's own count: the cores, i.e. the behaviour before torchrc set it) and
``1``. Without ``--full`` it is the smoke variant (``--quick --seeds 1 --no-hybrid``); with
``--full`` it is exactly what ``make reproduce`` runs (all models, 3 seeds, the closed loop).

Sequential (default): the two runs one after another, order 0, 1, 0, 1, ... With ``--concurrent``
both run at the same time, so they see the same machine (each is also load for the other, as on
any shared machine). A run still going after ``--max-s`` is stopped (SIGTERM) and reported as
"stopped" with how far it got (its last progress line) -- a lower bound, never a made-up time.
The hogs are busy-loop processes that end with the script. Prints one line per run.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import tempfile
import time


def _hog(stop_at: float) -> None:
    x = 0
    while time.time() < stop_at:          # bounded: ends by itself
        x += 1


def _command(args, threads: int, out: str) -> list[str]:
    cmd = [sys.executable, "-m", "torchrc.cli", "reproduce", "--threads", str(threads),
           "--no-progress", "--out", out]
    if not args.full:
        cmd += ["--quick", "--seeds", "1", "--no-hybrid"]
    if args.models:
        cmd += ["--models", args.models]
    return cmd


class Run:
    """One ``torchrc reproduce`` child with its log; ``result()`` once it ended or was stopped."""

    def __init__(self, args, threads: int, tmp: str):
        self.threads = threads
        self.log_path = os.path.join(tmp, f"threads{threads}.log")
        self.log = open(self.log_path, "w")
        self.t0 = time.perf_counter()
        self.proc = subprocess.Popen(_command(args, threads, os.path.join(tmp, f"out{threads}")),
                                     stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.stopped = False

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def stop(self) -> None:
        """SIGTERM; records how far the run got and how long it took to stop."""
        self.stopped, self.progress = True, self.last_line()
        t = time.perf_counter()
        os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self.stop_s = time.perf_counter() - t

    def last_line(self) -> str:
        """How far the run got: its last ``[k/4]`` stage and the trainings finished so far."""
        with open(self.log_path) as f:
            lines = [ln.strip() for ln in f if ln.strip()]
        stages = [ln for ln in lines if ln.startswith("[")]
        done = sum("`Trainer.fit` stopped" in ln for ln in lines)
        return f"{stages[-1] if stages else '(no stage yet)'}; {done} trainings finished"

    def result(self, wall: float) -> str:
        self.log.close()
        if self.stopped:
            return (f"threads {self.threads}: STOPPED after {wall / 60:.1f} min (not finished; "
                    f"exited {self.stop_s:.1f} s after SIGTERM, rc {self.proc.returncode}); "
                    f"last progress line: {self.progress}")
        if self.proc.returncode != 0:
            return f"threads {self.threads}: FAILED rc {self.proc.returncode}: {self.last_line()}"
        return f"threads {self.threads}: {wall / 60:.2f} min ({wall:.0f} s)"


def _wait(runs: list[Run], deadline: float) -> dict[int, float]:
    walls: dict[int, float] = {}
    while len(walls) < len(runs):
        for r in runs:
            if r.threads in walls:
                continue
            if r.proc.poll() is not None:
                walls[r.threads] = r.elapsed()
            elif time.time() > deadline:
                r.stop()
                walls[r.threads] = r.elapsed() - r.stop_s
        time.sleep(1)
    return walls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="what `make reproduce` runs")
    ap.add_argument("--concurrent", action="store_true", help="both thread counts at once")
    ap.add_argument("--models", default=None, help="default: reproduce's own (all models)")
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--max-s", type=float, default=3600, help="a run is stopped after this")
    args = ap.parse_args()
    stop_at = time.time() + args.max_s * (1 if args.concurrent else 2 * args.repeats) + 120
    hogs = [mp.Process(target=_hog, args=(stop_at,), daemon=True) for _ in range(args.hogs)]
    for h in hogs:
        h.start()
    what = "make reproduce (full)" if args.full else "reproduce --quick --seeds 1 --no-hybrid"
    print(f"{what}, models {args.models or 'default'}, {args.hogs} hog processes, "
          f"{'concurrent' if args.concurrent else 'sequential'}, cores {os.cpu_count()}",
          flush=True)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(args.repeats):
                if args.concurrent:
                    runs = [Run(args, t, tmp) for t in (0, 1)]
                    walls = _wait(runs, time.time() + args.max_s)
                    for r in runs:
                        print(r.result(walls[r.threads]), flush=True)
                else:
                    for t in (0, 1):
                        r = Run(args, t, tmp)
                        walls = _wait([r], time.time() + args.max_s)
                        print(r.result(walls[t]), flush=True)
                print(f"load average {os.getloadavg()[0]:.1f}", flush=True)
    finally:
        for h in hogs:
            h.terminate()


if __name__ == "__main__":
    main()
