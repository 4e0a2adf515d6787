"""Compressed layout of a reservoir's *fixed* rows (the connections into the reservoir neurons).

Of the ``(N, P) = (515, 527)`` weights of a Table I network only about 9.4k are present: ~7.7k
in the ``M = 500`` fixed rows into the reservoir (input->reservoir 0.2, output->reservoir 0.2,
reservoir->reservoir 0.02: on average 15.4 per row, at most ~25) and ~1.7k in the ``O = 15``
adapted rows into the outputs. The adapted rows are small (``O x P``, 31 KB in float32) and change
every step, so they stay dense (one vectorised dot product per row beats a gather). The fixed rows
never change during training, so they are stored once as CSR (compressed sparse rows)::

    row r = k * M + i           (network k, reservoir neuron i)
    x_res[k, i] = sum_{p = row_ptr[r]}^{row_ptr[r+1] - 1}  val[p] * z[k, col[p]]     eq. (2)

with ``z = [u_enc, y]`` the presynaptic vector ``(P,)``. ``col`` indexes *within* one network's
``z`` (``0 <= col < P``), so the K networks of a stacked module are one CSR of ``K * M`` rows whose
row ``r`` reads network ``r // M``. This is what ``torchrc.reservoir.native`` consumes;
``block_diagonal`` builds the equivalent torch sparse CSR matrix ``(K*M, K*P)`` for a torch
``mv``/``mm``. Why CSR (and not ELL or dense), with measurements: ``docs/reservoir-performance.md``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import torch

__all__ = ["FixedRows", "block_diagonal", "fixed_rows"]


@dataclass(frozen=True)
class FixedRows:
    """CSR of the fixed rows of K networks (see module docstring).

    Attributes
    ----------
    row_ptr : (K*M + 1,) int32
        Row ``r`` holds entries ``row_ptr[r] : row_ptr[r + 1]``.
    col : (nnz,) int32
        Presynaptic index within the network's ``z``, in ``[0, P)``.
    val : (nnz,) weight dtype
        Connection weights.
    n_networks, n_rows, n_cols : int
        ``K``, ``M`` (rows per network) and ``P`` (columns per network).
    """

    row_ptr: torch.Tensor
    col: torch.Tensor
    val: torch.Tensor
    n_networks: int
    n_rows: int
    n_cols: int

    @property
    def nnz(self) -> int:
        """Number of stored (nonzero) entries."""
        return int(self.col.numel())


def fixed_rows(weight: torch.Tensor) -> FixedRows:
    """CSR of the nonzero entries of ``weight``.

    Exactly the dense product: only zeros are left out (absent connections are zero by the
    module's invariant; a present connection whose weight is 0 contributes nothing either).

    Parameters
    ----------
    weight : (K, M, P) tensor
        The fixed rows of K networks.

    Returns
    -------
    FixedRows
        On ``weight``'s device (int32 indices, ``weight``'s dtype).

    Raises
    ------
    ValueError
        ``weight`` is not 3-d.
    """
    if weight.ndim != 3:
        raise ValueError(f"weight must be (K, M, P), got {tuple(weight.shape)}")
    K, M, P = weight.shape
    nonzero = (weight != 0).reshape(K * M, P)
    counts = nonzero.sum(dim=1)  # (K*M,)
    row_ptr = torch.zeros(K * M + 1, dtype=torch.int64, device=weight.device)
    torch.cumsum(counts, 0, out=row_ptr[1:])
    col = nonzero.nonzero()[:, 1]  # row-major, so rows come out in order
    val = weight.reshape(K * M, P)[nonzero]  # same row-major order as nonzero()
    return FixedRows(
        row_ptr.to(torch.int32).contiguous(),
        col.to(torch.int32).contiguous(),
        val.contiguous(),
        K,
        M,
        P,
    )


def block_diagonal(rows: FixedRows) -> torch.Tensor:
    """The same rows as one torch sparse CSR matrix (network k's block at k, k).

    Parameters
    ----------
    rows : FixedRows
        From ``fixed_rows``.

    Returns
    -------
    torch.Tensor
        Sparse CSR ``(K*M, K*P)``: ``block_diagonal(rows) @ z.reshape(K*P)`` gives
        ``x_res.reshape(K*M)`` (for a torch ``mv``).
    """
    K, M, P = rows.n_networks, rows.n_rows, rows.n_cols
    net = torch.repeat_interleave(
        torch.arange(K, device=rows.col.device), rows.row_ptr.diff().reshape(K, M).sum(1)
    )
    col = rows.col.to(torch.int64) + net * P
    with warnings.catch_warnings():  # "sparse CSR support is in beta"
        warnings.simplefilter("ignore", UserWarning)
        return torch.sparse_csr_tensor(
            rows.row_ptr.to(torch.int64), col, rows.val, size=(K * M, K * P)
        )
