r"""Recursive least squares (RLS) on the output rows of a reservoir, with an old-skill prior.

An alternative to ``BPDC`` for online adaptation (feedback-error learning,
``torchrc.hybrid.ReservoirAdapter`` with ``readout="rls"``). The outputs are linear in the
presynaptic vector ``z(k)`` (eq. 2), so each output row ``w_i`` (restricted to its present units
``S_i``, ``OutputRows``) is a linear regression. After the steps
``k = 1..n`` with teachers ``d(k)`` the rows are the exact minimisers of

.. math::

    J(w_i) = \sum_{k=1}^{n} \big(w_i z(k) - d_i(k)\big)^2
             + (w_i - w_i^0)^\top A_i (w_i - w_i^0),
    \qquad A_i = \beta\, n_{old}\, C_{old}[S_i, S_i] + \delta I,

where ``w^0`` are the weights at construction and ``C_old = E[z zᵀ]`` over the ``n_old``
presynaptic vectors of earlier skills (``prior``; ``torchrc.hybrid.skill_moment`` runs them).
Since ``(w_i - w_i^0)^\top n_{old} C_{old} (w_i - w_i^0) = \sum_{old} ((w_i - w_i^0) z_{old})^2``,
the prior is the squared change of the old outputs: the new data are fitted jointly with "keep
the old answers" (weight ``beta``), and ``delta`` is a ridge on the weight change. Without a
prior, ``A_i = delta I`` (plain RLS; fast, but it forgets).

The recursion, per output row ``i`` (``P_i = A_i^{-1}`` initially; ``z = z(k)[S_i]``;
``e_i = x_i(k+1) - d_i(k+1)`` the a-priori error the reservoir recorded)::

    g    = P_i z / (1 + zᵀ P_i z)
    w_i <- w_i - e_i g
    P_i <- P_i - g (P_i z)ᵀ

O(O·S²) per step (S ≈ 125 units per row with Table I). A state batch ``B > 1`` is applied as B
sequential samples (the error of copy b is corrected for the updates of copies < b). Stacked
networks (``K``) are independent. ``P`` is kept in float64.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from torchrc.compat.torch import tensor_version
from torchrc.optim.rows import OutputRows, check_moment

if TYPE_CHECKING:
    from torchrc.reservoir.network import Reservoir
    from torchrc.types import TensorLike

__all__ = ["ReadoutRLS", "rls_update_"]


def rls_update_(w: torch.Tensor, p: torch.Tensor, z: torch.Tensor, e: torch.Tensor,
                rows: OutputRows) -> None:  # fmt: skip
    """One RLS step of the output rows in place (the rule of ``ReadoutRLS``).

    Per row ``i`` and batch copy: ``g = P z / (1 + zᵀ P z)``, ``w_i <- w_i - e_i g``,
    ``P <- P - g (P z)ᵀ``, with the error corrected for the earlier copies' updates.

    Parameters
    ----------
    w : torch.Tensor
        ``(K, O, P)`` rows into the outputs (a view of ``weight[:, :O]``), updated in place.
    p : torch.Tensor
        ``(K, O, S, S)`` float64 inverse precisions, updated in place.
    z : torch.Tensor
        ``(K, B, P)`` presynaptic vectors of the step.
    e : torch.Tensor
        ``(K, B, O)`` a-priori output errors ``x_O(k+1) - d(k+1)``.
    rows : OutputRows
        The rows' presynaptic units.
    """
    zg = rows.gather(z.to(p.dtype))                         # (K, B, O, S)
    e = e.to(p.dtype)
    applied = torch.zeros_like(zg[:, 0])                    # (K, O, S) change so far this step
    for b in range(zg.shape[1]):
        zb = zg[:, b]                                       # (K, O, S)
        pz = torch.einsum("kost,kot->kos", p, zb)
        g = pz / (1.0 + (zb * pz).sum(-1, keepdim=True))
        eb = e[:, b] + (applied * zb).sum(-1)               # error after the earlier copies' updates
        d = -eb[..., None] * g
        applied += d
        p.sub_(g[..., :, None] * pz[..., None, :])
    rows.scatter_add_(w, applied)


class ReadoutRLS:
    """RLS on the connections into the outputs of a ``Reservoir``.

    Parameters
    ----------
    reservoir : Reservoir
        Its rows ``weight[:, :O]`` are adapted (present connections only); nothing else changes.
    delta : float
        Ridge ``δ`` > 0 on the weight change (``P_i = A_i^{-1}``: smaller = faster, noisier).
    prior : tuple[TensorLike, float] or None
        ``(mean (K, P, P), count)``: ``C_old = E[z zᵀ]`` over ``count`` presynaptic vectors of the skills to keep
        (``torchrc.hybrid.skill_moment``). None: no prior (plain RLS).
    prior_weight : float
        ``β`` >= 0, the weight of one old sample relative to one new one.

    Usage, like BPDC: ``reservoir.step(u)``, ``reservoir.record_target(d)`` (or
    ``step(u, target=d)``), then ``step``. See the module docstring for the equations.
    """

    def __init__(self, reservoir: Reservoir, *, delta: float = 0.01,
                 prior: tuple[TensorLike, float] | None = None,
                 prior_weight: float = 1.0) -> None:  # fmt: skip
        if not hasattr(reservoir, "weight") or not hasattr(reservoir, "last_step"):
            raise ValueError(f"ReadoutRLS needs a torchrc Reservoir, got {type(reservoir).__name__}")
        if not (delta > 0 and math.isfinite(delta)):
            raise ValueError(f"RLS delta must be finite and > 0, got {delta}")
        if not (prior_weight >= 0 and math.isfinite(prior_weight)):
            raise ValueError(f"RLS prior_weight must be finite and >= 0, got {prior_weight}")
        self.reservoir = reservoir
        self.delta, self.prior_weight = float(delta), float(prior_weight)
        self.rows = OutputRows.of(reservoir)
        K, O, S = self.rows.index.shape
        eye = torch.eye(S, dtype=torch.float64, device=reservoir.weight.device)
        a = self.delta * eye.expand(K, O, S, S)
        if prior is not None:
            mean, count = check_moment(prior, K, reservoir.weight.shape[-1])
            mean = mean.to(reservoir.weight.device)
            a = a + self.prior_weight * count * self.rows.gather_moment(mean)
        self.p = torch.linalg.inv(a)                          # (K, O, S, S) float64
        self.steps = 0
        self._applied = None

    @torch.no_grad()
    def step(self) -> torch.Tensor:
        """Apply one RLS step from the reservoir's last recorded step.

        Returns
        -------
        torch.Tensor
            0-d, ``mean(e**2)`` of the step before the update.

        Raises
        ------
        RuntimeError
            No step with a target, or a second call for the same step.
        FloatingPointError
            The step made the output weights non-finite.
        """
        res = self.reservoir
        tr = res.last_step
        if tr is None or tr.err is None:
            raise RuntimeError("ReadoutRLS.step() needs a reservoir step with a target: call "
                               "reservoir.step(u, target=d) or record_target(d) first")
        if tr is self._applied:
            raise RuntimeError("ReadoutRLS.step() called twice for the same reservoir step")
        self._applied = tr
        version = tensor_version(res.weight)
        rls_update_(res.weight[:, : res.n_outputs], self.p, tr.pre, tr.err, self.rows)
        res.outputs_updated(version)
        self.steps += 1
        if not torch.isfinite(res.weight[:, : res.n_outputs]).all():
            raise FloatingPointError(f"RLS step {self.steps} made the output weights non-finite")
        return tr.err.square().mean()
