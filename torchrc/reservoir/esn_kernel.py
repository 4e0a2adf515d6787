"""Native (numba) runs of the general reservoir step: state collection, closed-loop generation.

The same equations as ``torchrc.reservoir.step.esn_step`` (the PyTorch reference), for ``K``
networks x ``B`` states over ``T`` steps in one call, with the fixed rows into the reservoir as
CSR (``torchrc.reservoir.sparse``) and the output rows dense::

    z      = [u_enc(t), y_O, y]                              u_enc = (u - centre) / scale
    x_i    = sum_p val_p z_col(p)                            (CSR row i)
    f_i    = act(g_i x_i + b_i)                              act: 0 logistic, 1 tanh, 2 identity
    y_i   <- y_i + a (f_i - y_i)       (a = leak; y_i = f_i when a = 1)
    y_O,i  = sum_j w_ij z'_j + b_out,i     z' = z with the new y ("after") or the old ("before")

From step ``closed_from`` on, the raw input of step t is the output of step t - 1 (closed loop:
``Reservoir.generate``). Compiled by ``torchrc.jit.njit`` on first use (cached in the private
cache folder), one specialisation per dtype.
"""

from __future__ import annotations

import numpy as np

from torchrc.jit import njit
from torchrc.reservoir import vecmath

__all__ = ["activate_", "ensure_helpers", "reservoir_update", "run_kernel"]


# Intrinsics (torchrc.reservoir.vecmath), set by ensure_helpers() before the first compile.
fma = vtanh_wide = vtanh_narrow = vexp_wide = vexp_narrow = libm_tanh = libm_exp = None


def ensure_helpers() -> None:
    """Make the math intrinsics the kernels call (before their first compile or cache load)."""
    global fma, vtanh_wide, vtanh_narrow, vexp_wide, vexp_narrow, libm_tanh, libm_exp
    if fma is None:
        v = vecmath.intrinsics()
        vtanh_wide, vtanh_narrow, vexp_wide, vexp_narrow = (
            v.vtanh_wide, v.vtanh_narrow, v.vexp_wide, v.vexp_narrow)  # fmt: skip
        libm_tanh, libm_exp, fma = v.tanh, v.exp, v.fma


@njit
def activate_(y, act) -> None:
    """``y <- f(y)`` in place: 0 logistic ``1 / (1 + exp(-y))``, 1 ``tanh``, 2 identity; the
    exponentials / tanh in vector lanes (``torchrc.reservoir.vecmath``)."""
    if act == 2:
        return
    M = y.shape[0]
    L = 32 // y.itemsize
    one = y.dtype.type(1.0)
    if act == 0:
        for i in range(M):
            y[i] = -y[i]
    i = 0
    while i + L <= M:
        if act == 1:
            vtanh_wide(y, i)
        else:
            vexp_wide(y, i)
        i += L
    if i + L // 2 <= M:
        if act == 1:
            vtanh_narrow(y, i)
        else:
            vexp_narrow(y, i)
        i += L // 2
    while i < M:
        y[i] = libm_tanh(y[i]) if act == 1 else libm_exp(y[i])
        i += 1
    if act == 0:
        for i in range(M):
            y[i] = one / (one + y[i])


@njit
def reservoir_update(z, zoff, row_ptr, col, val, base, gain, bias, leak, act, xr, yn):
    """The new reservoir activities of one state: ``yn (M,)`` and net inputs ``xr (M,)``.

    z (P,) the presynaptic vector ``[u_enc, y_O, y]``; the old activities are ``z[zoff:]``;
    CSR rows ``base ... base + M - 1`` (``row_ptr`` uint64, ``col`` uint32: unsigned indices
    spare numba's negative-index wraparound in the inner loop); gain, bias (M,) of this network.
    A row sums in 4 fused multiply-add chains ``(a0 + a1) + (a2 + a3)`` (independent chains:
    the gathers overlap instead of waiting on one add).
    """
    M = yn.shape[0]
    zero = z.dtype.type(0.0)
    a = z.dtype.type(leak)
    u1, u2, u3, u4 = np.uint64(1), np.uint64(2), np.uint64(3), np.uint64(4)
    for i in range(M):
        a0 = a1 = a2 = a3 = zero
        p = row_ptr[base + i]
        e = row_ptr[base + i + 1]
        while p + u3 < e:
            a0 = fma(val[p], z[col[p]], a0)
            a1 = fma(val[p + u1], z[col[p + u1]], a1)
            a2 = fma(val[p + u2], z[col[p + u2]], a2)
            a3 = fma(val[p + u3], z[col[p + u3]], a3)
            p += u4
        while p < e:
            a0 = fma(val[p], z[col[p]], a0)
            p += u1
        x = (a0 + a1) + (a2 + a3)
        xr[i] = x
        yn[i] = fma(gain[i], x, bias[i])
    activate_(yn, act)
    if leak != 1.0:
        for i in range(M):
            yo = z[zoff + i]
            yn[i] = fma(a, yn[i] - yo, yo)


@njit
def run_kernel(u, closed_from, centre, scale, row_ptr, col, val, w_out, out_bias, gain, bias,
               leak, act, readout_after, x_out, y_res, states, outs, z_last, x_last):  # fmt: skip
    """T steps of K x B states in place.

    u (T, Bu, R) raw inputs (Bu = 1: shared by all states, or B); x_out (K, B, O), y_res
    (K, B, M): the state, updated; states (T, K, B, M) / outs (T, K, B, O): every step's
    reservoir activities and outputs (a leading size 0 records none); z_last (K, B, P), x_last
    (K, B, M): the last step's readout input z' and net input x. ``out_bias`` (K, O) (zeros
    without a readout bias).
    """
    T, Bu, R = u.shape
    K, B, O = x_out.shape
    M = y_res.shape[2]
    P = R + O + M
    rec_s = states.shape[0] > 0
    rec_o = outs.shape[0] > 0
    z = np.empty(P, dtype=x_out.dtype)
    xr = np.empty(M, dtype=x_out.dtype)
    yn = np.empty(M, dtype=x_out.dtype)
    o = np.empty(O, dtype=x_out.dtype)
    for k in range(K):
        for b in range(B):
            for i in range(O):
                z[R + i] = x_out[k, b, i]
            for i in range(M):
                z[R + O + i] = y_res[k, b, i]
            bu = b if Bu > 1 else 0
            for t in range(T):
                if t >= closed_from and t > 0:
                    for r in range(R):
                        z[r] = (o[r] - centre[r]) / scale[r]
                else:
                    for r in range(R):
                        z[r] = (u[t, bu, r] - centre[r]) / scale[r]
                reservoir_update(z, R + O, row_ptr, col, val, k * M, gain[k], bias[k], leak, act,
                                 xr, yn)
                if readout_after:
                    for i in range(M):
                        z[R + O + i] = yn[i]
                for i in range(O):
                    acc = x_out.dtype.type(0.0)
                    for j in range(P):
                        acc += w_out[k, i, j] * z[j]
                    o[i] = acc + out_bias[k, i]
                if t == T - 1:
                    for j in range(P):
                        z_last[k, b, j] = z[j]
                    for i in range(M):
                        x_last[k, b, i] = xr[i]
                for i in range(O):
                    z[R + i] = o[i]
                for i in range(M):
                    z[R + O + i] = yn[i]
                if rec_s:
                    for i in range(M):
                        states[t, k, b, i] = yn[i]
                if rec_o:
                    for i in range(O):
                        outs[t, k, b, i] = o[i]
            for i in range(O):
                x_out[k, b, i] = z[R + i]
            for i in range(M):
                y_res[k, b, i] = z[R + O + i]
