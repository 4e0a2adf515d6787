"""The tail of single per-sample online steps: ``net.step(u, target=d, learn=(bpdc, ip))``.

A control loop that learns online calls the step once per sample and waits for each call, so
the rare slow call matters as much as the mean. This times every call on its own (wall clock,
``time.perf_counter_ns``, and the thread's CPU time, ``time.thread_time_ns``, which leaves out
the time other processes held the core) and prints mean, median, the 99th and 99.9th
percentiles and the maximum, in us. The network is the paper's (``Reservoir.paper(12, 15, 500)``,
float32, 1 thread), with ``BPDC`` + ``IntrinsicPlasticity``; the caller keeps the last output
(``out = net.step(...)``), as a loop does. The cyclic garbage collector stays on (a loop
has it on).

    python scripts/bench_learn_tail.py                  # 4 rounds x 700 calls
    python scripts/bench_learn_tail.py --calls 2000 --rounds 2 --json tail.json

Shared machines: record ``uptime``'s load average next to the numbers (printed at the end);
compare two checkouts only by running them alternately.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

import torchrc


def single_calls(calls: int, warm: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall and CPU time (ns) of ``calls`` single ``learn=`` steps after ``warm`` untimed
    ones."""
    net = torchrc.Reservoir.paper(12, 15, 500, seed=0)
    g = torch.Generator().manual_seed(0)
    n = calls + warm
    uu = list(torch.rand(n, 12, dtype=net.dtype, generator=g) * 0.1)
    dd = list(torch.rand(n, 15, dtype=net.dtype, generator=g) * 0.1)
    learn = (torchrc.BPDC(net, lr=0.01, eps=0.002), torchrc.IntrinsicPlasticity(net, lr=1e-4))
    net.reset_state()
    wall, cpu = np.empty(calls, dtype=np.int64), np.empty(calls, dtype=np.int64)
    pc, tt, step = time.perf_counter_ns, time.thread_time_ns, net.step
    out = None
    for t in range(warm):
        out = step(uu[t], target=dd[t], learn=learn)
    for k in range(calls):
        u, d = uu[warm + k], dd[warm + k]
        c0, w0 = tt(), pc()
        out = step(u, target=d, learn=learn)
        w1, c1 = pc(), tt()
        wall[k], cpu[k] = w1 - w0, c1 - c0
    del out
    return wall, cpu


def summary(ns: np.ndarray) -> dict[str, float]:
    """Mean, median, p99, p99.9 and max of ``ns`` in us."""
    us = ns / 1e3
    return {"mean": float(us.mean()), "median": float(np.median(us)),
            "p99": float(np.percentile(us, 99)), "p99.9": float(np.percentile(us, 99.9)),
            "max": float(us.max())}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--calls", type=int, default=700, help="timed calls per round")
    p.add_argument("--rounds", type=int, default=4, help="rounds (each a fresh network)")
    p.add_argument("--warm", type=int, default=300, help="untimed calls first in each round")
    p.add_argument("--json", default=None, help="write the summary as JSON here")
    args = p.parse_args()
    torch.set_num_threads(1)
    load0 = os.getloadavg()
    walls, cpus = [], []
    for _ in range(args.rounds):
        w, c = single_calls(args.calls, args.warm)
        walls.append(w)
        cpus.append(c)
    load1 = os.getloadavg()
    res = {"calls": args.calls * args.rounds, "torchrc": torchrc.__file__,
           "wall_us": summary(np.concatenate(walls)), "cpu_us": summary(np.concatenate(cpus)),
           "load_before": load0, "load_after": load1}  # fmt: skip
    print(f"net.step(u, target=d, learn=(bpdc, ip)), paper net N = 500 float32, "
          f"{res['calls']} single calls ({torchrc.__file__})")
    print(f"{'us':>6} {'mean':>8} {'median':>8} {'p99':>8} {'p99.9':>8} {'max':>8}")
    for k in ("wall_us", "cpu_us"):
        s = res[k]
        print(f"{k[:-3]:>6} " + " ".join(f"{s[q]:8.1f}" for q in ("mean", "median", "p99",
                                                                   "p99.9", "max")))  # fmt: skip
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
