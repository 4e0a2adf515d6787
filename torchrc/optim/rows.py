"""The presynaptic units of each output row, gathered (what the row-wise readout rules work on).

The rows into the outputs, ``w_out = weight[:, :O]`` ``(K, O, P)``, are sparse (Table I:
reservoir->output 0.2, input->output 1.0): output ``i`` of network ``k`` only reads the units
``S_ki = {j : mask[k, i, j]}``. A rule that couples the units of a row (a projection, a
least-squares precision) must work on that set only, or re-masking the update would undo its
effect. ``OutputRows`` stores the sets padded to ``S = max |S_ki|``::

    index (K, O, S) long   unit j of the s-th present connection of row (k, i); padding: unit 0
    valid (K, O, S) bool   False on the padding

    gather(v (K, B, P))     -> (K, B, O, S)   v restricted to each row's units (0 on padding)
    gather_moment(M (K, P, P)) -> (K, O, S, S)   M[S_ki, S_ki] (0 rows/columns on padding)
    scatter_add_(w (K, O, P), d (K, O, S))       w[k, i, index[k, i, s]] += d[k, i, s] (valid s)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import torch

if TYPE_CHECKING:
    from torchrc.reservoir.network import Reservoir
    from torchrc.types import TensorLike

__all__ = ["OutputRows", "check_moment"]


class OutputRows(NamedTuple):
    """Gathered presynaptic units of the output rows (see the module docstring)."""

    index: torch.Tensor   # (K, O, S) long
    valid: torch.Tensor   # (K, O, S) bool

    @classmethod
    def from_mask(cls, mask_out: torch.Tensor) -> OutputRows:
        """The rows of a connection mask.

        Parameters
        ----------
        mask_out : torch.Tensor
            ``(K, O, P)`` bool, present connections into the outputs.

        Returns
        -------
        OutputRows
            ``index``, ``valid`` of shape ``(K, O, S)``, ``S`` the largest row's unit count.

        Raises
        ------
        ValueError
            ``mask_out`` is not 3-D.
        """
        if mask_out.ndim != 3:
            raise ValueError(f"mask_out must be (K, O, P), got {tuple(mask_out.shape)}")
        m = mask_out.bool()
        counts = m.sum(-1)                                       # (K, O)
        S = max(int(counts.max()), 1)
        # stable sort puts the present units first, in increasing order
        order = torch.sort((~m).to(torch.int8), dim=-1, stable=True).indices[..., :S]
        valid = torch.arange(S, device=m.device) < counts[..., None]
        return cls(torch.where(valid, order, torch.zeros_like(order)), valid)

    @classmethod
    def of(cls, reservoir: Reservoir) -> OutputRows:
        """The rows of a ``torchrc.reservoir.Reservoir`` (its ``mask[:, :O]``).

        Parameters
        ----------
        reservoir : Reservoir
            The network.

        Returns
        -------
        OutputRows
            As ``from_mask``.
        """
        return cls.from_mask(reservoir.mask[:, : reservoir.n_outputs])

    def gather(self, v: torch.Tensor) -> torch.Tensor:
        """Each row's units of ``v``, 0 on the padding.

        Parameters
        ----------
        v : torch.Tensor
            ``(K, B, P)`` presynaptic vectors.

        Returns
        -------
        torch.Tensor
            ``(K, B, O, S)``.
        """
        K, O, S = self.index.shape
        idx = self.index.reshape(K, 1, O * S).expand(K, v.shape[1], O * S)
        out = torch.gather(v, 2, idx).reshape(K, v.shape[1], O, S)
        return out * self.valid[:, None].to(v.dtype)

    def gather_moment(self, m: torch.Tensor) -> torch.Tensor:
        """Each row's block ``out[k, i] = m[k][S_ki][:, S_ki]`` of a moment (0 on padding).

        Parameters
        ----------
        m : torch.Tensor
            ``(K, P, P)`` moments.

        Returns
        -------
        torch.Tensor
            ``(K, O, S, S)``.
        """
        K, O, S = self.index.shape
        rows = torch.stack([m[k][self.index[k]] for k in range(K)])          # (K, O, S, P)
        out = torch.gather(rows, 3, self.index[..., None, :].expand(K, O, S, S))
        v = self.valid.to(m.dtype)
        return out * v[..., :, None] * v[..., None, :]

    def scatter_add_(self, w: torch.Tensor, d: torch.Tensor) -> None:
        """Add ``d`` to ``w`` at the row units, in place (padding adds 0).

        Parameters
        ----------
        w : torch.Tensor
            ``(K, O, P)`` rows, updated in place.
        d : torch.Tensor
            ``(K, O, S)`` changes, one per row unit.
        """
        w.scatter_add_(2, self.index, (d * self.valid.to(d.dtype)).to(w.dtype))


def check_moment(prior: tuple[TensorLike, float], K: int, P: int) -> tuple[torch.Tensor, float]:
    """Validate a prior of presynaptic vectors: ``mean = E[z zᵀ]`` over ``count`` samples.

    Parameters
    ----------
    prior : tuple[TensorLike, float]
        ``(mean (K, P, P), count)``.
    K : int
        Number of stacked networks.
    P : int
        Number of presynaptic units.

    Returns
    -------
    mean : torch.Tensor
        ``(K, P, P)`` float64.
    count : float
        Finite and > 0.

    Raises
    ------
    ValueError
        Not a pair, a wrong shape, NaN/inf in the mean, or a bad count.
    """
    try:
        mean, count = prior
    except (TypeError, ValueError) as exc:
        raise ValueError("prior must be a pair (mean (K, P, P), count)") from exc
    mean = torch.as_tensor(mean).to(torch.float64)
    if mean.shape != (K, P, P):
        raise ValueError(f"prior mean must have shape {(K, P, P)}, got {tuple(mean.shape)}")
    if not torch.isfinite(mean).all():
        raise ValueError("prior mean contains NaN or inf")
    count = float(count)
    if not (count > 0 and count < float("inf")):
        raise ValueError(f"prior count must be finite and > 0, got {count}")
    return mean, count
