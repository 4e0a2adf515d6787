"""Micro-benchmarks of the reservoir hot path at Table I size (N = 515): per-step times and layouts.

Tables (all measured in one run, best of ``--repeats``; 1 thread unless ``--threads``):

1. ``steps``: microseconds per time step for K stacked networks -- ``forward``
   (``Reservoir.forward``, no learning) and ``train`` (one learning cycle of
   ``torchrc.reservoir.online.run_epoch``: step + BPDC + IP + the lr schedules), for the compiled kernel
   (``native``) and the PyTorch path (``torch``, ``Reservoir.paper(native=False)``: the implementation
   before issue 7, one dense ``bmm`` over ``[W_in | W_net]`` and the optimizers' ``step()``).
2. ``layouts``: one forward step (eq. 2-4, batch 1) of K networks in each layout of the fixed
   rows -- dense ``bmm`` (the reference), ELL (padded gather: per row a fixed number of
   (index, weight) pairs; torch ``index_select`` + ``vecdot``), torch sparse CSR ``mv`` of the
   block-diagonal matrix (:func:`torchrc.reservoir.sparse.block_diagonal`), each with the dense output rows
   by ``bmm``; and the compiled kernel (dense output rows + CSR, :mod:`torchrc.reservoir.native`).
   ``--compile`` adds ``torch.compile`` of the ELL step (and reports its compile time).

    python scripts/bench_reservoir.py                      # K = 1 and 16, float32 and float64
    python scripts/bench_reservoir.py --k 1 4 16 --dtype float32 --compile

Measured on the 2-core shared CPU of this project (noisy: compare the columns of one run):
see ``scripts/bench.py`` for the summary table and the profile notes.
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from torchrc.eval.timing import best_time
from torchrc.reservoir import native
from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.online import make_learners, run_epoch
from torchrc.reservoir.sparse import block_diagonal, fixed_rows


def sequence(T: int, R: int = 12, O: int = 15):
    """A smooth synthetic training sequence u (T, R), d (T, O) (float64)."""
    t = torch.arange(T, dtype=torch.float64) * 2 * math.pi / 256
    u = 0.3 * torch.stack([torch.sin((i % 4 + 1) * t + i) for i in range(R)], 1)
    d = 0.5 * torch.stack([torch.cos((i % 5 + 1) * t + 0.3 * i) for i in range(O)], 1)
    return u, d


def best_of(fn, repeats: int, device="cpu") -> float:
    """Best wall time (s) of ``repeats`` calls of ``fn`` (the clock synchronises ``device``)."""
    return best_time(fn, repeats).best


def per_call(fn, n: int, repeats: int) -> float:
    """Best mean time (s) of one call of ``fn`` over ``repeats`` runs of ``n`` calls."""
    return best_time(fn, repeats, number=n).best


def measure(K: int, steps: int, repeats: int, dtype, use_native: bool, device="cpu",
            n_reservoir: int = 500) -> tuple[float, float]:  # fmt: skip
    """(forward, train) microseconds per time step for K stacked networks."""
    res = Reservoir.paper(n_reservoir=n_reservoir, seeds=list(range(K)), dtype=dtype, device=device,
                    native=use_native)  # fmt: skip
    u, d = sequence(steps)
    u, d = u.to(res.device, dtype), d.to(res.device, dtype)
    bpdc, ip, scheds = make_learners(res, 10 * steps * (repeats + 1))

    def forward():
        res.reset_state(1)
        res(u)

    def train():
        run_epoch(res, u, d, bpdc, ip, scheds, learn_cycles=1, washout_cycles=0)

    forward()
    train()  # warm-up
    f = best_of(forward, repeats, device) / steps * 1e6
    t = best_of(train, repeats, device) / steps * 1e6
    return f, t


def layouts(K: int, dtype, repeats: int, compile_ell: bool = False) -> dict[str, float]:
    """Microseconds for one forward step (batch 1) of K Table I networks, per layout."""
    res = Reservoir.paper(seeds=list(range(K)), dtype=dtype)
    O, R, M = res.n_outputs, res.n_inputs, res.n_reservoir
    P = R + O + M
    W, w_out, w_res = res.weight, res.w_out, res.w_res
    a, b = res.gain.unsqueeze(1), res.bias.unsqueeze(1)
    z = torch.rand(K, 1, P, dtype=dtype)
    # ELL: per row L (index, weight) pairs, padding points at a zero appended to z
    mask = w_res != 0
    L = int(mask.sum(-1).max())
    idx = torch.full((K, M, L), P, dtype=torch.long)
    val = torch.zeros(K, M, L, dtype=dtype)
    for k in range(K):
        for i in range(M):
            c = mask[k, i].nonzero().flatten()
            idx[k, i, : len(c)] = c
            val[k, i, : len(c)] = w_res[k, i, c]
    flat = (idx + torch.arange(K).view(K, 1, 1) * (P + 1)).flatten()
    csr = block_diagonal(fixed_rows(w_res))

    def finish(x_res):  # eq. (4)
        return torch.addcmul(b, a, x_res).sigmoid_()

    def dense():
        x = torch.bmm(z, W.transpose(1, 2))
        return x[..., :O], finish(x[..., O:])

    def ell_step(z, flat, val):
        zp = torch.cat((z, z.new_zeros(K, 1, 1)), -1).view(-1)
        x_res = torch.linalg.vecdot(zp[flat].view(K, M, L), val).unsqueeze(1)
        return torch.bmm(z, w_out.transpose(1, 2)), torch.sigmoid(b + a * x_res)

    def csr_step():
        x_res = torch.mv(csr, z.reshape(K * P)).view(K, 1, M)
        return torch.bmm(z, w_out.transpose(1, 2)), finish(x_res)

    out = {
        "dense bmm": per_call(dense, 300, repeats),
        "ELL (padded gather) + dense out": per_call(lambda: ell_step(z, flat, val), 300, repeats),
        "torch CSR mv + dense out": per_call(csr_step, 300, repeats),
    }
    if compile_ell:
        t0 = time.perf_counter()
        fn = torch.compile(ell_step, fullgraph=True, dynamic=False)
        fn(z, flat, val)
        out["ELL, torch.compile"] = per_call(lambda: fn(z, flat, val), 300, repeats)
        out["(torch.compile time, s)"] = (time.perf_counter() - t0) / 1e6
    plan = res.fused_plan()
    if plan is not None:
        res.reset_state(1)
        st = res.state
        u = torch.rand(1, R, dtype=dtype)
        out["native kernel (dense out + CSR)"] = per_call(
            lambda: plan.step(u, False, False, st.x_out, st.y_res), 300, repeats
        )
    return {k: v * 1e6 for k, v in out.items()}


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--k", type=int, nargs="+", default=[1, 16], help="numbers of stacked networks")
    p.add_argument("--steps", type=int, default=1024, help="time steps per measurement")
    p.add_argument("--repeats", type=int, default=5, help="best of this many runs")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--dtype", nargs="+", default=["float32", "float64"],
                   choices=["float32", "float64"])  # fmt: skip
    p.add_argument("--compile", action="store_true", help="add torch.compile to the layouts")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} thread(s), N = 515, best of {args.repeats}, "
          f"native kernel: {native.available()}")  # fmt: skip
    print()
    print("| dtype | K | forward us/step native | torch | train us/net-step native | torch "
          "| train speed-up |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in args.dtype:
        dtype = getattr(torch, name)
        for K in args.k:
            fn, tn = measure(K, args.steps, args.repeats, dtype, True)
            ft, tt = measure(K, min(args.steps, 256), max(2, args.repeats // 2), dtype, False)
            print(f"| {name} | {K} | {fn:.1f} | {ft:.1f} | {tn / K:.1f} | {tt / K:.1f} "
                  f"| {tt / tn:.0f}x |")  # fmt: skip
    print()
    print("One forward step (eq. 2-4, batch 1) of K networks, microseconds, by layout of the "
          "fixed rows:")
    print()
    rows = {}
    for name in args.dtype:
        for K in args.k:
            rows[(name, K)] = layouts(K, getattr(torch, name), args.repeats, args.compile)
    keys = list(next(iter(rows.values())))
    print("| layout | " + " | ".join(f"{n} K={K}" for n, K in rows) + " |")
    print("|---|" + "---:|" * len(rows))
    for key in keys:
        cells = [rows[c].get(key, math.nan) for c in rows]
        print(f"| {key} | " + " | ".join(f"{v:.1f}" for v in cells) + " |")


if __name__ == "__main__":
    main()
