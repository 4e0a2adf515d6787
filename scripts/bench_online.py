"""Time the paper reservoir's online learning per sample (N = 500, 1 thread): the public
per-sample path ``net.step(u, target=d); bpdc.step(); ip.step()``, the same in one call
``net.step(u, target=d, learn=(bpdc, ip))`` and the fused BPDC+IP epoch
(:func:`torchrc.reservoir.online.run_epoch`), per network step. Min and median of interleaved
rounds; prints the load average (a shared machine inflates absolute times: compare ratios of one
run, or runs of two checkouts started back to back).

    python scripts/bench_online.py [--dtype float64] [--rounds 7] [--steps 400]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from torchrc.optim import BPDC, IntrinsicPlasticity
from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.online import make_learners, run_epoch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--steps", type=int, default=400, help="per-sample steps per round")
    ap.add_argument("--samples", type=int, default=200, help="training samples T of an epoch")
    args = ap.parse_args()
    torch.set_num_threads(1)
    dt = getattr(torch, args.dtype)
    g = torch.Generator().manual_seed(0)
    n = max(args.steps, args.samples)
    U = torch.rand(n, 12, dtype=dt, generator=g) * 0.5
    D = torch.rand(n, 15, dtype=dt, generator=g) * 0.5
    # the per-sample paths get their samples as separate (R,) / (O,) tensors, as a control loop
    # receives them (indexing U[t] would add a tensor op per sample to the timing)
    us, ds = list(U.unbind(0)), list(D.unbind(0))

    net = Reservoir.paper(12, 15, 500, seed=0, dtype=dt)
    bpdc, ip = BPDC(net, lr=0.01), IntrinsicPlasticity(net, lr=1e-4)
    net.reset_state()

    def per_sample(steps: int) -> float:
        t0 = time.perf_counter()
        for t in range(steps):
            net.step(us[t], target=ds[t])
            bpdc.step()
            ip.step()
        return (time.perf_counter() - t0) / steps

    lnet = Reservoir.paper(12, 15, 500, seed=0, dtype=dt)
    lb, li = BPDC(lnet, lr=0.01), IntrinsicPlasticity(lnet, lr=1e-4)
    lnet.reset_state()
    learners = (lb, li)

    def one_call(steps: int) -> float:
        t0 = time.perf_counter()
        for t in range(steps):
            lnet.step(us[t], target=ds[t], learn=learners)
        return (time.perf_counter() - t0) / steps

    T = args.samples
    fnet = Reservoir.paper(12, 15, 500, seed=0, dtype=dt)
    fb, fi, sched = make_learners(fnet, (args.rounds + 2) * 5 * T)

    def fused() -> float:  # 1 washout + 5 learning cycles of T steps
        t0 = time.perf_counter()
        run_epoch(fnet, U[:T], D[:T], fb, fi, sched)
        return (time.perf_counter() - t0) / (6 * T)

    per_sample(50)
    one_call(50)
    fused()
    a, c, b = [], [], []
    for _ in range(args.rounds):
        a.append(per_sample(args.steps))
        c.append(one_call(args.steps))
        b.append(fused())
    us = 1e6
    print(f"dtype {args.dtype}, load average {os.getloadavg()}")
    print(f"public per-sample step + BPDC.step + IP.step: min {min(a) * us:.1f} us, "
          f"median {statistics.median(a) * us:.1f} us")
    print(f"one call net.step(u, target=d, learn=(bpdc, ip)): min {min(c) * us:.1f} us, "
          f"median {statistics.median(c) * us:.1f} us")
    print(f"fused BPDC+IP epoch, per step:              min {min(b) * us:.2f} us, "
          f"median {statistics.median(b) * us:.2f} us")
    print(f"ratio per-sample / fused (min): {min(a) / min(b):.2f}, one call / fused (min): "
          f"{min(c) / min(b):.2f}")


if __name__ == "__main__":
    main()
