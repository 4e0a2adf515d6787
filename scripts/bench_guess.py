"""Time the cold reservoir guess (settle + query) of ``HybridIK(reservoir)`` and what fewer
settling steps do to the refinement, on a trained reservoir model (batch 1, 1 thread).

Per query, interleaved rounds, min and median (a shared machine inflates absolute times:
compare the ratios of one run):

* the guess through torch (``model.predict_u``: the route before the native guess),
* the old route's kernel alone (``Plan.cycle`` of the S + 1 steps, no learning),
* the native guess ``ReservoirGuess`` (``Reservoir.settle_query``) with the model's
  ``settle_steps`` and with fewer,
* ``HybridIK(None).solve`` and ``HybridIK(model).solve`` with each of those guesses: time, mean
  refinement steps, success to ``--tol``.

Queries: the training pattern of the robot's workspace, the first training offset.

    python scripts/bench_guess.py [--robot asimo] [--model runs/bench_peers/asimo-reservoir.ckpt]
        [--queries 50] [--rounds 5] [--settle 0,5,10,20]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings

import numpy as np
import torch

import torchrc
import torchrc.hybrid.guess as guess_module
from torchrc.data.workspace import placement
from torchrc.hybrid.reservoir_guess import ReservoirGuess


def timed(fn, X, d) -> float:
    t0 = time.perf_counter()
    for x in X:
        fn(x, d)
    return (time.perf_counter() - t0) / len(X)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="asimo")
    ap.add_argument("--model", default=None, help="a trained reservoir checkpoint (default: "
                    "runs/bench_peers/<robot>-reservoir.ckpt, written by scripts/bench_peers.py)")
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--settle", default="0,5,10,20", help="fewer settling steps to try")
    ap.add_argument("--tol", type=float, default=1e-4)
    a = ap.parse_args()
    torch.set_num_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rb = torchrc.load_robot(a.robot)
        model = torchrc.load_model(a.model or f"runs/bench_peers/{a.robot}-reservoir.ckpt").eval()
    res = model.reservoir
    S = res.settle_steps
    ws = placement(rb)
    d = np.asarray(ws.train_offsets[next(iter(ws.train_offsets))], dtype=np.float64)
    pattern = ws.training_pattern().double().numpy()
    X = pattern[:: max(1, len(pattern) // a.queries)][: a.queries]
    dt = torch.as_tensor(d)

    def torch_guess(x, d_):
        u = torch.cat([torch.as_tensor(d_).reshape(6), torch.as_tensor(x).reshape(6)])[None]
        with torch.no_grad():
            return model.predict_u(u.to(model.dtype))[0]

    plan = res.fused_plan()
    K, O, M = plan.K, plan.O, plan.M
    x_out, x_res, y_res = (torch.zeros(K, n, dtype=res.dtype) for n in (O, M, M))
    unused = torch.zeros(K, 6, dtype=torch.float64)
    outs = torch.empty(S + 1, K, 1, O, dtype=res.dtype)

    def old_kernel(x, d_):  # the S + 1 steps of the old route in its kernel (Plan.cycle)
        u = res.encode(torch.from_numpy(np.concatenate([d_.ravel(), x.ravel()])).to(res.dtype))
        plan.cycle(u.expand(S + 1, -1).contiguous(), None, x_out, x_res, y_res, x_out, unused,
                   None, None, unused, (1.0, 1.0, 1.0), False, 1, outs)

    settles = [S] + [int(s) for s in a.settle.split(",") if s and int(s) != S]
    pieces = {"guess through torch (predict_u)": torch_guess,
              f"old route's kernel alone (Plan.cycle, {S + 1} steps)": old_kernel}
    for s in settles:
        pieces[f"native guess, settle {s}"] = ReservoirGuess(model, s)
    solvers = {"HybridIK(None).solve": torchrc.HybridIK(None, rb)}
    real = guess_module.native_guess
    for s in settles:  # each HybridIK made and warmed with its guess (cached per solver)
        h = torchrc.HybridIK(model, rb)
        guess_module.native_guess = lambda m, s=s: ReservoirGuess(m, s)
        h.solve(torch.as_tensor(X[0]), dt)
        solvers[f"HybridIK(reservoir).solve, settle {s}"] = h
    guess_module.native_guess = real
    solve_fns = {k: (lambda x, d_, h=h: h.solve(torch.as_tensor(x), dt)) for k, h in solvers.items()}
    everything = {**pieces, **solve_fns}
    load0 = os.getloadavg()
    times = {k: [] for k in everything}
    for fn in everything.values():
        timed(fn, X, d)  # warm up
    for _ in range(a.rounds):
        for k, fn in everything.items():
            times[k].append(timed(fn, X, d))
    quality = {}
    for k, h in solvers.items():
        steps, ok = [], 0
        for x in X:
            h.solve(torch.as_tensor(x), dt)
            steps.append(int(h.last_steps))
            ok += bool(h.last_residual.max() <= a.tol)
        quality[k] = (statistics.mean(steps), ok / len(X))
    ref = torch.stack([torch_guess(x, d) for x in X]).double().numpy()
    nat = np.stack([pieces[f"native guess, settle {S}"](x, d) for x in X])
    print(f"robot {a.robot}, {len(X)} queries, model dtype {res.dtype}, settle_steps {S}, "
          f"load average {load0} -> {os.getloadavg()}")
    print(f"native guess vs torch predict_u: max |diff| {np.abs(nat - ref).max():.2e} rad")
    anchor = min(times["guess through torch (predict_u)"])
    print("| per query | min µs | median µs | vs torch guess (min) | mean refinement steps | "
          f"success to {a.tol * 1e3:g} mm |")
    print("|---|---:|---:|---:|---:|---:|")
    for k, v in times.items():
        q = quality.get(k)
        extra = f"{q[0]:.2f} | {100 * q[1]:.0f} %" if q else " | "
        print(f"| {k} | {min(v) * 1e6:.1f} | {statistics.median(v) * 1e6:.1f} | "
              f"{anchor / min(v):.2f}× | {extra} |")


if __name__ == "__main__":
    main()
