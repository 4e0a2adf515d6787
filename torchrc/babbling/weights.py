"""Efficiency weights of goal babbling (Rolf, Steil & Gienger, IEEE TAMD 2(3), 2010, eqs. 9-11).

Every observation ``(x_t, q_t)`` (tool tips reached, posture executed) is weighted by how well the
movement that produced it served the goal path::

    w_dir = ½ (1 + cos ∠(x*_t - x*_{t-1}, x_t - x_{t-1}))          direction: observed vs intended
    w_eff = min(1, ‖x_t - x_{t-1}‖ / (s · ‖q_t - q_{t-1}‖))           effect size vs joint motion
    w     = w_dir · w_eff

with ``x`` both tool tips stacked (6,) and ``q`` the 15 joints (radians; a prismatic joint in
metres). ``s`` (``eff_scale``, m per rad) normalises the efficiency so that a movement with at least
``s`` metres of tool-tip motion per radian of joint motion gets full weight; TAMD 2010 uses the
raw ratio with a learning rate tuned to it, the cap keeps ``w`` in [0, 1] so it can scale a
learning rate directly.

Degenerate movements: when the goal or the effector did not move (``‖Δ‖ <= tiny``), the direction
is undefined and ``w_dir = ½`` (cos = 0); when the joints did not move, nothing was learned about the
mapping and ``w_eff = 0``. The weights choose among redundant solutions: of the postures that reach the same
point, inefficient ones (joint motion without effect, e.g. the head or circling in the null space)
and ones that move against the goal direction get low weight, so one consistent, efficient
solution is learned.
"""

from __future__ import annotations

import torch

__all__ = ["efficiency_weights"]

TINY = 1e-12


def efficiency_weights(goal_prev: torch.Tensor, goal: torch.Tensor, x_prev: torch.Tensor,
                       x: torch.Tensor, q_prev: torch.Tensor, q: torch.Tensor,
                       eff_scale: float = 0.2) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Goal-babbling weights of consecutive observations.

    Parameters
    ----------
    goal_prev, goal : (..., 2, 3)
        Intended tool tips at t-1 and t (the goals).
    x_prev, x : (..., 2, 3)
        Observed tool tips at t-1 and t.
    q_prev, q : (..., n)
        Executed postures at t-1 and t.
    eff_scale : float
        ``s`` (m/rad), > 0.

    Returns
    -------
    w, w_dir, w_eff : Tensor, shape (...,)
        The weight and its direction and efficiency factors, in [0, 1].
    """
    if not (float(eff_scale) > 0 and float(eff_scale) < float("inf")):
        raise ValueError(f"eff_scale must be finite and > 0, got {eff_scale}")
    tensors = [torch.as_tensor(t) for t in (goal_prev, goal, x_prev, x, q_prev, q)]
    for name, t in zip(("goal_prev", "goal", "x_prev", "x"), tensors[:4]):
        if t.ndim < 2 or t.shape[-2:] != (2, 3):
            raise ValueError(f"{name} must have shape (..., 2, 3), got {tuple(t.shape)}")
    for name, t in zip(("goal_prev", "goal", "x_prev", "x", "q_prev", "q"), tensors):
        if not torch.isfinite(t).all():
            raise ValueError(f"{name} contains NaN or inf")
    gp, g, xp, xx, qp, qq = tensors
    if qp.shape != qq.shape:
        raise ValueError(f"q_prev and q must have the same shape, got {tuple(qp.shape)}, "
                         f"{tuple(qq.shape)}")
    dg = (g - gp).flatten(-2)
    dx = (xx - xp).to(dg).flatten(-2)
    dq = (qq - qp).to(dg)
    ng, nx = dg.norm(dim=-1), dx.norm(dim=-1)
    nq = dq.norm(dim=-1)
    ok = (ng > TINY) & (nx > TINY)
    cos = torch.where(ok, (dg * dx).sum(-1) / (ng * nx).clamp_min(TINY), torch.zeros_like(ng))
    w_dir = 0.5 * (1.0 + cos.clamp(-1.0, 1.0))
    w_eff = torch.where(nq > TINY, (nx / (eff_scale * nq.clamp_min(TINY))).clamp(max=1.0),
                        torch.zeros_like(nq))
    return w_dir * w_eff, w_dir, w_eff
