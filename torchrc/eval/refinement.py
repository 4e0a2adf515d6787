"""What the learned guess buys: eq. (6) after 0, 1, 2, … feedback refinement steps, per sweep case.

For a model (or ``None``, the default posture / previous solution) and the sweep cases of
:mod:`torchrc.eval.sweeps`, :func:`refinement_rows` runs :class:`torchrc.HybridIK` once per case
and records the tool-tip error (mean and max over samples and both hands, metres) after each
number of refinement steps in ``STEP_COUNTS``. Refining k+1 steps equals refining k steps and one
more (a query within ``tol`` takes no step), so one pass per case gives every column.

Rows: ``model, seed, sweep, parameter, offset, steps, error, max_error``.
"""

from __future__ import annotations

import torch

from torchrc.hybrid import HybridIK

__all__ = ["STEP_COUNTS", "refinement_rows", "summarise_refinement"]

STEP_COUNTS = (0, 1, 2, 3, 5)


@torch.no_grad()
def refinement_rows(model, robot, cases, name: str, seed=None, *, steps=STEP_COUNTS,
                    tol: float = 1e-4, controller=None, progress=None) -> list[dict]:
    """Rows of eq. (6) mean/max after each step count in ``steps`` (see module docstring)."""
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


def summarise_refinement(rows, sweeps=None) -> dict:
    """{(model, sweep, steps): (mean of case means, max of case maxima)} over seeds and cases."""
    out: dict = {}
    for r in rows:
        if sweeps is not None and r["sweep"] not in sweeps:
            continue
        key = (r["model"], r["sweep"], r["steps"])
        m, mx, n = out.get(key, (0.0, 0.0, 0))
        out[key] = (m + r["error"], max(mx, r["max_error"]), n + 1)
    return {k: (m / n, mx) for k, (m, mx, n) in out.items()}
