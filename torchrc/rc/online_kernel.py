"""Native (numba) online training of a readout on a running reservoir: one step, or many.

One step of ``online_step`` (single network, batch 1, no output feedback)::

    z[:R]   = (u - centre) / scale                                  (encoded input)
    y       <- reservoir_update(z)                                  (esn_kernel: leak, activation)
    x~      = [z[:R] (readout_inputs), y, 1 (bias)]
    e       = d - W~ x~ ,  W~ <- rule(W~, x~, e)                    (readouts.kernels)
    pred    = d - e                                                 (the a-priori prediction)

``z (P,)`` = ``[u_enc, y_O, y]`` is the trainer's state (the outputs ``y_O`` stay 0: no
feedback). Returns 0, or 1 / 2 when ``u`` / ``d`` hold NaN or inf (nothing is changed then).
``online_run`` runs ``T`` such steps and records each a-priori squared error.

``online_step_at(table_addr, u_addr, d_addr, f0, c0)`` is ``online_step`` with every argument
given by address: ``table_addr`` the address of an int64 table (layout ``TABLE``: the
addresses of the arrays, then the sizes and integer options; the float options in a float64
array of layout ``FLOATS``), ``u_addr``/``d_addr`` those of C-contiguous ``u (R,)``, ``d (O,)``
of ``f0``'s dtype. A call unboxes five scalars instead of 28 arguments (the caller keeps the
memory alive); it calls ``online_step`` on views of the same memory, so the results are
bitwise those of ``online_step``.
"""

from __future__ import annotations

import math

import numpy as np

from torchrc.jit import address_intrinsic, njit, numba
from torchrc.readouts.kernels import readout_update
from torchrc.reservoir import esn_kernel
from torchrc.reservoir.esn_kernel import copy_, reservoir_update

__all__ = ["FLOATS", "TABLE", "ensure_helpers", "online_run", "online_step", "online_step_at"]

#: layout of ``online_step_at``'s int64 table: array addresses, then sizes and options
TABLE = ("centre", "scale", "row_ptr", "col", "val", "order", "gain", "bias", "z", "xr", "yn",
         "pred", "w", "xa", "db", "e", "P", "pi", "kv", "floats",
         "R", "O", "M", "nnz", "F1", "nP", "act", "rule", "n_in_feat")
#: layout of the float64 array at the table's ``floats`` address
FLOATS = ("leak", "lr", "eps", "forgetting")
_NT = len(TABLE)

# numba's carray and the address intrinsic, set by ensure_helpers() before the first compile
carray = _address = None


def ensure_helpers() -> None:
    """Make the helpers ``online_step_at`` calls (before its first compile or cache load)."""
    global carray, _address
    if carray is None:
        esn_kernel.ensure_helpers()
        carray, _address = numba().carray, address_intrinsic()


@njit
def online_step(u, d, centre, scale, row_ptr, col, val, order, gain, bias, leak, act,
                n_in_feat, z, xr, yn, pred, w, xa, db, e, rule, lr, eps, forgetting, P, pi,
                kv):  # fmt: skip
    """One step (see the module docstring); ``xa (F1,)`` the augmented-row buffer (its bias
    entry already 1), ``db (O,)`` the target buffer, ``n_in_feat`` R (inputs read) or 0,
    ``pred (O,)`` gets the a-priori prediction."""
    R = u.shape[0]
    O = d.shape[0]
    M = yn.shape[0]
    for r in range(R):
        if not math.isfinite(u[r]):
            return 1
    for o in range(O):
        if not math.isfinite(d[o]):
            return 2
    for r in range(R):
        z[r] = (u[r] - centre[r]) / scale[r]
    reservoir_update(z, R + O, row_ptr, col, val, order, gain, bias, leak, act, xr, yn)
    # views copied by plain loops (an offset index keeps numba's per-element wraparound,
    # which LLVM vectorises with gather/scatter instructions, slow on these CPUs; numba's
    # slice assignment costs several times a loop)
    copy_(z[R + O:], yn)
    for r in range(n_in_feat):
        xa[r] = z[r]
    copy_(xa[n_in_feat:n_in_feat + M], yn)
    copy_(db, d)
    readout_update(w, xa, db, e, rule, lr, eps, forgetting, P, pi, kv)
    for o in range(O):
        pred[o] = db[o] - e[o]
    return 0


@njit
def online_run(u, d, sq_err, centre, scale, row_ptr, col, val, order, gain, bias, leak, act,
               n_in_feat, z, xr, yn, pred, w, xa, db, e, rule, lr, eps, forgetting, P, pi,
               kv):  # fmt: skip
    """``T`` steps of ``online_step`` over ``u (T, R)``, ``d (T, O)``; ``sq_err (T,)`` gets
    each step's a-priori squared error summed over outputs. Returns ``-1`` when all steps ran,
    else the index of the first step with NaN/inf in ``u`` or ``d`` (steps before it ran)."""
    for t in range(u.shape[0]):
        code = online_step(u[t], d[t], centre, scale, row_ptr, col, val, order, gain, bias,
                           leak, act, n_in_feat, z, xr, yn, pred, w, xa, db, e, rule, lr, eps,
                           forgetting, P, pi, kv)  # fmt: skip
        if code != 0:
            return t
        s = 0.0
        for o in range(e.shape[0]):
            s += e[o] * e[o]
        sq_err[t] = s
    return -1


@njit
def online_step_at(table_addr, u_addr, d_addr, f0, c0):
    """``online_step`` with its arguments given by address (see the module docstring); ``f0``
    a zero of the arrays' float dtype, ``c0`` one of the column indices' dtype (uint16 or
    uint32, ``torchrc.reservoir.sparse.padded_rows``). Returns ``online_step``'s code."""
    t = carray(_address(table_addr, np.int64(0)), (_NT,))
    u64, d64 = np.uint64(0), np.float64(0.0)
    R, O, M, nnz, F1, nP = t[20], t[21], t[22], t[23], t[24], t[25]
    fl = carray(_address(t[19], d64), (4,))
    return online_step(
        carray(_address(u_addr, f0), (R,)), carray(_address(d_addr, f0), (O,)),
        carray(_address(t[0], f0), (R,)), carray(_address(t[1], f0), (R,)),
        carray(_address(t[2], u64), (M + 1,)), carray(_address(t[3], c0), (nnz,)),
        carray(_address(t[4], f0), (nnz,)), carray(_address(t[5], u64), (M,)),
        carray(_address(t[6], f0), (M,)), carray(_address(t[7], f0), (M,)), fl[0], t[26],
        t[28], carray(_address(t[8], f0), (R + O + M,)), carray(_address(t[9], f0), (M,)),
        carray(_address(t[10], f0), (M,)), carray(_address(t[11], f0), (O,)),
        carray(_address(t[12], f0), (O, F1)), carray(_address(t[13], f0), (F1,)),
        carray(_address(t[14], f0), (O,)), carray(_address(t[15], f0), (O,)), t[27], fl[1],
        fl[2], fl[3], carray(_address(t[16], f0), (nP, nP)),
        carray(_address(t[17], f0), (nP,)), carray(_address(t[18], f0), (nP,)))
