"""Scalar and vector math intrinsics for the reservoir's numba kernels.

* ``fma(a, b, c)``: one fused multiply-add (single rounding);
* ``libm(name)(x)``: the C library's scalar ``exp``/``tanh`` (``expf``/``tanhf`` in float32);
* ``vector(name, wide)(arr, start)``: ``arr[start : start + n] = name(arr[start : start + n])``
  in place, ``n = 8`` float32 / 4 float64 lanes (``wide``) or half that, through glibc's vector
  math library (libmvec, AVX2 variants) when the CPU has AVX2, else lane by lane in libm;
* ``vtanh_block(arr, start)``: ``tanh`` of 4 float64 / 8 float32 entries in place;
  ``vtanh_block4``: of ``4 * TANH_GROUPS`` float64 entries (the vectors' operations side by side,
  so that their latency chains overlap). float64: inline, no call: ``|x|`` clipped to 20 (tanh
  is 1 there), ``m = expm1(-2|x|) = 2^k (1 + q) - 1`` with ``q = expm1(r)`` a polynomial on
  ``|r| <= ln(2) / 2``, then ``-m / (m + 2)`` below ``|x| = 0.55`` and ``1 - 2 e / (e + 1)``
  (``e = m + 1``) above, one division for both, the sign copied back (-0 stays -0, NaN stays
  NaN); within 3 ulp of the exact value (tests/test_esn_kernel.py), about 30 % faster than
  the libmvec call it replaced. float32: ``t / (t + 2)``, ``t = expm1(2 x)`` (x clipped to
  +-20) through libmvec's AVX2 ``expm1`` (a few ulp). Not the AVX-512 variants: faster alone,
  but one 512-bit instruction per step lowers the core's clock for all the rest of the
  kernel (measured: the whole echo-state step 28 % slower);
* ``row_dot(val, col, z, p, e)``: ``sum_{q = p}^{e - 1} val[q] z[col[q]]`` for a row padded to
  a multiple of 4 entries (``torchrc.reservoir.sparse.padded_rows``) in two 4-lane vector
  accumulators (each ``z`` entry loaded on its own, no gather instruction: gathers are slow on
  the CPUs measured); lane ``l`` of accumulator ``a`` sums the entries ``q = p + 8 j + 4 a + l``,
  the result is ``((A + B)_0 + (A + B)_1) + ((A + B)_2 + (A + B)_3)``. ``col`` is uint16 (two
  indices per 32-bit load: fewer loads, the limit of this loop) or uint32; the sums are the
  same for both.

Made on first use by ``intrinsics`` (numba is imported then); the same code generation for
every kernel that uses them, so results do not depend on which kernel computed them.
"""

from __future__ import annotations

import functools
import sys
from types import SimpleNamespace

from torchrc.jit import numba

__all__ = ["intrinsics"]


# float64 tanh of vtanh_block: tanh|x| = -m / (m + 2), m = expm1(-2 |x|) = 2^k (1 + q) - 1,
# q = expm1(r) = r + r^2 P(r), |r| <= ln(2) / 2 (P: least-squares fit at 400 Chebyshev nodes
# in 50-digit arithmetic, rounded to float64; relative error of the fit 1.1e-18; errors of the
# whole tanh measured in tests/test_esn_kernel.py)
_EXPM1_C = (0.5, 0.1666666666666667, 0.04166666666666661, 0.008333333333326172,
            0.0013888888888922606, 0.00019841269874704156, 2.4801587234888854e-05,
            2.7557255532726743e-06, 2.7557359957636124e-07, 2.5105166777565167e-08,
            2.088592822232938e-09)  # fmt: skip
#: below this |x| tanh is -m / (m + 2), above 1 - 2 e / (e + 1) (e = m + 1)
_TANH_SPLIT = 0.55
_LOG2E = 1.4426950408889634
_LN2_HI, _LN2_LO = 0.6931471803691238, 1.9082149292705877e-10  # fdlibm's split of ln 2
_SHIFT = 6755399441055744.0  # 1.5 * 2^52: y log2(e) + _SHIFT holds round(y log2(e)) in its low bits
#: float64 vectors of 4 per ``vtanh_block4`` call (independent chains side by side)
TANH_GROUPS = 4


@functools.cache
def _libmvec() -> bool:
    import llvmlite.binding as llb

    try:
        llb.load_library_permanently("libmvec.so.1")
        with open("/proc/cpuinfo") as f:
            return " avx2" in f.read()
    except (OSError, RuntimeError):
        return False


@functools.cache
def intrinsics() -> SimpleNamespace:
    """The intrinsics (see the module docstring) as attributes ``fma``, ``exp``, ``tanh``,
    ``vexp_wide``, ``vexp_narrow``, ``vtanh_wide``, ``vtanh_narrow``, ``vtanh_block``,
    ``vtanh_block4``, ``row_dot``.

    Returns
    -------
    types.SimpleNamespace
        numba intrinsics, callable from compiled functions only.
    """
    nb = numba()
    intrinsic = nb.extending.intrinsic
    from llvmlite import ir
    from numba.core import cgutils

    @intrinsic
    def _fma(typingctx, a, b, c):
        def codegen(context, builder, sig, args):
            return builder.fma(*args)
        return a(a, b, c), codegen

    def scalar(fname: str):
        @intrinsic
        def _f(typingctx, x):  # the C library's function, as the C kernel called it
            def codegen(context, builder, sig, args):
                f32 = sig.args[0] == nb.float32
                t = ir.FloatType() if f32 else ir.DoubleType()
                fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(t, [t]),
                                                    fname + "f" if f32 else fname)
                return builder.call(fn, args)
            return x(x), codegen
        return _f

    mvec = _libmvec()

    def vector(fname: str, wide: bool):
        @intrinsic
        def _v(typingctx, arr, start):  # arr[start : start + n] = fname(...) in place
            def codegen(context, builder, sig, args):
                f32 = sig.args[0].dtype == nb.float32
                t = ir.FloatType() if f32 else ir.DoubleType()
                n = (8 if f32 else 4) if wide else (4 if f32 else 2)
                vt = ir.VectorType(t, n)
                ary = context.make_array(sig.args[0])(context, builder, args[0])
                ptr = builder.gep(ary.data, [args[1]])
                vptr = builder.bitcast(ptr, vt.as_pointer())
                v = builder.load(vptr, align=4)
                sname = fname + "f" if f32 else fname
                if mvec:
                    name = ("_ZGVdN%dv_" if wide else "_ZGVbN%dv_") % n + sname
                    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vt, [vt]),
                                                        name)
                    r = builder.call(fn, [v])
                else:
                    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(t, [t]),
                                                        sname)
                    r = v
                    for lane in range(n):
                        r = builder.insert_element(r, builder.call(
                            fn, [builder.extract_element(v, ir.Constant(ir.IntType(32), lane))]),
                            ir.Constant(ir.IntType(32), lane))
                builder.store(r, vptr, align=4)
                return context.get_dummy_value()
            return nb.types.none(arr, start), codegen
        return _v

    def lane_call(builder, fname, v, vt, t):  # fname lane by lane (libm)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(t, [t]), fname)
        r = v
        for lane in range(vt.count):
            idx = ir.Constant(ir.IntType(32), lane)
            r = builder.insert_element(r, builder.call(fn, [builder.extract_element(v, idx)]),
                                       idx)
        return r

    def tanh_f64(builder, xs):  # tanh of 4 x f64 vectors, no call (see the module docstring)
        vt = xs[0].type  # every operation applied to all vectors in turn: independent chains
        i4 = ir.VectorType(ir.IntType(64), 4)  # side by side (one chain alone waits on latency)

        def fn(name, n):
            return cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(vt, [vt] * n), f"llvm.{name}.v4f64")

        fma4, fabs, csign = fn("fma", 3), fn("fabs", 1), fn("copysign", 2)

        def c(v):
            return ir.Constant(vt, [float(v)] * 4)

        def each(f, *vs):
            return [f(*a) for a in zip(*vs)]

        def fma(a, b, k):
            return each(lambda x, y, z: builder.call(fma4, [x, y, z]), a, b, k)

        def horner(t, coef):  # coef[0] + t (coef[1] + t (...)), one rounding per step
            p = [c(coef[-1])] * len(t)
            for k in coef[-2::-1]:
                p = fma(p, t, [c(k)] * len(t))
            return p

        n = len(xs)
        a = each(lambda x: builder.call(fabs, [x]), xs)
        a = each(lambda x: builder.select(builder.fcmp_ordered("<=", x, c(20.0)), x, c(20.0)),
                 a)  # NaN -> 20 (restored at the end)
        y = each(lambda x: builder.fmul(x, c(-2.0)), a)  # tanh(a) = -m / (m + 2), m = expm1(y)
        big = fma(y, [c(_LOG2E)] * n, [c(_SHIFT)] * n)  # k = round(y log2 e) in the low bits
        nk = each(lambda b: builder.fsub(c(_SHIFT), b), big)  # -k
        r = fma(nk, [c(_LN2_HI)] * n, y)  # y = k ln 2 + r, |r| <= ln(2) / 2
        r = fma(nk, [c(_LN2_LO)] * n, r)
        q = fma(each(builder.fmul, r, r), horner(r, _EXPM1_C), r)  # expm1(r)
        two_k = each(lambda b: builder.bitcast(builder.shl(
            builder.add(builder.bitcast(b, i4), ir.Constant(i4, [1023] * 4)),
            ir.Constant(i4, [52] * 4)), vt), big)  # 2^k (-58 <= k <= 0)
        m = fma(two_k, q, each(lambda v: builder.fsub(v, c(1.0)), two_k))  # 2^k (1 + q) - 1
        e = fma(two_k, q, two_k)  # exp(y) = m + 1
        small = each(lambda x: builder.fcmp_ordered("<", x, c(_TANH_SPLIT)), a)
        # small |x|: -m / (m + 2); else 1 - 2 e / (e + 1) (no cancellation in either); one
        # division for both
        num = each(lambda sm, v, w: builder.select(sm, builder.fneg(v), builder.fmul(w, c(-2.0))),
                   small, m, e)
        base = each(lambda sm: builder.select(sm, c(0.0), c(1.0)), small)
        t = each(lambda b0, nu, w: builder.fadd(b0, builder.fdiv(nu, builder.fadd(w, c(1.0)))),
                 base, num, e)
        t = each(lambda v, x: builder.call(csign, [v, x]), t, xs)  # -0 stays -0
        return each(lambda v, x: builder.select(builder.fcmp_unordered("uno", x, x), x, v),
                    t, xs)  # NaN stays NaN

    def tanh_block(f64_groups):
        @intrinsic
        def _vtanh_block(typingctx, arr, start):  # arr[start : start + n] = tanh(...) in place
            def codegen(context, builder, sig, args):
                f32 = sig.args[0].dtype == nb.float32
                t = ir.FloatType() if f32 else ir.DoubleType()
                n = 8 if f32 else 4
                vt = ir.VectorType(t, n)
                ary = context.make_array(sig.args[0])(context, builder, args[0])
                if not f32:
                    ptrs = [builder.bitcast(builder.gep(ary.data, [builder.add(
                        args[1], ir.Constant(args[1].type, 4 * g))]), vt.as_pointer())
                        for g in range(f64_groups)]  # fmt: skip
                    ys = tanh_f64(builder, [builder.load(q, align=4) for q in ptrs])
                    for q, y in zip(ptrs, ys):
                        builder.store(y, q, align=4)
                    return context.get_dummy_value()
                vptr = builder.bitcast(builder.gep(ary.data, [args[1]]), vt.as_pointer())
                x = builder.load(vptr, align=4)
                hi, lo = ir.Constant(vt, [20.0] * n), ir.Constant(vt, [-20.0] * n)
                x = builder.select(builder.fcmp_ordered(">", x, hi), hi, x)  # NaN: kept
                x = builder.select(builder.fcmp_ordered("<", x, lo), lo, x)
                x2 = builder.fadd(x, x)
                if mvec:
                    fn = cgutils.get_or_insert_function(
                        builder.module, ir.FunctionType(vt, [vt]), f"_ZGVdN{n}v_expm1f")
                    e = builder.call(fn, [x2])
                else:
                    e = lane_call(builder, "expm1f", x2, vt, t)
                r = builder.fdiv(e, builder.fadd(e, ir.Constant(vt, [2.0] * n)))
                builder.store(r, vptr, align=4)
                return context.get_dummy_value()
            return nb.types.none(arr, start), codegen
        return _vtanh_block

    @intrinsic
    def _row_dot(typingctx, val, col, z, p, e):  # see the module docstring
        def codegen(context, builder, sig, args):
            ft = context.get_value_type(sig.args[0].dtype)
            v4 = ir.VectorType(ft, 4)
            i64, i32 = ir.IntType(64), ir.IntType(32)
            va, ca, za = (context.make_array(sig.args[k])(context, builder, args[k])
                          for k in range(3))  # fmt: skip
            p0, e0 = args[3], args[4]
            vfma = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(v4, [v4, v4, v4]),
                "llvm.fma.v4" + ("f32" if sig.args[0].dtype == nb.float32 else "f64"))
            zero = ir.Constant(v4, [0.0] * 4)

            def c64(k):
                return ir.Constant(i64, k)

            pairs = sig.args[1].dtype == nb.uint16

            def columns(q):  # col[q : q + 4] as i64
                if not pairs:  # uint32: one load per index
                    return [builder.zext(builder.load(builder.gep(ca.data, [builder.add(q, c64(k))])),
                                         i64) for k in range(4)]  # fmt: skip
                cs = []  # uint16: two indices per 32-bit load (the first in the low half on
                for h in (0, 2):  # a little-endian CPU)
                    pp = builder.bitcast(builder.gep(ca.data, [builder.add(q, c64(h))]),
                                         i32.as_pointer())
                    w = builder.zext(builder.load(pp, align=2), i64)
                    lo, hi = builder.and_(w, c64(0xFFFF)), builder.lshr(w, c64(16))
                    cs += [lo, hi] if sys.byteorder == "little" else [hi, lo]
                return cs

            def group(q, acc):  # acc + val[q : q + 4] * z[col[q : q + 4]]
                vv = builder.load(builder.bitcast(builder.gep(va.data, [q]), v4.as_pointer()),
                                  align=4)
                zv = zero
                for lane, c in enumerate(columns(q)):
                    zv = builder.insert_element(zv, builder.load(builder.gep(za.data, [c])),
                                                ir.Constant(i32, lane))
                return builder.call(vfma, [vv, zv, acc])

            pre = builder.basic_block
            loop = builder.append_basic_block("rowdot.loop")
            tail = builder.append_basic_block("rowdot.tail")
            last = builder.append_basic_block("rowdot.last")
            done = builder.append_basic_block("rowdot.done")
            builder.cbranch(builder.icmp_unsigned("<=", builder.add(p0, c64(8)), e0), loop, tail)
            builder.position_at_end(loop)  # 8 entries per pass, one group per accumulator
            a, b, q = builder.phi(v4), builder.phi(v4), builder.phi(i64)
            a.add_incoming(zero, pre)
            b.add_incoming(zero, pre)
            q.add_incoming(p0, pre)
            a2, b2 = group(q, a), group(builder.add(q, c64(4)), b)
            q2 = builder.add(q, c64(8))
            a.add_incoming(a2, loop)
            b.add_incoming(b2, loop)
            q.add_incoming(q2, loop)
            builder.cbranch(builder.icmp_unsigned("<=", builder.add(q2, c64(8)), e0), loop, tail)
            builder.position_at_end(tail)  # 0 or 4 entries left
            ta, tb, tq = builder.phi(v4), builder.phi(v4), builder.phi(i64)
            for phi, x0, x1 in ((ta, zero, a2), (tb, zero, b2), (tq, p0, q2)):
                phi.add_incoming(x0, pre)
                phi.add_incoming(x1, loop)
            builder.cbranch(builder.icmp_unsigned("<", tq, e0), last, done)
            builder.position_at_end(last)
            la = group(tq, ta)
            builder.branch(done)
            builder.position_at_end(done)
            fa = builder.phi(v4)
            fa.add_incoming(ta, tail)
            fa.add_incoming(la, last)
            s = builder.fadd(fa, tb)
            ex = [builder.extract_element(s, ir.Constant(i32, lane)) for lane in range(4)]
            return builder.fadd(builder.fadd(ex[0], ex[1]), builder.fadd(ex[2], ex[3]))
        return val.dtype(val, col, z, p, e), codegen

    return SimpleNamespace(
        vtanh_block=tanh_block(1), vtanh_block4=tanh_block(TANH_GROUPS), row_dot=_row_dot,
        fma=_fma, exp=scalar("exp"), tanh=scalar("tanh"),
        vexp_wide=vector("exp", True), vexp_narrow=vector("exp", False),
        vtanh_wide=vector("tanh", True), vtanh_narrow=vector("tanh", False),
    )
