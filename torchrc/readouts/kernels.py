"""Native (numba) updates of the online readouts on one augmented row, in place, no allocation.

For ``W~ (O, F1)`` (``[W | b]``), the row ``x~ (F1,)`` and the target ``d (O,)``::

    y  = W~ x~,   e = d - y                           (a priori; written to ``e``)
    LMS   (rule 0):  W~ += eta e x~^T
    BPDC  (rule 1):  W~ += eta e x~^T / (x~^T x~ + eps)
    RLS   (rule 2):  pi = P x~,  k = pi / (lambda + x~^T pi),  W~ += e k^T,
                     P <- (P - k pi^T) / lambda

``P`` is symmetric, so ``pi = P^T x~`` is computed row by row (contiguous, vectorisable without
reassociating sums). Compiled by ``torchrc.jit.njit`` on first use.
"""

from __future__ import annotations

from torchrc.jit import njit

__all__ = ["readout_update"]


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
