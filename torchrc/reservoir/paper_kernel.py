"""The paper network's native kernel in numba: one step, or a whole training cycle (BPDC + IP).

The same equations as ``torchrc.reservoir.step`` and ``torchrc.optim`` (see
``torchrc.reservoir.native`` for the layout), with the floating-point operations in the order
of the C kernel this replaces, so that every training run gives the numbers it gave:

* every ``a * b + c`` is one fused multiply-add (``fma``, single rounding);
* a dense dot product over ``P`` runs in ``L = 32 / itemsize`` lanes (8 float32, 4 float64):
  lane ``l`` accumulates ``j = l, l + L, ...`` below ``L * (P // L)``, the remaining ``j`` go
  into lane 0, then the lanes are added in order ``((0 + s_0) + s_1) + ...``;
* a CSR row into the reservoir sums in 4 partial sums ``(a_0 + a_1) + (a_2 + a_3)``;
* a batch of ``B >= 64 / itemsize`` states takes the tiled route: each dense row is one
  sequential ``fma`` chain over the present (nonzero) weights.

Compiled by ``torchrc.jit.njit`` on first use (private cache), one specialisation per dtype.
"""

from __future__ import annotations

import numpy as np

from torchrc.jit import address_intrinsic, njit, numba
from torchrc.reservoir import vecmath

__all__ = ["bpdc_kernel", "cycle_kernel", "ensure_compiled_helpers", "ip_kernel", "online_kernel",
           "online_kernel_at", "settle_kernel", "step_kernel", "LANE", "LANE_SLOTS", "SCALARS",
           "TABLE"]

# Helpers called from the kernels: numba dispatchers made by ensure_compiled_helpers() (numba is
# imported only then), from the plain functions below.
fma = libm_exp = vexp_wide = vexp_narrow = None
_dense_dot = _forward1 = _reservoir_rows = _tiles = _steps = _all_finite = _clip = _sigmoid_of_negated = None
_bpdc_coef = _bpdc_apply = _bpdc_apply_finite = _ip_units = _table_arrays = None
carray = _address = _vdot_lanes = _vsqdot_lanes = None


def ensure_compiled_helpers() -> None:
    """Make the ``fma`` intrinsic and the helper dispatchers (before the first kernel call)."""
    global fma, libm_exp, vexp_wide, vexp_narrow
    global _dense_dot, _forward1, _reservoir_rows, _tiles, _steps, _all_finite, _clip, _sigmoid_of_negated
    global _bpdc_coef, _bpdc_apply, _bpdc_apply_finite, _ip_units, _table_arrays, carray, _address
    global _vdot_lanes, _vsqdot_lanes
    if fma is not None:
        return
    carray, _address = numba().carray, address_intrinsic()
    _vdot_lanes, _vsqdot_lanes = _lane_intrinsic(False), _lane_intrinsic(True)
    v = vecmath.intrinsics()
    fma, libm_exp, vexp_wide, vexp_narrow = v.fma, v.exp, v.vexp_wide, v.vexp_narrow
    _dense_dot = njit(_dense_dot_py).compiled()
    _forward1 = njit(_forward1_py).compiled()
    _reservoir_rows = njit(_reservoir_rows_py).compiled()
    _tiles = njit(_tiles_py).compiled()
    _steps = njit(_steps_py).compiled()
    _all_finite = njit(_all_finite_py).compiled()
    _clip = njit(_clip_py).compiled()
    _sigmoid_of_negated = njit(_sigmoid_of_negated_py).compiled()
    _bpdc_coef = njit(_bpdc_coef_py).compiled()
    _bpdc_apply = njit(_bpdc_apply_py).compiled()
    _bpdc_apply_finite = njit(_bpdc_apply_finite_py).compiled()
    _ip_units = njit(_ip_units_py).compiled()
    _table_arrays = njit(_table_arrays_py).compiled()


def _lane_intrinsic(square: bool):
    """A numba intrinsic ``f(a, b, nv, lanes)``: the per-lane sums of a dense dot product in
    vector registers, ``lanes[l] = fma(a_j, b_j, lanes[l])`` (``fma(a_j * a_j, b_j, ...)`` with
    ``square``) for ``j = l, l + L, ... < nv``, every lane from 0, ``L`` = ``lanes``' length
    (8 float32, 4 float64; ``nv`` a multiple of it). One ``llvm.fma`` vector op per ``L`` terms:
    lane ``l`` sees exactly the operations of the scalar chain ``s_l`` (same roundings), so the
    sums are bitwise those of ``L`` scalar ``fma`` chains. 1-d C-contiguous arrays only."""
    nb = numba()
    from llvmlite import ir
    from numba.core import cgutils

    @nb.extending.intrinsic
    def _lanes(typingctx, a, b, nv, lanes):
        for t in (a, b, lanes):
            if not (isinstance(t, nb.types.Array) and t.ndim == 1 and t.layout == "C"):
                return None
        if a.dtype != b.dtype or a.dtype != lanes.dtype or a.dtype not in (nb.float32,
                                                                           nb.float64):
            return None

        def codegen(context, builder, sig, args):
            f32 = sig.args[0].dtype == nb.float32
            ft = ir.FloatType() if f32 else ir.DoubleType()
            L, size = (8, 4) if f32 else (4, 8)
            vt = ir.VectorType(ft, L)
            pa = context.make_array(sig.args[0])(context, builder, args[0]).data
            pb = context.make_array(sig.args[1])(context, builder, args[1]).data
            pl = context.make_array(sig.args[3])(context, builder, args[3]).data
            vfma = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(vt, [vt, vt, vt]),
                f"llvm.fma.v{L}{'f32' if f32 else 'f64'}")
            acc = cgutils.alloca_once_value(builder, ir.Constant(vt, [0.0] * L))
            n = builder.zext(args[2], ir.IntType(64)) if args[2].type.width < 64 else args[2]
            count = builder.lshr(n, ir.Constant(n.type, 3 if f32 else 2))
            with cgutils.for_range(builder, count) as loop:
                j = builder.mul(loop.index, ir.Constant(loop.index.type, L))
                va = builder.load(builder.bitcast(builder.gep(pa, [j]), vt.as_pointer()),
                                  align=size)
                vb = builder.load(builder.bitcast(builder.gep(pb, [j]), vt.as_pointer()),
                                  align=size)
                if square:
                    va = builder.fmul(va, va)
                builder.store(builder.call(vfma, [va, vb, builder.load(acc)]), acc)
            builder.store(builder.load(acc), builder.bitcast(pl, vt.as_pointer()), align=size)
            return context.get_dummy_value()

        return nb.types.none(a, b, nv, lanes), codegen

    return _lanes


U0, U1, U2, U3, U4, U5, U6, U7, U8 = (np.uint64(v) for v in range(9))


def _dense_dot_py(w, z, P, lanes):
    """sum_j w_j z_j in the lanes of the C compiler's vector loop (8 float32, 4 float64: the
    lane count of ``lanes``, which is scratch here): lane ``l`` accumulates ``j = l, l + L, ...``
    below ``L * (P // L)`` (in vector registers, ``_vdot_lanes``), the remaining ``j`` go into
    lane 0, then the lanes are added in order."""
    zero = z.dtype.type(0.0)
    n = np.uint64(P)
    wide = lanes.shape[0] == 8
    nv = ((n >> U3) << U3) if wide else ((n >> U2) << U2)
    _vdot_lanes(w, z, nv, lanes)
    s0 = lanes[0]
    j = nv
    while j < n:
        s0 = fma(w[j], z[j], s0)
        j += U1
    if wide:
        return ((((((((zero + s0) + lanes[1]) + lanes[2]) + lanes[3]) + lanes[4]) + lanes[5])
                 + lanes[6]) + lanes[7])
    return (((zero + s0) + lanes[1]) + lanes[2]) + lanes[3]


def _forward1_py(w, k, z, out, xr, yr, row_ptr, col, val, gain, bias, O, M, P, lanes):
    """eq. (2)-(4) for network k and one z (P): out (O), xr, yr (M)."""
    for i in range(O):
        out[i] = _dense_dot(w[k, i], z, P, lanes)
    _reservoir_rows(k, z, xr, yr, row_ptr, col, val, gain, bias, M, lanes)


def _reservoir_rows_py(k, z, xr, yr, row_ptr, col, val, gain, bias, M, lanes):
    """eq. (2) of the reservoir rows of network k (CSR) and eq. (4): xr, yr (M) from z."""
    base = k * M
    # iterations per vector of the C compiler's loop: 8 in float32; float64 rows stay scalar
    vf = 8 if lanes.itemsize == 4 else 0  # a compile-time constant: no integer division below
    for i in range(M):
        a0 = z.dtype.type(0.0)
        a1 = a0
        a2 = a0
        a3 = a0
        # unsigned indices: numba then emits no negative-index wraparound in the loops
        p = np.uint64(row_ptr[base + i])
        e = np.uint64(row_ptr[base + i + 1])
        n_vec = 0
        if vf:
            n_it = (e - p) >> U2
            n_vec = (n_it & ~U7) + (U4 if n_it & U7 >= U4 else U0)
        for _ in range(n_vec):  # the C compiler's vectorised part: multiply, then add
            a0 = a0 + val[p] * z[np.uint64(col[p])]
            a1 = a1 + val[p + U1] * z[np.uint64(col[p + U1])]
            a2 = a2 + val[p + U2] * z[np.uint64(col[p + U2])]
            a3 = a3 + val[p + U3] * z[np.uint64(col[p + U3])]
            p += U4
        while p + U3 < e:  # its scalar remainder: fused
            a0 = fma(val[p], z[np.uint64(col[p])], a0)
            a1 = fma(val[p + U1], z[np.uint64(col[p + U1])], a1)
            a2 = fma(val[p + U2], z[np.uint64(col[p + U2])], a2)
            a3 = fma(val[p + U3], z[np.uint64(col[p + U3])], a3)
            p += U4
        while p < e:
            a0 = fma(val[p], z[np.uint64(col[p])], a0)
            p += U1
        xr[i] = (a0 + a1) + (a2 + a3)
    for i in range(M):
        yr[i] = -fma(gain[k, i], xr[i], bias[k, i])
    _sigmoid_of_negated(yr, M, lanes.shape[0])


@njit(nogil=True)
def step_kernel(w, row_ptr, col, val, gain, bias, centre, scale, u, encode, check, x_out, y_src,
                y_off, out, buf, d, has_d, err, lanes_like, k0, k1):  # fmt: skip
    """One step of networks k0..k1-1 x B states (``rc_step``): u (Ku, B, R) (Ku = 1: shared),
    state x_out (K, B, O), y_res = y_src[:, :, y_off:y_off + M] (a state tensor, or the previous
    step's buf); out (K, B, O); buf (K, B, P + 2M) = [z | xr | yr]; with ``has_d`` the error
    ``err = out - d`` (K, B, O) of the targets d (Kd, B, O) (Kd = 1: shared), else err is not
    written.
    ``lanes_like``: a (32 / itemsize,) array of the dtype (the lane count).

    Returns 0, or (with ``check``, before anything is written) 1 if u holds NaN/inf, 2 if d does.
    """
    if check and not _all_finite(u):
        return 1
    if has_d and not _all_finite(d):
        return 2
    lanes = np.zeros_like(lanes_like)
    B, O = x_out.shape[1], x_out.shape[2]
    VL = 64 // w.itemsize
    if B >= VL:
        _tiles(w, row_ptr, col, val, gain, bias, centre, scale, u, encode, x_out, y_src, y_off, out,
               buf, VL, k0, k1)  # fmt: skip
    else:
        _steps(w, row_ptr, col, val, gain, bias, centre, scale, u, encode, x_out, y_src, y_off,
               out, buf, lanes, k0, k1)  # fmt: skip
    if has_d:
        for k in range(k0, k1):
            kd = k if d.shape[0] > 1 else 0
            for b in range(B):
                for i in range(O):
                    err[k, b, i] = out[k, b, i] - d[kd, b, i]
    return 0


def _steps_py(w, row_ptr, col, val, gain, bias, centre, scale, u, encode, x_out, y_src, y_off,
              out, buf, lanes, k0, k1):  # fmt: skip
    """The per-state route (B < VL) of ``step_kernel``."""
    K, B, O = x_out.shape
    M = gain.shape[1]
    R = u.shape[2]
    P = R + O + M
    for k in range(k0, k1):
        ku = k if u.shape[0] > 1 else 0
        for b in range(B):
            zs = buf[k, b]
            for r in range(R):
                zs[r] = (u[ku, b, r] - centre[r]) / scale[r] if encode else u[ku, b, r]
            for i in range(O):
                zs[R + i] = x_out[k, b, i]
            for i in range(M):
                zs[R + O + i] = y_src[k, b, y_off + i]
            _forward1(w, k, zs, out[k, b], zs[P: P + M], zs[P + M:], row_ptr, col, val, gain,
                      bias, O, M, P, lanes)  # fmt: skip


def _all_finite_py(a):
    """Whether every element of the 3-d array ``a`` is finite (any layout, no copy)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            for q in range(a.shape[2]):
                if not np.isfinite(a[i, j, q]):
                    return False
    return True


def _tiles_py(w, row_ptr, col, val, gain, bias, centre, scale, u, encode, x_out, y_src, y_off, out, buf,
              VL, k0, k1):  # fmt: skip
    """The tiled route (B >= VL): per tile of VL states, every weight applied to all of them;
    dense rows as one fma chain over the nonzero weights, CSR rows in 4 partial sums."""
    K, B, O = x_out.shape
    M = gain.shape[1]
    R = u.shape[2]
    P = R + O + M
    zt = np.empty((P, VL), dtype=buf.dtype)
    acc = np.empty((4, VL), dtype=buf.dtype)
    for k in range(k0, k1):
        ku = k if u.shape[0] > 1 else 0
        for b0 in range(0, B, VL):
            nb = min(VL, B - b0)
            for c in range(VL):
                cc = c if c < nb else 0
                zs = buf[k, b0 + cc]
                for r in range(R):
                    zs[r] = (u[ku, b0 + cc, r] - centre[r]) / scale[r] if encode else \
                        u[ku, b0 + cc, r]
                for i in range(O):
                    zs[R + i] = x_out[k, b0 + cc, i]
                for i in range(M):
                    zs[R + O + i] = y_src[k, b0 + cc, y_off + i]
                for j in range(P):
                    zt[j, c] = zs[j]
            for i in range(O):
                for c in range(VL):
                    acc[0, c] = 0.0
                for j in range(P):
                    wij = w[k, i, j]
                    if wij != 0:
                        for c in range(VL):
                            acc[0, c] = fma(wij, zt[j, c], acc[0, c])
                for c in range(nb):
                    out[k, b0 + c, i] = acc[0, c]
            for i in range(M):
                for q in range(4):
                    for c in range(VL):
                        acc[q, c] = 0.0
                p = row_ptr[k * M + i]
                e = row_ptr[k * M + i + 1]
                while p + 3 < e:
                    for q in range(4):
                        v, j = val[p + q], col[p + q]
                        for c in range(VL):
                            acc[q, c] = fma(v, zt[j, c], acc[q, c])
                    p += 4
                while p < e:
                    v, j = val[p], col[p]
                    for c in range(VL):
                        acc[0, c] = fma(v, zt[j, c], acc[0, c])
                    p += 1
                for c in range(nb):
                    buf[k, b0 + c, P + i] = (acc[0, c] + acc[1, c]) + (acc[2, c] + acc[3, c])
            for c in range(nb):  # eq. (4) per state row, as the C kernel's vector loop
                row = buf[k, b0 + c]
                for i in range(M):
                    row[P + M + i] = -fma(gain[k, i], row[P + i], bias[k, i])
                _sigmoid_of_negated(row[P + M:], M, 32 // buf.itemsize)


def _sigmoid_of_negated_py(y, M, L):
    """``y <- 1 / (1 + exp(y))`` for ``y[:M]`` (the negated arguments), the exponentials in the
    C kernel's vector pattern: L lanes, then L / 2, then one at a time."""
    one = y.dtype.type(1.0)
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


def _bpdc_coef_py(w, k, z, e, e_prev, use_prev, pm, R, O, P, alpha, eps, lanes, n_fb, cf):
    """BPDC's coefficients of network k for one presynaptic vector z (P):
    ``cf_i = alpha (g_i / n)``, ``n = eps + sum_j pm_j z_j^2`` (in the lanes of the C compiler's
    loop), ``g = e - W_oo e_prev`` with the weights before the update when ``use_prev`` (its
    first ``n_fb`` terms multiplied, then subtracted, as that loop's vector part)."""
    L = lanes.shape[0]
    nv = (P // L) * L
    _vsqdot_lanes(z, pm[k], np.uint64(nv), lanes)  # lanes[q] = fma(z_j * z_j, pm_j, lanes[q])
    for j in range(nv, P):
        lanes[0] = fma(z[j] * z[j], pm[k, j], lanes[0])
    norm = z.dtype.type(0.0)
    for q in range(L):
        norm += lanes[q]
    norm += eps
    for i in range(O):
        g = e[i]
        if use_prev:
            for s2 in range(n_fb):
                g = g - w[k, i, R + s2] * e_prev[s2]
            for s2 in range(n_fb, O):
                g = fma(-w[k, i, R + s2], e_prev[s2], g)
        cf[i] = alpha * (g / norm)


def _bpdc_apply_py(w, k, m_out, z, cf, O, P):
    """``w_ij <- (w_ij + cf_i z_j) m_ij`` on the output rows of network k."""
    for i in range(O):
        ci = cf[i]
        wi = w[k, i]
        mi = m_out[k, i]
        for j in range(P):
            wi[j] = fma(ci, z[j], wi[j]) * mi[j]


def _bpdc_apply_finite_py(w, k, m_out, z, cf, O, P):
    """``_bpdc_apply``, and whether every updated weight is finite (checked as it is written:
    no second pass over the rows)."""
    ok = True
    for i in range(O):
        ci = cf[i]
        wi = w[k, i]
        mi = m_out[k, i]
        for j in range(P):
            v = fma(ci, z[j], wi[j]) * mi[j]
            wi[j] = v
            ok &= v - v == 0  # False for inf and NaN
    return ok


def _ip_units_py(gain, bias, k, x, y, eta, h, c, inv_mu, amin, amax, bmax):
    """IP on gain and bias of network k from net inputs x and activities y (B, M), the mean over
    the batch: ``q = c + (y - h)^2 / mu``, ``a <- clip(a + eta mean(1/a + x q))``,
    ``b <- clip(b + eta mean(q))`` (with B = 1 no mean is taken)."""
    B, M = x.shape
    one = x.dtype.type(1.0)
    for i in range(M):
        ra = one / gain[k, i]
        tt = y[0, i] - h
        sq = fma(inv_mu * tt, tt, c)
        sqa = fma(x[0, i], sq, ra)
        if B > 1:
            for b in range(1, B):
                tt = y[b, i] - h
                q = fma(inv_mu * tt, tt, c)
                sq += q
                sqa += fma(x[b, i], q, ra)
            nb = x.dtype.type(B)
            sq = sq / nb
            sqa = sqa / nb
        gain[k, i] = _clip(fma(eta, sqa, gain[k, i]), amin, amax)
        bias[k, i] = _clip(fma(eta, sq, bias[k, i]), -bmax, bmax)


@njit(nogil=True)
def bpdc_kernel(w, m_out, pm, buf, P, err, e_prev, use_prev, R, lr, eps, scale, lanes_like):
    """One BPDC update (``torchrc.optim.bpdc.bpdc_update_``, the mean over the B states)
    of the output rows of every network from a kernel step: z = buf[k, b, :P] (the step's
    ``Result``), err, e_prev (K, B, O); eps, scale (K,) float64.
    Returns ``(finite, sq)``: whether the updated rows are finite, and the sum of the squared
    errors ``sum(err**2)`` (float64, in index order; the loss is ``sq / err.size``)."""
    K, B, O = err.shape
    dt = w.dtype
    lanes = np.zeros_like(lanes_like)
    cf = np.empty((B, O), dtype=dt)
    vf = lanes.shape[0]
    n_fb = (O // vf) * vf + (vf // 2 if O % vf >= vf // 2 else 0)
    finite = True
    sq = 0.0
    for k in range(K):
        for b in range(B):
            for i in range(O):
                sq += np.float64(err[k, b, i]) * np.float64(err[k, b, i])
        alpha = dt.type(-(lr * scale[k]) / B)
        for b in range(B):
            _bpdc_coef(w, k, buf[k, b, :P], err[k, b], e_prev[k, b], use_prev, pm, R, O, P,
                       alpha, dt.type(eps[k]), lanes, n_fb, cf[b])  # fmt: skip
        if B == 1:  # (every output row rewritten once: checked as it is written)
            if not _bpdc_apply_finite(w, k, m_out, buf[k, 0, :P], cf[0], O, P):
                finite = False
            continue
        for b in range(B):
            _bpdc_apply(w, k, m_out, buf[k, b, :P], cf[b], O, P)
        for i in range(O):
            for j in range(P):
                if not np.isfinite(w[k, i, j]):
                    finite = False
    return finite, sq


@njit(nogil=True)
def ip_kernel(gain, bias, buf, P, lr, hyper, a_min, a_max, b_max):
    """One IP update (``torchrc.optim.ip.ip_update_``) of every network from a kernel step:
    x = buf[k, :, P:P+M], y = buf[k, :, P+M:]; hyper (K, 4) float64 [lr scale, h, c, 1/mu].
    Returns whether gain and bias are finite."""
    K, M = gain.shape
    dt = gain.dtype
    finite = True
    for k in range(K):
        eta = dt.type(lr * hyper[k, 0])
        _ip_units(gain, bias, k, buf[k, :, P:P + M], buf[k, :, P + M:], eta, dt.type(hyper[k, 1]),
                  dt.type(hyper[k, 2]), dt.type(hyper[k, 3]), dt.type(a_min), dt.type(a_max),
                  dt.type(b_max))  # fmt: skip
        for i in range(M):
            if not (np.isfinite(gain[k, i]) and np.isfinite(bias[k, i])):
                finite = False
    return finite


#: layout of a plan's address table (``online_kernel``): the int64 entries
TABLE = ("w", "m_out", "pm", "row_ptr", "col", "val", "gain", "bias", "centre", "scale",
         "K", "N", "P", "R", "O", "M", "nnz")
#: layout of ``online_kernel``'s float64 scalars
SCALARS = ("lr_b", "lr_i", "a_min", "a_max", "b_max", "use_b", "use_i", "use_prev")


def _table_arrays_py(table, f0):
    """The plan's arrays behind the address table (layout ``TABLE``) as arrays of f0's dtype
    (``col`` and ``row_ptr`` int32): ``(K, N, P, R, O, M, w, m_out, pm, row_ptr, col, val, gain,
    bias, centre, scale)``."""
    i0 = np.int32(0)
    K, N, P, R, O, M, nnz = table[10], table[11], table[12], table[13], table[14], table[15], \
        table[16]
    return (K, N, P, R, O, M,
            carray(_address(table[0], f0), (K, N, P)),
            carray(_address(table[1], f0), (K, O, P)),
            carray(_address(table[2], f0), (K, P)),
            carray(_address(table[3], i0), (K * M + 1,)),
            carray(_address(table[4], i0), (nnz,)),
            carray(_address(table[5], f0), (nnz,)),
            carray(_address(table[6], f0), (K, M)),
            carray(_address(table[7], f0), (K, M)),
            carray(_address(table[8], f0), (R,)),
            carray(_address(table[9], f0), (R,)))


@njit(nogil=True)
def online_kernel(table, u_addr, d_addr, x_out, y_src, y_off, e_prev, out, buf, err, hyper, sc,
                  lanes_like):  # fmt: skip
    """One public online step of every network, batch 1: ``step_kernel`` on the raw input
    u (R,) with the target d (O,) (encoded, both checked; given by the addresses ``u_addr``,
    ``d_addr`` of C-contiguous arrays of the plan's dtype, kept alive by the caller), then ``bpdc_kernel`` and
    ``ip_kernel`` on its result -- the three kernels of ``net.step(u, target=d); bpdc.step();
    ip.step()`` in one call and in that order, so the results are those of the three calls.

    The plan's arrays come as addresses (``table``, layout ``TABLE``: the arrays of
    ``torchrc.reservoir.native.Plan``, which keeps them alive), so a call unboxes a few
    arrays instead of twenty. x_out, y_src, y_off, out, buf, err as in ``step_kernel``
    (B = 1); e_prev (K, 1, O) the previous errors; hyper (K, 6) float64 ``[BPDC lr scale,
    eps, IP lr scale, h, c, 1/mu]``; sc float64 scalars (layout ``SCALARS``; the ``use_*``
    flags 0/1).

    Returns ``(code, sq)``: code 0, or 1 / 2 if u / d holds NaN or inf (nothing written),
    3 if BPDC made the output rows non-finite (IP then not applied), 4 if IP made gain or
    bias non-finite; sq the sum of the squared errors (0.0 without BPDC).
    """
    f0 = lanes_like.dtype.type(0.0)
    K, N, P, R, O, M, w, m_out, pm, row_ptr, col, val, gain, bias, centre, scale = \
        _table_arrays(table, f0)
    u = carray(_address(u_addr, f0), (1, 1, R))
    d = carray(_address(d_addr, f0), (1, 1, O))
    code = step_kernel(w, row_ptr, col, val, gain, bias, centre, scale, u, True, True, x_out,
                       y_src, y_off, out, buf, d, True, err, lanes_like, 0, K)  # fmt: skip
    if code:
        return code, 0.0
    sq = 0.0
    if sc[5] != 0.0:
        use_prev = sc[7] != 0.0
        finite, sq = bpdc_kernel(w, m_out, pm, buf, P, err, e_prev if use_prev else err, use_prev,
                                 R, sc[0], hyper[:, 1], hyper[:, 0], lanes_like)  # fmt: skip
        if not finite:
            return 3, sq
    if sc[6] != 0.0 and not ip_kernel(gain, bias, buf, P, sc[1], hyper[:, 2:], sc[2], sc[3],
                                      sc[4]):  # fmt: skip
        return 4, sq
    return 0, sq


#: layout of a learn lane's int64 table (``online_kernel_at``): for each of the ``LANE_SLOTS``
#: buffer slots the addresses of its ``out`` (K, 1, O), ``arr`` (K, 1, P + 2M) and ``err``
#: (K, 1, O), then these addresses
LANE = ("hyper", "sc", "lanes")
LANE_SLOTS = 3


@njit(nogil=True)
def online_kernel_at(table, lane, u_addr, d_addr, src, dst, has_prev_err, ret_addr, lr_b, lr_i,
                     use_prev, f0):  # fmt: skip
    """``online_kernel`` with every array by address: one int64 table of the plan (``TABLE``),
    one of the caller's buffers (``LANE``), and ints.

    The state is read from buffer slot ``src`` (its ``out`` and ``arr`` as the previous step's
    ``Result``; its ``err`` as ``e(k)`` when ``has_prev_err``) and the step is written into slot
    ``dst`` (``dst != src``); hyper (K, 6) and sc (8,) float64 and the lane-count array as in
    ``online_kernel``; ``lr_b``, ``lr_i`` and ``use_prev`` are written into sc first (its
    ``lr_b``, ``lr_i``, ``use_prev`` entries). The new outputs are also copied to the (K, O)
    array at ``ret_addr`` (unless the code is 1 or 2: nothing written then). f0: a scalar of
    the plan's dtype.

    Returns
    -------
    int
        ``online_kernel``'s code.
    """
    K, P, O, M = table[10], table[12], table[14], table[15]
    W = P + 2 * M
    s3, d3 = 3 * src, 3 * dst
    x_out = carray(_address(lane[s3], f0), (K, 1, O))
    y_src = carray(_address(lane[s3 + 1], f0), (K, 1, W))
    out = carray(_address(lane[d3], f0), (K, 1, O))
    buf = carray(_address(lane[d3 + 1], f0), (K, 1, W))
    err = carray(_address(lane[d3 + 2], f0), (K, 1, O))
    e_prev = carray(_address(lane[s3 + 2], f0), (K, 1, O)) if has_prev_err else err
    t = 3 * LANE_SLOTS
    hyper = carray(_address(lane[t], 0.0), (K, 6))
    sc = carray(_address(lane[t + 1], 0.0), (8,))
    lanes_like = carray(_address(lane[t + 2], f0), (32 // out.itemsize,))
    sc[0], sc[1], sc[7] = lr_b, lr_i, 1.0 if use_prev else 0.0
    code, _ = online_kernel(table, u_addr, d_addr, x_out, y_src, P + M, e_prev, out, buf, err,
                            hyper, sc, lanes_like)  # fmt: skip
    if code == 1 or code == 2:
        return code
    ret = carray(_address(ret_addr, f0), (K, O))
    for k in range(K):
        for i in range(O):
            ret[k, i] = out[k, 0, i]
    return code


@njit(nogil=True)
def settle_kernel(table, out_ptr, out_col, x0, u, steps, out, lanes_like):
    """``Reservoir.predict_sequence`` of ONE raw sample u (R,), every network, without a
    running state: from the fixed start x0 (K, N) = [x_out | x_res] (activities
    ``y = 1 / (1 + exp(-(a x + b)))`` of it), ``steps`` steps on u then one more (the query),
    all on the encoded ``(u - centre) / scale``; the last outputs into out (K, O).

    The plan's arrays come by address (``table``, layout ``TABLE``). The rows into the outputs
    are read live from ``w`` at their present connections only (``out_ptr`` (K*O + 1,),
    ``out_col``: a CSR of the output mask), as one ``fma`` chain per row in 4 partial sums --
    the same sums as the dense rows of ``step_kernel`` but for the order of the additions.

    Returns 0, 1 if u holds NaN or inf (nothing computed), 3 if an output is not finite.
    """
    f0 = lanes_like.dtype.type(0.0)
    K, N, P, R, O, M, w, m_out, pm, row_ptr, col, val, gain, bias, centre, scale = \
        _table_arrays(table, f0)
    for r in range(R):
        if not np.isfinite(u[r]):
            return 1
    lanes = np.zeros_like(lanes_like)
    one = f0 + 1.0
    z = np.empty(P, dtype=lanes.dtype)
    xr = np.empty(M, dtype=lanes.dtype)
    code = 0
    for k in range(K):
        for r in range(R):
            z[r] = (u[r] - centre[r]) / scale[r]
        for i in range(O):
            z[R + i] = x0[k, i]
        y = z[R + O:]
        for i in range(M):
            y[i] = one / (one + np.exp(-(gain[k, i] * x0[k, O + i] + bias[k, i])))
        for _ in range(steps + 1):
            for i in range(O):  # the present connections into output i
                a0 = f0
                a1 = f0
                a2 = f0
                a3 = f0
                p = np.uint64(out_ptr[k * O + i])
                e = np.uint64(out_ptr[k * O + i + 1])
                wi = w[k, i]
                while p + U3 < e:
                    j0, j1 = np.uint64(out_col[p]), np.uint64(out_col[p + U1])
                    j2, j3 = np.uint64(out_col[p + U2]), np.uint64(out_col[p + U3])
                    a0 = fma(wi[j0], z[j0], a0)
                    a1 = fma(wi[j1], z[j1], a1)
                    a2 = fma(wi[j2], z[j2], a2)
                    a3 = fma(wi[j3], z[j3], a3)
                    p += U4
                while p < e:
                    j0 = np.uint64(out_col[p])
                    a0 = fma(wi[j0], z[j0], a0)
                    p += U1
                out[k, i] = (a0 + a1) + (a2 + a3)
            # z still holds y(k): the reservoir rows read it before y(k+1) replaces it
            _reservoir_rows(k, z, xr, xr, row_ptr, col, val, gain, bias, M, lanes)
            for i in range(M):
                y[i] = xr[i]
            for i in range(O):
                z[R + i] = out[k, i]
        for i in range(O):
            if not np.isfinite(out[k, i]):
                code = 3
    return code


def _clip_py(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@njit(nogil=True)
def cycle_kernel(w, m_out, pm, row_ptr, col, val, gain, bias, u, d, has_d, x_out, x_res, y_res,
                 e_prev, has_prev, lr_b, use_b, lr_i, use_i, hyper, a_min, a_max, b_max,
                 feedback, sq, z_last, outs, has_outs, lanes_like, k0, k1):  # fmt: skip
    """T training steps of networks k0..k1-1 (``rc_cycle``), state updated in place; see
    ``torchrc.reservoir.native`` for the arguments and equations."""
    lanes = np.zeros_like(lanes_like)
    T, R = u.shape
    K, O = x_out.shape
    M = y_res.shape[1]
    P = R + O + M
    dt = x_out.dtype
    z = np.empty(P, dtype=dt)
    out = np.empty(O, dtype=dt)
    e = np.empty(O, dtype=dt)
    cf = np.empty(O, dtype=dt)
    xr = np.empty(M, dtype=dt)
    vf = lanes.shape[0]
    n_fb = (O // vf) * vf + (vf // 2 if O % vf >= vf // 2 else 0)
    # squared errors: in float64 the compiler's loop squares pairs (then adds in order) when O > 3
    n_sq = (O // 2) * 2 if x_out.itemsize == 8 and O > 3 else 0
    for k in range(k0, k1):
        yk = y_res[k]
        eps = dt.type(hyper[k, 2])
        h = dt.type(hyper[k, 3])
        c = dt.type(hyper[k, 4])
        inv_mu = dt.type(hyper[k, 5])
        amin, amax, bmax = dt.type(a_min), dt.type(a_max), dt.type(b_max)
        s = 0.0
        for i in range(O):
            z[R + i] = x_out[k, i]
        for i in range(M):
            z[R + O + i] = yk[i]
        for t in range(T):
            for r in range(R):
                z[r] = u[t, r]
            _forward1(w, k, z, out, xr, yk, row_ptr, col, val, gain, bias, O, M, P, lanes)
            if has_outs:
                for i in range(O):
                    outs[t, k, i] = out[i]
            if has_d:
                for i in range(O):
                    e[i] = out[i] - d[t, i]
                    ei = np.float64(e[i])
                    if i < n_sq:  # the C compiler's vectorised part: square, then add
                        s = s + ei * ei
                    else:
                        s = fma(ei, ei, s)
            if use_b and has_d:  # BPDC on the output rows, with the weights before the update
                alpha = dt.type(-(lr_b[t] * hyper[k, 0]))
                use_prev = False
                if feedback:
                    if has_prev[k]:
                        use_prev = True
                _bpdc_coef(w, k, z, e, e_prev[k], use_prev, pm, R, O, P, alpha,
                           eps, lanes, n_fb, cf)  # fmt: skip
                _bpdc_apply(w, k, m_out, z, cf, O, P)
            if use_i:  # IP on gain and bias, with x = xr, y = the new activity
                eta = dt.type(lr_i[t] * hyper[k, 1])
                _ip_units(gain, bias, k, xr.reshape(1, M), yk.reshape(1, M), eta, h, c, inv_mu,
                          amin, amax, bmax)  # fmt: skip
            if t == T - 1:
                for j in range(P):
                    z_last[k, j] = z[j]
            for i in range(O):
                x_out[k, i] = out[i]
                z[R + i] = out[i]
            if has_d:
                for i in range(O):
                    e_prev[k, i] = e[i]
                has_prev[k] = 1
            for i in range(M):
                z[R + O + i] = yk[i]
        for i in range(M):
            x_res[k, i] = xr[i]
        sq[k] = s
