"""Benchmark the ground-truth generation (issue 3): the training set, the controller's parts, solve.

    .venv/bin/python scripts/bench_data.py [--repeat 3] [--threads 1]

Prints one table (median and best of ``--repeat`` runs, seconds unless noted). The training set
is generated with the cache disabled: 4 offsets x (256 settling + 256 recorded samples) x
``substeps`` substeps, the offsets batched.
"""

from __future__ import annotations

import argparse
import statistics

import torch

from torchrc.eval.timing import best_time


def timed(fn, repeat: int):
    """(last value, cold wall time of each of ``repeat`` calls): the first call counts."""
    t = best_time(fn, repeat, warmup=False)
    return t.out, t.times


def per_call(fn, n: int) -> float:
    """Mean time (s) of one of ``n`` calls of ``fn``, after the Timer's warm-up calls."""
    return best_time(fn, 1, number=n).best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)

    import torchrc
    import torchrc.data as D
    from torchrc.robot.control import WholeBodyController

    rows = []
    robot = torchrc.load_robot("asimo")
    ctrl, t = timed(lambda: WholeBodyController(robot), 1)
    rows.append(("controller construction", t, ""))
    s = ctrl.settings

    ts, t = timed(lambda: D.training_set(controller=ctrl, cache=False), args.repeat)
    n_sub = 4 * 512 * s.substeps
    rows.append(("training set, 4 offsets batched (target <= 10 s)", t,
                 (f"{n_sub // 4} batched substeps; residual max {ts.residual.max():.2e} m, "
                  f"mean {ts.residual.mean():.2e} m")))

    P = D.training_pattern()
    seq = torch.cat([P, P])

    def one_by_one():
        for o in D.TRAIN_OFFSETS.values():
            ctrl.track(seq, o)

    _, t = timed(one_by_one, 1)
    rows.append(("training set, 4 offsets one after another", t, "for comparison"))

    q4 = ctrl.default_posture.expand(4, 15).clone()
    d4 = torch.stack(list(D.TRAIN_OFFSETS.values()))
    x4 = robot.tool_tips(q4, d4) + 0.01
    n = 300
    rows.append(("  FK + Jacobian, robot.tree (B=4)",
                 [per_call(lambda: robot.tree.tips_and_jacobian(q4, d4), n)], "per call"))
    rows.append(("  FK + Jacobian, ToolKinematics (B=4)",
                 [per_call(lambda: robot.tool_tips_and_jacobian(q4, d4), n)], "per call"))
    rows.append(("  one control substep (B=4)",
                 [per_call(lambda: ctrl.step(q4, x4, d4), n)], "per call"))

    targets = P.expand(4, 256, 2, 3)
    res, t = timed(lambda: ctrl.solve(targets, d4[:, None], full=True), args.repeat)
    rows.append(("solve, 1024 static targets batched", t,
                 (f"{res.iterations} iterations, converged {int(res.converged.sum())}/1024, "
                  f"residual max {res.residual.max():.1e} m")))
    tgt = P[37]
    res1 = ctrl.solve(tgt, d4[1], full=True)
    rows.append(("solve, one target", [per_call(lambda: ctrl.solve(tgt, d4[1]), 20)],
                 f"{res1.iterations} iterations"))

    C = D.circle(0.2)
    x_test = D.TEST_OFFSETS["x-test"]
    (_, rc), t = timed(lambda: ctrl.track(torch.cat([C, C]), x_test, return_residual=True), 1)
    rc = rc[256:]
    rows.append(("circle r = 20 cm, x-test offset (settle + record)", t,
                 f"residual max {rc.max():.2e} m, mean {rc.mean():.2e} m"))

    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); controller: "
          f"{s.substeps} substeps at {s.rate_hz} Hz")
    def fmt(v: float) -> str:
        return f"{v * 1e3:.3f} ms" if v < 0.1 else f"{v:.2f} s"

    print(f"{'what':52s} {'median':>10s} {'best':>10s}  notes")
    for name, times, note in rows:
        print(f"{name:52s} {fmt(statistics.median(times)):>10s} {fmt(min(times)):>10s}  {note}")


if __name__ == "__main__":
    main()
