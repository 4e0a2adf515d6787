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
"""

from __future__ import annotations

import math

from torchrc.jit import njit
from torchrc.readouts.kernels import readout_update
from torchrc.reservoir.esn_kernel import reservoir_update

__all__ = ["online_run", "online_step"]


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
    reservoir_update(z, R + O, row_ptr, col, val, order, 0, gain, bias, leak, act, xr, yn)
    # views: plain contiguous copies (an offset index keeps numba's per-element wraparound,
    # which LLVM vectorises with gather/scatter instructions, slow on these CPUs)
    z[R + O:] = yn
    for r in range(n_in_feat):
        xa[r] = z[r]
    xa[n_in_feat:n_in_feat + M] = yn
    db[:] = d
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
