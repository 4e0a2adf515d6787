r"""Orthogonal projection of output-weight updates (OWM, Zeng et al. 2019) against old inputs.

G. Zeng, Y. Chen, B. Cui, S. Yu, "Continual learning of context-dependent processing in neural
networks", Nature Machine Intelligence 1, 364-372 (2019). The outputs are linear in the
presynaptic vector ``z`` (eq. 2); an update ``ΔW`` of the output rows changes the old answers by
``ΔW z_old``. With ``C_old = E[z zᵀ]`` over the old skill's presynaptic vectors
(``torchrc.hybrid.skill_moment``) and, per output row ``i`` on its present units ``S_i``
(``OutputRows``),

.. math::

    \Pi_i = \alpha\,(C_{old}[S_i, S_i] + \alpha I)^{-1}, \qquad
    \Delta w_i \leftarrow \Delta w_i\, \Pi_i

(symmetric, computed once). Along an eigenvector of ``C_old`` with eigenvalue ``λ`` the update
is scaled by ``α / (λ + α)``: directions the old inputs excite are frozen, the others learn.

Measured on feedback-error learning (docs/hybrid.md): the projection keeps the old skill, but the
projected BPDC step, normalised by the full ``||z||²``, then learns too slowly; the
least-squares version of the same idea is ``ReadoutRLS`` with a prior.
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

__all__ = ["OutputProjection", "owm_projectors"]


def owm_projectors(moment_rows: torch.Tensor, alpha: float) -> torch.Tensor:
    """The projectors ``Π = α (C + α I)^{-1}`` of every output row.

    Parameters
    ----------
    moment_rows : torch.Tensor
        ``(K, O, S, S)`` moments ``C`` of each row's presynaptic units.
    alpha : float
        ``α`` > 0.

    Returns
    -------
    torch.Tensor
        ``(K, O, S, S)`` float64.

    Raises
    ------
    ValueError
        ``alpha`` not finite and > 0.
    """
    if not (alpha > 0 and math.isfinite(alpha)):
        raise ValueError(f"OWM alpha must be finite and > 0, got {alpha}")
    c = moment_rows.to(torch.float64)
    eye = torch.eye(c.shape[-1], dtype=c.dtype, device=c.device)
    return alpha * torch.linalg.inv(c + alpha * eye)


class OutputProjection:
    """Projects every change of a reservoir's output rows onto the old skill's null directions.

    Parameters
    ----------
    reservoir : Reservoir
        The module whose rows ``weight[:, :O]`` a rule (BPDC) updates.
    prior : tuple[TensorLike, float]
        ``(mean (K, P, P), count)``: ``C_old = E[z zᵀ]`` of the skill to protect (the count is not used).
    alpha : float
        ``α`` > 0 (plasticity: larger learns more, protects less).

    Use: ``w0 = projection.snapshot()``, run the rule's step, ``projection.apply_(w0)``: the rows
    become ``w0 + (w - w0) Π`` (row-wise, present connections only).
    """

    def __init__(self, reservoir: Reservoir, prior: tuple[TensorLike, float],
                 alpha: float = 1e-3) -> None:
        if not hasattr(reservoir, "weight") or not hasattr(reservoir, "mask"):
            raise ValueError(f"OutputProjection needs a torchrc Reservoir, got "
                             f"{type(reservoir).__name__}")
        self.reservoir = reservoir
        self.rows = OutputRows.of(reservoir)
        mean, _ = check_moment(prior, reservoir.weight.shape[0], reservoir.weight.shape[-1])
        self.alpha = float(alpha)
        self.proj = owm_projectors(self.rows.gather_moment(mean.to(reservoir.weight.device)), alpha)

    def snapshot(self) -> torch.Tensor:
        """A copy of the output rows before an update.

        Returns
        -------
        torch.Tensor
            ``(K, O, P)``, detached.
        """
        res = self.reservoir
        return res.weight[:, : res.n_outputs].detach().clone()

    @torch.no_grad()
    def apply_(self, before: torch.Tensor) -> None:
        """Replace the update since ``before`` by its projection, in place.

        The rows become ``before + (w - before) Π`` (row-wise, present connections only).

        Parameters
        ----------
        before : torch.Tensor
            ``(K, O, P)``, the rows from ``snapshot`` before the update.
        """
        res = self.reservoir
        w = res.weight[:, : res.n_outputs]
        delta = (w - before).to(torch.float64)                       # (K, O, P)
        dg = torch.gather(delta, 2, self.rows.index) * self.rows.valid.to(delta.dtype)  # (K, O, S)
        dp = torch.einsum("kos,kost->kot", dg, self.proj)
        version = tensor_version(res.weight)
        w.copy_(before)
        self.rows.scatter_add_(w, dp)
        res.outputs_updated(version)
