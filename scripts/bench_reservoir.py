"""Micro-benchmark of the reservoir hot path: microseconds per time step at Table I size (N = 515).

Rows: ``forward`` (``Reservoir.forward`` over a sequence, no learning) and ``train`` (one learning
cycle of ``torchrc.online.run_epoch``: step + BPDC + IP + two ExponentialLR steps per sample), for
K stacked networks. "us/net-step" divides by K. A full paper training is
``epochs * 6 * 1024`` steps (e.g. 100 epochs: ~600k steps).

    python scripts/bench_reservoir.py                 # K = 1 and 16, 1 thread, float32
    python scripts/bench_reservoir.py --k 1 4 16 --steps 2048 --threads 2 --device cuda
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from torchrc.online import make_learners, run_epoch
from torchrc.reservoir import Reservoir


def sequence(T: int, R: int = 12, O: int = 15):
    t = torch.arange(T, dtype=torch.float64) * 2 * math.pi / 256
    u = 0.3 * torch.stack([torch.sin((i % 4 + 1) * t + i) for i in range(R)], 1)
    d = 0.5 * torch.stack([torch.cos((i % 5 + 1) * t + 0.3 * i) for i in range(O)], 1)
    return u, d


def sync(device):
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize()


def best_of(fn, repeats: int, device) -> float:
    best = math.inf
    for _ in range(repeats):
        sync(device)
        t0 = time.perf_counter()
        fn()
        sync(device)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--k", type=int, nargs="+", default=[1, 16], help="numbers of stacked networks")
    p.add_argument("--steps", type=int, default=1024, help="time steps per measurement")
    p.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--reservoir", type=int, default=500)
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)
    u, d = sequence(args.steps)

    print(
        f"torch {torch.__version__}, device {args.device}, {args.threads} thread(s), {args.dtype}, "
        f"N = {15 + args.reservoir}, {args.steps} steps, best of {args.repeats}"
    )
    print()
    print("| K | forward us/step | train us/step | train us/net-step |")
    print("|---|---:|---:|---:|")
    for K in args.k:
        f, t = measure(K, args, dtype, u, d)
        print(f"| {K} | {f:.0f} | {t:.0f} | {t / K:.1f} |")


def measure(K: int, args, dtype, u, d) -> tuple[float, float]:
    """(forward, train) microseconds per time step for K stacked networks."""
    res = Reservoir(
        n_reservoir=args.reservoir, seeds=list(range(K)), dtype=dtype, device=args.device
    )
    u, d = u.to(res.device, dtype), d.to(res.device, dtype)
    bpdc, ip, scheds = make_learners(res, 10 * args.steps * args.repeats)

    def forward():
        res.reset_state(1)
        res(u)

    def train():
        run_epoch(res, u, d, bpdc, ip, scheds, learn_cycles=1, washout_cycles=0)

    forward()
    train()  # warm-up
    f = best_of(forward, args.repeats, args.device) / args.steps * 1e6
    t = best_of(train, args.repeats, args.device) / args.steps * 1e6
    return f, t


if __name__ == "__main__":
    main()
