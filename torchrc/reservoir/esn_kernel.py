"""Native (numba) runs of the general reservoir step: state collection, closed-loop generation.

The same equations as ``torchrc.reservoir.step.esn_step`` (the PyTorch reference), for ``K``
networks x ``B`` states over ``T`` steps in one call, with the fixed rows into the reservoir as
CSR rows padded to multiples of 4 and sorted by length (``torchrc.reservoir.sparse.padded_rows``)
and the output rows dense::

    z      = [u_enc(t), y_O, y]                              u_enc = (u - centre) / scale
    x_i    = sum_p val_p z_col(p)                            (row i, vecmath.row_dot)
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

__all__ = ["activate_", "copy_", "dot4", "ensure_helpers", "reservoir_update", "run_kernel"]


_T64 = 4 * vecmath.TANH_GROUPS  # float64 entries per vtanh_block4 call

# Intrinsics (torchrc.reservoir.vecmath), set by ensure_helpers() before the first compile.
fma = vtanh_block = vtanh_block4 = vexp_wide = vexp_narrow = libm_tanh = libm_exp = row_dot = None


def ensure_helpers() -> None:
    """Make the math intrinsics the kernels call (before their first compile or cache load)."""
    global fma, vtanh_block, vtanh_block4, vexp_wide, vexp_narrow, libm_tanh, libm_exp, row_dot
    if fma is None:
        v = vecmath.intrinsics()
        vtanh_block, vtanh_block4, vexp_wide, vexp_narrow, row_dot = (
            v.vtanh_block, v.vtanh_block4, v.vexp_wide, v.vexp_narrow, v.row_dot)  # fmt: skip
        libm_tanh, libm_exp, fma = v.tanh, v.exp, v.fma


@njit
def activate_(y, act) -> None:
    """``y <- f(y)`` in place: 0 logistic ``1 / (1 + exp(-y))``, 1 ``tanh``, 2 identity; tanh
    in blocks of ``vecmath.vtanh_block4`` / ``vtanh_block`` (float64: inline, within 3 ulp;
    float32: libmvec's expm1; the last ``< block`` entries through libm), the exponentials in
    vector lanes (``torchrc.reservoir.vecmath``)."""
    if act == 2:
        return
    M = y.shape[0]
    i = 0
    L = 32 // y.itemsize
    if act == 1:
        if L == 4:  # float64: TANH_GROUPS vectors per call, then single ones
            while i + _T64 <= M:
                vtanh_block4(y, i)
                i += _T64
        while i + L <= M:
            vtanh_block(y, i)
            i += L
        while i < M:
            y[i] = libm_tanh(y[i])
            i += 1
        return
    one = y.dtype.type(1.0)
    for i in range(M):
        y[i] = -y[i]
    i = 0
    while i + L <= M:
        vexp_wide(y, i)
        i += L
    if i + L // 2 <= M:
        vexp_narrow(y, i)
        i += L // 2
    while i < M:
        y[i] = libm_exp(y[i])
        i += 1
    for i in range(M):
        y[i] = one / (one + y[i])


@njit
def reservoir_update(z, zoff, row_ptr, col, val, order, gain, bias, leak, act, xr, yn):
    """The new reservoir activities of one state: ``yn (M,)`` and net inputs ``xr (M,)``.

    z (P,) the presynaptic vector ``[u_enc, y_O, y]``; the old activities are ``z[zoff:]``;
    one network's rows in the layout of ``torchrc.reservoir.sparse.padded_rows``: ``row_ptr
    (M + 1,)`` uint64 and ``order (M,)`` uint64 its slices (slot ``s`` holding row
    ``order[s]``: unsigned, no negative-index checks), ``col`` uint16/uint32 and ``val`` the
    whole arrays; gain, bias (M,) of this network. A row sums in ``vecmath.row_dot`` (two
    4-lane vector accumulators).
    """
    M = yn.shape[0]
    a = z.dtype.type(leak)
    for s in range(M):
        i = order[s]
        x = row_dot(val, col, z, row_ptr[s], row_ptr[s + 1])
        xr[i] = x
        yn[i] = fma(gain[i], x, bias[i])
    activate_(yn, act)
    if leak != 1.0:
        zy = z[zoff:]  # a view: no per-element wraparound (see run_kernel)
        for i in range(M):
            yo = zy[i]
            yn[i] = fma(a, yn[i] - yo, yo)


@njit
def dot4(w, z):
    """``sum_j w[j] z[j]`` in 4 fused multiply-add chains ``(a0 + a1) + (a2 + a3)``."""
    n = z.shape[0]
    zero = z.dtype.type(0.0)
    a0 = a1 = a2 = a3 = zero
    j = 0
    while j + 4 <= n:
        a0 = fma(w[j], z[j], a0)
        a1 = fma(w[j + 1], z[j + 1], a1)
        a2 = fma(w[j + 2], z[j + 2], a2)
        a3 = fma(w[j + 3], z[j + 3], a3)
        j += 4
    while j < n:
        a0 = fma(w[j], z[j], a0)
        j += 1
    return (a0 + a1) + (a2 + a3)


@njit
def copy_(dst, src) -> None:
    """``dst[:] = src`` as a plain loop (numba's slice assignment costs ~4x as much here)."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@njit
def run_kernel(u, closed_from, centre, scale, row_ptr, col, val, order, w_out, out_bias, gain,
               bias, leak, act, readout_after, feedback, x_out, y_res, states, outs, z_last,
               x_last):  # fmt: skip
    """T steps of K x B states in place.

    u (T, Bu, R) raw inputs (Bu = 1: shared by all states, or B); x_out (K, B, O), y_res
    (K, B, M): the state, updated; states (T, K, B, M) / outs (T, K, B, O): every step's
    reservoir activities and outputs (a leading size 0 records none); z_last (K, B, P), x_last
    (K, B, M): the last step's readout input z' and net input x. ``out_bias`` (K, O) (zeros
    without a readout bias). ``feedback``: the rows read the outputs ``y_O``; without it and
    without an output record the readout runs only where its value is used (the last two
    steps: the last one's ``z_last`` holds the output before it; the step before each
    closed-loop step).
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
    # views, so that the copies are plain contiguous loops (an offset index such as
    # z[R + O + i] keeps numba's negative-index wraparound per element, which LLVM turns
    # into gather/scatter instructions: slow on these CPUs)
    zo, zy = z[R:R + O], z[R + O:]
    for k in range(K):
        # this network's slices (a constant offset index would keep a sign check per access)
        rp, od = row_ptr[k * M:k * M + M + 1], order[k * M:k * M + M]
        gk, bk, wk, obk = gain[k], bias[k], w_out[k], out_bias[k]
        for b in range(B):
            copy_(zo, x_out[k, b])
            copy_(zy, y_res[k, b])
            bu = b if Bu > 1 else 0
            for t in range(T):
                if t >= closed_from and t > 0:
                    for r in range(R):
                        z[r] = (o[r] - centre[r]) / scale[r]
                else:
                    for r in range(R):
                        z[r] = (u[t, bu, r] - centre[r]) / scale[r]
                reservoir_update(z, R + O, rp, col, val, od, gk, bk, leak, act, xr, yn)
                ro = rec_o or feedback or t + 2 >= T or t + 1 >= closed_from
                if readout_after:
                    copy_(zy, yn)
                if ro:
                    for i in range(O):
                        o[i] = dot4(wk[i], z) + obk[i]
                if t == T - 1:
                    copy_(z_last[k, b], z)
                    copy_(x_last[k, b], xr)
                if ro:
                    copy_(zo, o)
                if not readout_after:
                    copy_(zy, yn)
                if rec_s:
                    copy_(states[t, k, b], yn)
                if rec_o:
                    copy_(outs[t, k, b], o)
            copy_(x_out[k, b], zo)
            copy_(y_res[k, b], zy)
