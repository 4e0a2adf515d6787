"""Wall time of a reproduce-equivalent run with 2 intra-op threads (torch's default on a 2-core
machine) and with 1 (torchrc's default), while a CPU hog keeps every core busy.

    python scripts/bench_threads.py [--models rnn,mlp] [--hogs 2] [--repeats 1]

Each measurement is a fresh ``torchrc reproduce --quick --seeds 1 --no-hybrid`` process (the
training and sweeps of the models, figures, report) into a temporary folder, threads set by
``TORCHRC_THREADS``; the order alternates 2, 1, 2, 1, ... The hogs are busy-loop processes that end
with the script. Prints one line per run and the ratio of the means (same machine, same run).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time


def _hog(stop_at: float) -> None:
    x = 0
    while time.time() < stop_at:          # bounded: ends by itself
        x += 1


def run(models: str, threads: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "TORCHRC_THREADS": str(threads)}
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "torchrc.cli", "reproduce", "--quick", "--seeds", "1",
                        "--models", models, "--no-hybrid", "--no-progress", "--out",
                        os.path.join(tmp, "out")], env=env, check=True, capture_output=True)
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="rnn,mlp")
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--max-s", type=float, default=3600, help="the hogs stop after this")
    args = ap.parse_args()
    stop_at = time.time() + args.max_s
    hogs = [mp.Process(target=_hog, args=(stop_at,), daemon=True) for _ in range(args.hogs)]
    for h in hogs:
        h.start()
    times = {2: [], 1: []}
    try:
        for _ in range(args.repeats):
            for threads in (2, 1):
                t = run(args.models, threads)
                times[threads].append(t)
                print(f"threads {threads}: {t:.1f} s  (reproduce --quick --seeds 1 --models "
                      f"{args.models} --no-hybrid, {args.hogs} hog processes)", flush=True)
    finally:
        for h in hogs:
            h.terminate()
    m2, m1 = (sum(v) / len(v) for v in (times[2], times[1]))
    print(f"mean: 2 threads {m2:.1f} s, 1 thread {m1:.1f} s, ratio {m2 / m1:.2f}; "
          f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
