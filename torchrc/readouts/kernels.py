"""Native (numba) updates of the online readouts on one augmented row, in place, no allocation.

For ``W~ (O, F1)`` (``[W | b]``), the row ``x~ (F1,)`` and the target ``d (O,)``::

    y  = W~ x~,   e = d - y                           (a priori; written to ``e``)
    LMS   (rule 0):  W~ += eta e x~^T
    BPDC  (rule 1):  W~ += eta e x~^T / (x~^T x~ + eps)
    RLS   (rule 2):  pi = P x~,  k = pi / (lambda + x~^T pi),  W~ += e k^T,
                     P <- (P - k pi^T) / lambda

``P`` is symmetric, so ``pi = P^T x~`` is computed row by row (contiguous, vectorisable without
reassociating sums). Compiled by ``torchrc.jit.njit`` on first use.

``readout_update_at(table_addr, x_addr, d_addr, f0)`` is one row of a readout with every
argument given by address (an int64 table, layout ``TABLE``; the float options in a float64
array, layout ``FLOATS``): it checks ``x (F,)`` and ``d (O,)`` for NaN/inf (code 1, nothing
written), copies them into the row buffers and calls ``readout_update`` on views of the same
memory (bitwise the array call). ``ensure_helpers()`` must run before its first compile.
"""

from __future__ import annotations

import math

import numpy as np

from torchrc.jit import address_intrinsic, njit, numba

__all__ = ["FLOATS", "TABLE", "ensure_helpers", "readout_update", "readout_update_at"]

#: layout of ``readout_update_at``'s int64 table: array addresses, then sizes and the rule
TABLE = ("w", "xa", "db", "e", "P", "pi", "kv", "floats", "F", "O", "F1", "nP", "rule")
#: layout of the float64 array at the table's ``floats`` address
FLOATS = ("lr", "eps", "forgetting")
_NT = len(TABLE)

carray = _address = None  # set by ensure_helpers()


def ensure_helpers() -> None:
    """Make numba's ``carray`` and the address intrinsic available to ``readout_update_at``."""
    global carray, _address
    if carray is None:
        carray, _address = numba().carray, address_intrinsic()


@njit
def readout_update(w, x, d, e, rule, lr, eps, forgetting, P, pi, kv) -> None:
    """One update of ``w (O, F1)`` on ``x (F1,)``, ``d (O,)``; ``e (O,)`` gets ``d - W~ x~``.

    ``P (F1, F1)``, ``pi``, ``kv (F1,)``: RLS's state and buffers (unused by LMS/BPDC).
    """
    O, F1 = w.shape
    zero = w.dtype.type(0.0)
    for o in range(O):  # W~ x~ in 4 independent chains (not one dependent add per entry)
        a0 = a1 = a2 = a3 = zero
        j = 0
        while j + 4 <= F1:
            a0 += w[o, j] * x[j]
            a1 += w[o, j + 1] * x[j + 1]
            a2 += w[o, j + 2] * x[j + 2]
            a3 += w[o, j + 3] * x[j + 3]
            j += 4
        while j < F1:
            a0 += w[o, j] * x[j]
            j += 1
        e[o] = d[o] - ((a0 + a1) + (a2 + a3))
    if rule == 2:
        for j in range(F1):
            pi[j] = zero
        for i in range(F1):
            xi = x[i]
            for j in range(F1):
                pi[j] += P[i, j] * xi
        den = forgetting
        for j in range(F1):
            den += x[j] * pi[j]
        inv = 1.0 / den
        for j in range(F1):
            kv[j] = pi[j] * inv
        for o in range(O):
            eo = e[o]
            for j in range(F1):
                w[o, j] += eo * kv[j]
        if forgetting == 1.0:
            for i in range(F1):
                ki = kv[i]
                for j in range(F1):
                    P[i, j] -= ki * pi[j]
        else:
            lam = 1.0 / forgetting
            for i in range(F1):
                ki = kv[i]
                for j in range(F1):
                    P[i, j] = (P[i, j] - ki * pi[j]) * lam
        return
    g = lr
    if rule == 1:
        nx = eps
        for j in range(F1):
            nx += x[j] * x[j]
        g = lr / nx
    for o in range(O):
        eo = g * e[o]
        for j in range(F1):
            w[o, j] += eo * x[j]


@njit
def readout_update_at(table_addr, x_addr, d_addr, f0):
    """One row by address (see the module docstring): ``x (F,)``, ``d (O,)`` of ``f0``'s dtype,
    C-contiguous. Returns 0, or 1 (NaN/inf in x or d: nothing written)."""
    t = carray(_address(table_addr, np.int64(0)), (_NT,))
    F, O, F1, nP = t[8], t[9], t[10], t[11]
    x = carray(_address(x_addr, f0), (F,))
    d = carray(_address(d_addr, f0), (O,))
    for j in range(F):
        if not math.isfinite(x[j]):
            return 1
    for o in range(O):
        if not math.isfinite(d[o]):
            return 1
    xa = carray(_address(t[1], f0), (F1,))
    db = carray(_address(t[2], f0), (O,))
    xa[:F] = x
    db[:] = d
    fl = carray(_address(t[7], np.float64(0.0)), (3,))
    readout_update(carray(_address(t[0], f0), (O, F1)), xa, db, carray(_address(t[3], f0), (O,)),
                   t[12], fl[0], fl[1], fl[2], carray(_address(t[4], f0), (nP, nP)),
                   carray(_address(t[5], f0), (nP,)), carray(_address(t[6], f0), (nP,)))
    return 0
