"""Scalar and vector math intrinsics for the reservoir's numba kernels.

* ``fma(a, b, c)``: one fused multiply-add (single rounding);
* ``libm(name)(x)``: the C library's scalar ``exp``/``tanh`` (``expf``/``tanhf`` in float32);
* ``vector(name, wide)(arr, start)``: ``arr[start : start + n] = name(arr[start : start + n])``
  in place, ``n = 8`` float32 / 4 float64 lanes (``wide``) or half that, through glibc's vector
  math library (libmvec, AVX2 variants) when the CPU has AVX2, else lane by lane in libm;
* ``vtanh_block(arr, start)``: ``tanh`` of 4 float64 / 8 float32 entries in place as
  ``t / (t + 2)``, ``t = expm1(2 x)`` (x clipped to +-20, where tanh is +-1 in both precisions;
  NaN stays NaN), through libmvec's AVX2 ``expm1`` (a few ulp; glibc's vector ``tanh`` costs
  twice as much). Not the AVX-512 variants: faster alone, but one 512-bit instruction per
  step lowers the core's clock for all the rest of the kernel (measured: the whole echo-state
  step 28 % slower);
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
    ``row_dot``.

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

    @intrinsic
    def _vtanh_block(typingctx, arr, start):  # arr[start : start + n] = tanh(...) in place
        def codegen(context, builder, sig, args):
            f32 = sig.args[0].dtype == nb.float32
            t = ir.FloatType() if f32 else ir.DoubleType()
            n = 8 if f32 else 4
            vt = ir.VectorType(t, n)
            ary = context.make_array(sig.args[0])(context, builder, args[0])
            vptr = builder.bitcast(builder.gep(ary.data, [args[1]]), vt.as_pointer())
            x = builder.load(vptr, align=4)
            hi, lo = ir.Constant(vt, [20.0] * n), ir.Constant(vt, [-20.0] * n)
            x = builder.select(builder.fcmp_ordered(">", x, hi), hi, x)  # NaN: kept
            x = builder.select(builder.fcmp_ordered("<", x, lo), lo, x)
            x2 = builder.fadd(x, x)
            sname = "expm1f" if f32 else "expm1"
            if mvec:
                name = f"_ZGVdN{n}v_{sname}"
                fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vt, [vt]),
                                                    name)
                e = builder.call(fn, [x2])
            else:
                e = lane_call(builder, sname, x2, vt, t)
            r = builder.fdiv(e, builder.fadd(e, ir.Constant(vt, [2.0] * n)))
            builder.store(r, vptr, align=4)
            return context.get_dummy_value()
        return nb.types.none(arr, start), codegen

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
        vtanh_block=_vtanh_block, row_dot=_row_dot,
        fma=_fma, exp=scalar("exp"), tanh=scalar("tanh"),
        vexp_wide=vector("exp", True), vexp_narrow=vector("exp", False),
        vtanh_wide=vector("tanh", True), vtanh_narrow=vector("tanh", False),
    )
