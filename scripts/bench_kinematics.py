"""Benchmark: tool tips + Jacobian per query, torchrc (pytorch-kinematics) vs pinocchio.

    python scripts/bench_kinematics.py [--repeats 5]

Both compute, for each query, both tool-tip positions (eq. 1) and the 6x15 positional Jacobian of
the same URDF. pinocchio is the anchor (C++, one query at a time; a batch is a Python loop over
queries). Prints per-query microseconds and the ratio torchrc / pinocchio.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import pinocchio as pin
import torch

import torchrc


def best_time(fn, repeats):
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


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
        # agreement check on the first query
        e_t, J_t = robot.tool_tips_and_jacobian(q[:1], d[:1])
        e_p, J_p = pinocchio_query(model, data, fids, idx, qn[0], dn[0])
        err = max(np.abs(e_t[0].numpy() - e_p).max(), np.abs(J_t[0].numpy() - J_p).max())
        with torch.no_grad():
            t_ours = best_time(lambda: robot.tool_tips_and_jacobian(q, d), args.repeats)
        t_pin = best_time(lambda: [pinocchio_query(model, data, fids, idx, qn[k], dn[k])
                                   for k in range(batch)], args.repeats)
        rows.append((batch, t_ours / batch * 1e6, t_pin / batch * 1e6, err))
    print(f"tool tips + Jacobian per query ({platform.processor() or platform.machine()}, "
          f"{args.threads} thread, float64, best of {args.repeats})")
    print("| batch | torchrc µs/query | pinocchio µs/query | ratio torchrc/pinocchio | max abs diff |")
    print("|---:|---:|---:|---:|---:|")
    for b, ours, ref, err in rows:
        print(f"| {b} | {ours:.1f} | {ref:.1f} | {ours / ref:.2f} | {err:.1e} |")


if __name__ == "__main__":
    main()
