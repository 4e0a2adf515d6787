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

``padded_rows`` is the layout of the echo-state kernel (``torchrc.reservoir.esn_kernel``): the
same entries, each row padded to a multiple of 4 with zero weights (so a row is whole 4-lane
vector groups, ``torchrc.reservoir.vecmath.row_dot``), and the rows of each network stored in
order of length (``order[k * M + s]`` is the row of slot ``s``: the row loops' trip counts then
change rarely from one row to the next, which the branch predictor follows).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["FixedRows", "PaddedRows", "block_diagonal", "fixed_rows", "padded_rows"]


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


@dataclass(frozen=True)
class PaddedRows:
    """The rows of ``FixedRows`` padded to a multiple of ``multiple`` entries, sorted by length
    within each network (see the module docstring); numpy arrays for the kernels.

    Attributes
    ----------
    row_ptr : (K*M + 1,) uint64
        Slot ``s`` holds entries ``row_ptr[s] : row_ptr[s + 1]`` (a multiple of ``multiple``).
    col : (nnz_padded,) uint16, or uint32 when ``P > 65536``
        Presynaptic index within the network's ``z``; a padding entry repeats the row's last
        column (its weight is 0, so it adds ``+0`` and no value the row does not read already).
    val : (nnz_padded,) weight dtype
        Connection weights, 0 on padding.
    order : (K*M,) uint64
        ``order[k * M + s]``: the row (within network k, in ``[0, M)``) stored in slot
        ``k * M + s`` (unsigned: compiled indexing needs no negative-index check).
    """

    row_ptr: np.ndarray
    col: np.ndarray
    val: np.ndarray
    order: np.ndarray


def padded_rows(rows: FixedRows, multiple: int = 4) -> PaddedRows:
    """The padded, length-sorted layout of ``rows`` (CPU).

    Parameters
    ----------
    rows : FixedRows
        From ``fixed_rows``.
    multiple : int
        Every row's length is padded up to a multiple of this.

    Returns
    -------
    PaddedRows
        The same products: slot ``k * M + s`` sums row ``order[k * M + s]`` of network k.
    """
    K, M = rows.n_networks, rows.n_rows
    rp = rows.row_ptr.cpu().numpy().astype(np.int64)
    col, val = rows.col.cpu().numpy(), rows.val.detach().cpu().numpy()
    lens = np.diff(rp).reshape(K, M)
    order = np.argsort(lens, axis=1, kind="stable")  # (K, M): slot -> row, shortest first
    src = (order + M * np.arange(K)[:, None]).reshape(-1)  # global row of each slot
    n = lens.reshape(-1)[src]
    padded = -(-n // multiple) * multiple
    row_ptr = np.zeros(K * M + 1, dtype=np.uint64)
    np.cumsum(padded, out=row_ptr[1:])
    total = int(row_ptr[-1])
    slot = np.empty(K * M, dtype=np.int64)
    slot[src] = np.arange(K * M)  # global row -> its slot
    flat = lens.reshape(-1)
    row_of = np.repeat(np.arange(K * M), flat)  # the row of every stored entry
    dest = row_ptr[slot[row_of]].astype(np.int64) + (np.arange(col.size) - rp[row_of])
    pcol = np.zeros(total, dtype=np.uint16 if rows.n_cols <= 1 << 16 else np.uint32)
    pval = np.zeros(total, dtype=val.dtype)
    pcol[dest] = col
    pval[dest] = val
    pad = padded - n  # per slot
    pad_slot = np.repeat(np.arange(K * M), pad)
    if pad_slot.size:  # padding repeats the row's last column (weight 0)
        start = row_ptr[pad_slot + 1].astype(np.int64) - np.repeat(pad, pad)
        pos = start + (np.arange(pad_slot.size) - np.repeat(np.cumsum(pad) - pad, pad))
        pcol[pos] = col[rp[src[pad_slot] + 1] - 1]
    return PaddedRows(row_ptr, pcol, pval, order.reshape(-1).astype(np.uint64))
