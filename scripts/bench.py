"""Issue 7 summary benchmark: training and inference speed of the reservoir, each with its anchor.

Prints one markdown table: measure, ours, the anchor measured in the same run, the ratio
(the speed-up of ours over the anchor, > 1 means ours is faster) and the target. The anchors:

* training: the per-step PyTorch loop (``Reservoir.paper(native=False)``: the implementation before
  issue 7, one dense ``bmm`` over ``[W_in | W_net]`` per step and the optimizers' ``step()``);
  long runs of it are extrapolated from one epoch (marked "extrap.");
* control queries: the project's ``WholeBodyController.solve`` to 1 mm (cold start from the
  default posture, and warm-started from the previous query's solution), and pytorch-kinematics'
  ``PseudoInverseIK`` on the serial chain to ``r_wrist_point`` (position-only targets: the FK of
  the ground-truth posture, so reachable), with and without joint limits; accuracy beside time;
* batched inference: the PyTorch path of the same trained network.

Training data: ``torchrc.data.training_set()`` (u (1024, 12), d (1024, 15)); a synthetic smooth
sequence of the same shape if it cannot be built. The trained network of the 1-seed row answers
the control queries; its accuracy is eq. (6) over the training pattern, tracked one step per
sample after settling (``Reservoir.predict``), averaged over the four offset segments.

    python scripts/bench.py                  # full: 100 epochs, 1 and 10 seeds (~3 min here)
    python scripts/bench.py --epochs 10      # shorter; the 100-epoch rows are then extrapolated

Where the time goes (float32, 1 thread, profiled with timers inside the kernel, this CPU): a
fused training step of one network takes ~8 us: the CSR product of the ~7.7k fixed weights into
the reservoir ~5.0 us (0.65 ns per nonzero: three loads per entry; scalar, because AVX-512
gathers are slower than scalar loads on this CPU), the BPDC row update (15 x 527, masked) ~1.3
us, the dense output rows ~0.7 us, sigmoid (libmvec exp) ~0.3 us, IP ~0.2 us, the rest ~0.5 us.
Per-network cost is flat in K, so batching seeds saves the Python overhead but the arithmetic
stays; two threads split the networks. A single ``step()`` query is ~20-30 us, of which the
kernel is ~7 us and the rest is Python: validation, two tensor allocations, the ctypes call.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_reservoir import measure, per_call, sequence  # noqa: E402

import torchrc  # noqa: E402
from torchrc.data.inputs import as_inputs  # noqa: E402
from torchrc.reservoir import native  # noqa: E402
from torchrc.reservoir.network import Reservoir  # noqa: E402
from torchrc.reservoir.online import train_online  # noqa: E402
from torchrc.robot.metrics import tool_tip_error  # noqa: E402

ROWS: list[tuple] = []


def row(measure_, ours, anchor_name, anchor, target="", ours_fmt="{:.1f}", ratio=None):
    """Record one table row; ratio = anchor / ours unless given."""
    if ratio is None:
        ratio = anchor / ours if anchor is not None and ours else None
    ROWS.append((measure_, ours_fmt.format(ours), anchor_name,
                 "" if anchor is None else ours_fmt.format(anchor),
                 "" if ratio is None else f"{ratio:.1f}x", target))  # fmt: skip
    print(f"  {measure_}: ours {ours_fmt.format(ours)}, {anchor_name} "
          f"{'' if anchor is None else ours_fmt.format(anchor)}", file=sys.stderr, flush=True)


def data():
    try:
        from torchrc.data import training_set

        ts = training_set()
        return ts.u.float(), ts.d.float(), ts.targets, ts.offsets, "torchrc.data.training_set()"
    except Exception as exc:  # noqa: BLE001 - the data layer is optional for timing
        u, d = sequence(1024)
        print(f"training_set() unavailable ({exc}); synthetic sequence", file=sys.stderr)
        return u.float(), d.float(), None, None, "synthetic sequence (T=1024)"


def train_seconds(K, u, d, epochs, use_native, threads=1):
    torch.set_num_threads(threads)
    res = Reservoir.paper(seeds=list(range(K)) if K > 1 else None, seed=0, native=use_native)
    t0 = time.perf_counter()
    train_online(res, u, d, epochs=epochs)
    dt = time.perf_counter() - t0
    torch.set_num_threads(1)
    return dt, res


def kernel_build_seconds() -> float:
    """One-time cost of the kernel's first call in this process (numba compiles it, or loads it
    from its cache)."""
    old = os.environ.get("TORCHRC_CACHE")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["TORCHRC_CACHE"] = tmp
        try:
            t0 = time.perf_counter()  # the numba kernel's first call (compile or cache load)
            Reservoir.paper(4, 3, 10, seed=0).step(torch.zeros(4))
            return time.perf_counter() - t0
        finally:
            if old is None:
                del os.environ["TORCHRC_CACHE"]
            else:
                os.environ["TORCHRC_CACHE"] = old


def segments_error(robot, res, targets, offsets) -> float:
    """Mean eq. (6) error (m) of ``predict`` over the constant-offset segments."""
    errs = []
    for a in range(0, targets.shape[0], 256):
        s = slice(a, a + 256)
        q = res.predict(targets[s], offsets[s])
        errs.append(float(tool_tip_error(robot, q.double(), targets[s], offsets[s])))
    return sum(errs) / len(errs)


def control_queries(res, robot, u, d, targets, offsets, n_iter: int, repeats: int):
    """Time of one step() query of the trained network and of the iterative alternatives."""
    import pytorch_kinematics as pk

    from torchrc.robot.control import WholeBodyController

    # ours: the network tracks the pattern one step per query (state settled as in predict)
    u_q = as_inputs(targets, offsets)
    res.reset_state(1, generator=torch.Generator().manual_seed(res.predict_seed))
    for _ in range(res.settle_steps):
        res.step(u_q[0])
    it = iter(range(10**9))
    t_ours = per_call(lambda: res.step(u_q[next(it) % u_q.shape[0]]), 2000, repeats)
    acc_ours = segments_error(robot, res, targets, offsets)

    picks = torch.linspace(0, targets.shape[0] - 1, n_iter).long()
    ctrl = WholeBodyController(robot)
    t0 = time.perf_counter()
    res_cold = [ctrl.solve(targets[i], offsets[i], tol=1e-3, full=True) for i in picks]
    t_cold = (time.perf_counter() - t0) / n_iter
    acc_cold = max(float(r.residual.max()) for r in res_cold)
    conv_cold = sum(bool(r.converged) for r in res_cold)
    q_prev = ctrl.solve(targets[picks[0] - 1 if picks[0] else 0], offsets[0], tol=1e-3)
    seq = torch.arange(n_iter) + int(picks[n_iter // 2])  # consecutive samples: tracking
    t0 = time.perf_counter()
    res_warm = []
    for i in seq:
        r = ctrl.solve(targets[i], offsets[i], q0=q_prev, tol=1e-3, full=True)
        q_prev = r.q
        res_warm.append(r)
    t_warm = (time.perf_counter() - t0) / n_iter
    acc_warm = max(float(r.residual.max()) for r in res_warm)

    chain = pk.build_serial_chain_from_urdf(Path(robot.path).read_text(), "r_wrist_point")
    chain = chain.to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    idx = [robot.joint_names.index(n) for n in names]
    goal = chain.forward_kinematics(d.double()[picks][:, idx]).get_matrix()[:, :3, 3]
    lim = torch.tensor(chain.get_joint_limits(), dtype=torch.float64)
    pk_rows = []
    for label, kw in (("no limits", {"enforce_joint_limits": False}),
                      ("clamped to limits", {"enforce_joint_limits": False,
                                             "clamp_to_limits": True})):  # fmt: skip
        ik = pk.PseudoInverseIK(
            chain, pos_tolerance=1e-3, rot_tolerance=1e3, orientation_weight=0.0,
            num_retries=1, retry_configs=torch.zeros(1, len(names), dtype=torch.float64),
            joint_limits=lim.T, max_iterations=100, **kw,
        )  # fmt: skip
        errs = []
        t0 = time.perf_counter()
        for j in range(n_iter):
            sol = ik.solve(pk.Transform3d(pos=goal[j : j + 1], dtype=torch.float64))
            q = sol.solutions[0, 0]
            p = chain.forward_kinematics(q.unsqueeze(0)).get_matrix()[0, :3, 3]
            errs.append(float((p - goal[j]).norm()))
        pk_rows.append((label, (time.perf_counter() - t0) / n_iter, max(errs)))
    return (t_ours, acc_ours, (t_cold, acc_cold, conv_cold), (t_warm, acc_warm), pk_rows)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--epochs", type=int, default=100, help="epochs actually trained")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--queries", type=int, default=10, help="queries per iterative solver")
    p.add_argument("--no-hybrid", action="store_true", help="skip the HybridIK rows")
    args = p.parse_args()
    torch.set_num_threads(1)
    E, PAPER = args.epochs, 100
    scale = PAPER / E
    u, d, targets, offsets, source = data()
    print(f"torch {torch.__version__}, 1 thread unless stated, float32, N = 515; data: {source}; "
          f"native kernel: {native.available()}", file=sys.stderr)  # fmt: skip

    # 1-2. online training step
    for K in (1, 16):
        _, t_nat = measure(K, 1024, args.repeats, torch.float32, True)
        _, t_pt = measure(K, 256, max(2, args.repeats // 2), torch.float32, False)
        row(f"online training step, K={K} (us per step per network)", t_nat / K,
            "per-step PyTorch loop", t_pt / K, "<= 20 at K=16" if K == 16 else "")  # fmt: skip

    # 3-5. paper training (100 epochs x 6 cycles x 1024 steps)
    t1, trained = train_seconds(1, u, d, E, True)
    t_pt1, _ = train_seconds(1, u, d, 1, False)
    ext = "" if E == PAPER else f" (from {E} epochs, extrap.)"
    row(f"paper training, 1 seed, 100 epochs (s){ext}", t1 * scale,
        "per-step PyTorch loop (1 epoch, extrap.)", t_pt1 * PAPER, "<= 60")  # fmt: skip
    tK, _ = train_seconds(args.seeds, u, d, E, True)
    row(f"paper training, {args.seeds} seeds batched (s){ext}", tK * scale,
        f"{args.seeds} x the 1-seed run", args.seeds * t1 * scale, "<= 120")  # fmt: skip
    row(f"paper training, {args.seeds} seeds batched vs old (s){ext}", tK * scale,
        f"{args.seeds} x per-step PyTorch loop (extrap.)", args.seeds * t_pt1 * PAPER, "")
    if (os.cpu_count() or 1) >= 2:
        tK2, _ = train_seconds(args.seeds, u, d, E, True, threads=2)
        row(f"paper training, {args.seeds} seeds batched, 2 threads (s){ext}", tK2 * scale,
            "same, 1 thread", tK * scale, "<= 120")  # fmt: skip

    # 6-8. control queries
    if targets is not None:
        robot = torchrc.load_robot("asimo")
        t_q, acc, cold, warm, pk_rows = control_queries(
            trained, robot, u, d, targets, offsets, args.queries, args.repeats
        )
        us = t_q * 1e6
        row(f"control query, 1 step, batch 1 (us; ours: eq. 6 error {acc * 1e3:.1f} mm)",
            us, f"WholeBodyController.solve to 1 mm, cold (max residual {cold[1] * 1e3:.2g} mm, "
            f"{cold[2]}/{args.queries} converged)", cold[0] * 1e6, "<= 50 us, >= 20x")
        row("control query (us)", us, f"WholeBodyController.solve to 1 mm, warm start "
            f"(max residual {warm[1] * 1e3:.2g} mm)", warm[0] * 1e6, ">= 20x")  # fmt: skip
        for label, t_pk, err in pk_rows:
            row("control query (us)", us, f"pk.PseudoInverseIK r_wrist_point chain, {label} "
                f"(max error {err * 1e3:.2g} mm)", t_pk * 1e6, ">= 20x")  # fmt: skip

    # 9. batched inference
    slow = Reservoir.paper(seed=0, native=False)
    slow.load_state_dict(trained.state_dict())
    for B in (1, 64, 4096):
        qps = {}
        for name, res in (("ours", trained), ("torch", slow)):
            res.reset_state(B)
            ub = u[torch.arange(B) % u.shape[0]]
            qps[name] = B / per_call(lambda: res.step(ub), max(3, 2000 // B), args.repeats)
        row(f"batched inference, B={B} (queries/s)", qps["ours"], "PyTorch path, same network",
            qps["torch"], "", ours_fmt="{:,.0f}", ratio=qps["ours"] / qps["torch"])  # fmt: skip

    row("kernel build, one time, cached (s)", kernel_build_seconds(), "", None, "",
        ours_fmt="{:.2f}")  # fmt: skip

    if not args.no_hybrid:  # issue 12: the hybrid solver against the controller (bench_hybrid.py)
        from bench_hybrid import measure as measure_hybrid

        measure_hybrid(row=row)

    print("| measure | ours | anchor (same run) | anchor | speed-up of ours | target |")
    print("|---|---:|---|---:|---:|---|")
    for r in ROWS:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
