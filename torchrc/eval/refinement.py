"""What the learned guess buys: eq. (6) after 0, 1, 2, … feedback refinement steps, per sweep case.

For a model (or ``None``, the default posture / previous solution) and the sweep cases of
``torchrc.eval.sweeps``, ``refinement_rows`` runs ``torchrc.HybridIK`` once per case
and records the tool-tip error (mean and max over samples and both hands, metres) after each
number of refinement steps in ``STEP_COUNTS``. Refining k+1 steps equals refining k steps and one
more (a query within ``tol`` takes no step), so one pass per case gives every column.

Rows: ``model, seed, sweep, parameter, offset, steps, error, max_error``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import torch

from torchrc.hybrid import HybridIK

if TYPE_CHECKING:
    from torchrc.eval.sweeps import Case
    from torchrc.models.protocol import IKModel
    from torchrc.robot.control import WholeBodyController
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["STEP_COUNTS", "refinement_rows", "summarise_refinement"]

STEP_COUNTS = (0, 1, 2, 3, 5)


@torch.no_grad()
def refinement_rows(model: IKModel | None, robot: ToolKinematics, cases: Iterable[Case],
                    name: str, seed: int | None = None, *, steps: Iterable[int] = STEP_COUNTS,
                    tol: float = 1e-4, controller: WholeBodyController | None = None,
                    progress: Any = None) -> list[dict]:
    """Rows of eq. (6) mean/max after each step count in ``steps`` (module docstring).

    Parameters
    ----------
    model : IKModel or None
        The model giving the guess; ``None``: the default posture / previous solution
        (warm-started, each step count its own run).
    robot : ToolKinematics
        Its robot.
    cases : iterable of Case
        Sweep cases (``torchrc.eval.sweeps``).
    name : str
        The rows' ``model`` entry.
    seed : int, optional
        The rows' ``seed`` entry.
    steps : iterable of int, default STEP_COUNTS
        Refinement step counts (>= 0).
    tol : float, default 1e-4
        ``HybridIK``'s tolerance (m): a query within it takes no step.
    controller : WholeBodyController, optional
        The refining controller.
    progress : tqdm-like, optional
        ``progress.update(1)`` after each case.

    Returns
    -------
    list of dict
        ``model, seed, sweep, parameter, offset, steps, error, max_error`` (m).

    Raises
    ------
    ValueError
        A negative step count.
    """
    steps = sorted({int(k) for k in steps})
    if steps[0] < 0:
        raise ValueError(f"step counts must be >= 0, got {steps}")
    hybrid = HybridIK(model, robot, steps=0, tol=tol, controller=controller)
    rows = []
    for case in cases:
        x, d = hybrid.inputs(case.targets, case.offsets)
        if model is None:
            per_k = {}
            for k in steps:   # warm-started chain: each count is its own run
                hybrid.track(x, d, steps=k)
                per_k[k] = hybrid.last_residual
        else:
            q = hybrid.feed_forward(x, d)
            done, per_k = 0, {}
            res = hybrid.residual(q, x, d)
            for k in steps:
                if k > done:
                    q, res, _ = hybrid.refine(q, x, d, steps=k - done)
                    done = k
                per_k[k] = res
        for k in steps:
            r = per_k[k]
            rows.append({"model": name, "seed": seed, "sweep": case.sweep,
                         "parameter": case.parameter, "offset": case.offset, "steps": k,
                         "error": float(r.mean()), "max_error": float(r.max())})
        if progress is not None:
            progress.update(1)
    return rows


def summarise_refinement(rows: Iterable[dict], sweeps: Iterable[str] | None = None) -> dict:
    """Summarise ``refinement_rows`` over seeds and cases.

    Parameters
    ----------
    rows : iterable of dict
        Rows of ``refinement_rows``.
    sweeps : iterable of str, optional
        Keep only these sweeps (default all).

    Returns
    -------
    dict
        ``(model, sweep, steps) -> (mean of case means, max of case maxima)`` (m).
    """
    out: dict = {}
    for r in rows:
        if sweeps is not None and r["sweep"] not in sweeps:
            continue
        key = (r["model"], r["sweep"], r["steps"])
        m, mx, n = out.get(key, (0.0, 0.0, 0))
        out[key] = (m + r["error"], max(mx, r["max_error"]), n + 1)
    return {k: (m / n, mx) for k, (m, mx, n) in out.items()}
