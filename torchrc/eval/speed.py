"""HybridIK's speed at batch 1 and batched, against the controller, as table rows.

``hybrid_speed`` measures (float64 robot, 1 thread, best of several repeats, every anchor in
the same run):

* tracking at batch 1, per sample: one network step + refinement to <= 1 mm (the control-loop
  path: ``ReservoirAdapter`` with learning off), against ``WholeBodyController.track`` (10
  substeps per sample) on the same trajectory — torch route and fast route — and
  ``HybridIK(None)`` warm-started from the previous sample;
* a single cold ``solve`` (the network's reset + 30 settling steps + refinement to <= 1 mm),
  against ``WholeBodyController.solve(tol=1 mm)`` from the default posture, both routes, with the
  accuracy of each;
* batched: a 1024-sample trajectory in one ``track`` against ``WholeBodyController.solve`` on the
  1024 targets as a batch.

Each row is ``(measure, ours µs, anchor name, anchor µs, target)``. Used by
``scripts/bench_hybrid.py`` (and so ``scripts/bench.py``) and by the report. Timings depend on the
machine and its load; read the ratios.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import torch

from torchrc.data import LEFT_CENTER, RIGHT_CENTER, TRAIN_OFFSETS, circle, training_pattern
from torchrc.eval.timing import best_time
from torchrc.hybrid import HybridIK, ReservoirAdapter
from torchrc.robot import WholeBodyController

if TYPE_CHECKING:
    from torchrc.models.protocol import IKModel
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["TOL", "hybrid_speed"]

TOL = 1e-3


def hybrid_speed(model: IKModel, robot: ToolKinematics,
                 row: Callable[..., Any] | None = None) -> list[tuple]:
    """The rows of the module docstring, measured with one intra-op thread.

    Parameters
    ----------
    model : IKModel
        A reservoir model (an IK model with ``.reservoir``).
    robot : ToolKinematics
        Its robot.
    row : callable, optional
        Called as ``row(*r)`` per row as it is measured (the rows are then not collected).

    Returns
    -------
    list of tuple
        The rows (empty when ``row`` is given).
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _measure(model, robot, row)
    finally:
        torch.set_num_threads(threads)


def _measure(model, robot, row):
    ctrl = WholeBodyController(robot)                          # reference (torch) route
    fast = WholeBodyController(robot, backend="numpy")
    rows = []
    add = row or (lambda *a, **k: rows.append(a))
    x = circle(0.12, RIGHT_CENTER, 100, left=LEFT_CENTER).double()
    o = TRAIN_OFFSETS["x-off"].double()
    T = x.shape[0]

    # --- tracking, batch 1 per sample
    hy = HybridIK(model, robot, steps=5, tol=TOL)

    def stream():
        learner = ReservoirAdapter(model, bpdc_lr=None, ip_lr=None)
        learner.record = False
        q = hy.track(x, o, adapt=True, learner=learner)
        return q, hy.last_residual.max().item(), hy.last_steps.float().mean().item()

    t_h, _, (_, res_h, steps_h) = best_time(stream, repeats=9)
    t_c, _, _ = best_time(lambda: ctrl.track(x, o), repeats=2)
    t_f, _, _ = best_time(lambda: fast.track(x, o), repeats=3)
    blind = HybridIK(None, robot, steps=5, tol=TOL)
    t_n, _, _ = best_time(lambda: blind.track(x, o))
    label = (f"hybrid tracking, batch 1 (us per sample; max residual {res_h * 1e3:.2f} mm, "
             f"{steps_h:.2f} steps/sample)")
    add(label, 1e6 * t_h / T, "WholeBodyController.track (10 substeps), torch route",
        1e6 * t_c / T, "<= 250 us")
    add(label, 1e6 * t_h / T, "WholeBodyController.track (10 substeps), numpy route",
        1e6 * t_f / T, "")
    add(label, 1e6 * t_h / T, "HybridIK(None) warm start, same tol", 1e6 * t_n / T, "")

    # --- cold single solve
    P = training_pattern()[::16].double()

    def solves(fn):
        def run():
            res = []
            for t in range(P.shape[0]):
                res.append(fn(P[t]))
            return max(res)
        best, _, worst = best_time(run, repeats=5)
        return best / P.shape[0], worst

    def hybrid_one(p):
        hy.solve(p, o)
        return hy.last_residual.max().item()

    def ctrl_one(c):
        return lambda p: c.solve(p, o, tol=TOL, return_residual=True)[1].max().item()

    t_hs, r_hs = solves(hybrid_one)
    t_cs, r_cs = solves(ctrl_one(ctrl))
    t_fs, r_fs = solves(ctrl_one(fast))
    label = f"cold solve (us; max residual hybrid {r_hs * 1e3:.2f} mm)"
    add(label, 1e6 * t_hs, f"WholeBodyController.solve to 1 mm, cold, torch route "
        f"({r_cs * 1e3:.2f} mm)", 1e6 * t_cs, ">= 20x")
    add(label, 1e6 * t_hs, f"WholeBodyController.solve to 1 mm, cold, numpy route "
        f"({r_fs * 1e3:.2f} mm)", 1e6 * t_fs, "")

    # --- batched
    X = torch.cat([training_pattern()] * 4).double()
    t_hb, _, _ = best_time(lambda: hy.track(X, o), repeats=2)
    res_hb = hy.last_residual.max().item()
    t_cb, _, (_, r_cb) = best_time(lambda: ctrl.solve(X, o, tol=TOL, return_residual=True), repeats=1)
    add(f"batched, B = 1024 (us per query; max residual hybrid {res_hb * 1e3:.2f} mm, "
        f"controller {r_cb.max().item() * 1e3:.2f} mm)", 1e6 * t_hb / 1024,
        "WholeBodyController.solve, batch 1024", 1e6 * t_cb / 1024, "")
    return rows
