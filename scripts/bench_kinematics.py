"""Benchmark: tool tips + Jacobian per query, torchrc (pk's tree, fast evaluation) vs pinocchio.

    python scripts/bench_kinematics.py [--repeats 5]

Both compute, for each query, both tool-tip positions (eq. 1) and the 6x15 positional Jacobian of
the same URDF. pinocchio is the anchor (C++, one query at a time; a batch is a Python loop over
queries). Prints per-query microseconds, the ratio torchrc / pinocchio (measured in the same run),
the torch route of the tree at the same batch (``robot.tree.tips_and_jacobian``; small batches
take the native route in ``robot.tool_tips_and_jacobian``, one numba call,
``torchrc.robot.native``), the native tree on numpy arrays without the tensor wrapping
(batch <= 8), and the largest difference from
pinocchio with pytorch-kinematics' float32-parsed origins (the default) and with
``exact_origins=True`` (float64 from the URDF text).
"""

from __future__ import annotations

import argparse
import platform

import numpy as np
import pinocchio as pin
import torch

import torchrc
from torchrc.eval import timing


def best_time(fn, repeats, min_time=0.02):
    """Best over ``repeats`` rounds of the mean time of one call (each round >= min_time s)."""
    return timing.best_time(fn, repeats, min_time=min_time).best


def pinocchio_query(model, data, fids, idx, q, d):
    pin.framesForwardKinematics(model, data, q[idx])
    pin.computeJointJacobians(model, data)
    tips, J = np.zeros((2, 3)), np.zeros((6, q.shape[0]))
    for h, fid in enumerate(fids):
        M = data.oMf[fid]
        r = M.rotation @ d[h]
        tips[h] = M.translation + r
        Jf = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        # point r away from the frame origin: v = v_o + w x r = v_o - [r]x w
        rx = pin.skew(r)
        J[3 * h:3 * h + 3][:, np.argsort(idx)] = Jf[:3] - rx @ Jf[3:]
    return tips, J


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    robot = torchrc.load_robot("asimo")
    exact = torchrc.load_robot("asimo", exact_origins=True)
    model = pin.buildModelFromUrdf(str(robot.path))
    data = model.createData()
    idx = np.array([robot.joint_names.index(model.names[j]) for j in range(1, model.njoints)])
    fids = [model.getFrameId(t) for t in robot.tip_links]
    gen = torch.Generator().manual_seed(0)
    rows = []
    for batch in (1, 1024):
        q = robot.lower + torch.rand(batch, 15, generator=gen, dtype=torch.float64) * (robot.upper - robot.lower)
        d = (torch.rand(batch, 2, 3, generator=gen, dtype=torch.float64) - 0.5) * 0.3
        qn, dn = q.numpy(), d.numpy()
        # agreement with pinocchio on (up to) 64 queries, both routes of both robots
        errs = []
        for r in (robot, exact):
            e_t, J_t = r.tool_tips_and_jacobian(q[:64], d[:64])
            e_b, J_b, _ = r.tree.tips_and_jacobian(q[:64], d[:64])
            err = 0.0
            for k in range(min(batch, 64)):
                e_p, J_p = pinocchio_query(model, data, fids, idx, qn[k], dn[k])
                for e_x, J_x in ((e_t, J_t), (e_b, J_b)):
                    err = max(err, np.abs(e_x[k].numpy() - e_p).max(), np.abs(J_x[k].numpy() - J_p).max())
            errs.append(err)
        with torch.no_grad():
            t_ours = best_time(lambda: robot.tool_tips_and_jacobian(q, d), args.repeats)
            t_torch = best_time(lambda: robot.tree.tips_and_jacobian(q, d), args.repeats)
            t_np = best_time(lambda: robot.tree.numpy_tips_and_jacobian(qn, dn),
                             args.repeats) if batch <= 8 else float("nan")
        t_pin = best_time(lambda: [pinocchio_query(model, data, fids, idx, qn[k], dn[k])
                                   for k in range(batch)], args.repeats)
        rows.append((batch, t_ours / batch * 1e6, t_pin / batch * 1e6, t_torch / batch * 1e6,
                     t_np / batch * 1e6, *errs))
    print(f"tool tips + Jacobian per query ({platform.processor() or platform.machine()}, "
          f"{args.threads} thread, float64, best of {args.repeats})")
    print("| batch | torchrc µs/query | pinocchio µs/query | ratio torchrc/pinocchio "
          "| torch route µs/query | native tree, numpy in/out µs/query | max abs diff (pk origins) "
          "| max abs diff (exact origins) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for b, ours, ref, tor, npy, err, err_x in rows:
        print(f"| {b} | {ours:.1f} | {ref:.1f} | {ours / ref:.2f} | {tor:.1f} | {npy:.1f} "
              f"| {err:.1e} | {err_x:.1e} |")


if __name__ == "__main__":
    main()
