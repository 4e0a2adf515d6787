"""Scalar and vector math intrinsics for the reservoir's numba kernels.

* ``fma(a, b, c)``: one fused multiply-add (single rounding);
* ``libm(name)(x)``: the C library's scalar ``exp``/``tanh`` (``expf``/``tanhf`` in float32);
* ``vector(name, wide)(arr, start)``: ``arr[start : start + n] = name(arr[start : start + n])``
  in place, ``n = 8`` float32 / 4 float64 lanes (``wide``) or half that, through glibc's vector
  math library (libmvec, AVX2 variants) when the CPU has AVX2, else lane by lane in libm.

Made on first use by ``intrinsics`` (numba is imported then); the same code generation for
every kernel that uses them, so results do not depend on which kernel computed them.
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

from torchrc.jit import numba

__all__ = ["intrinsics"]


@functools.cache
def intrinsics() -> SimpleNamespace:
    """The intrinsics (see the module docstring) as attributes ``fma``, ``exp``, ``tanh``,
    ``vexp_wide``, ``vexp_narrow``, ``vtanh_wide``, ``vtanh_narrow``.

    Returns
    -------
    types.SimpleNamespace
        numba intrinsics, callable from compiled functions only.
    """
    nb = numba()
    intrinsic = nb.extending.intrinsic
    import llvmlite.binding as llb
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

    try:
        llb.load_library_permanently("libmvec.so.1")
        with open("/proc/cpuinfo") as f:
            mvec = " avx2" in f.read()
    except (OSError, RuntimeError):
        mvec = False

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

    return SimpleNamespace(
        fma=_fma, exp=scalar("exp"), tanh=scalar("tanh"),
        vexp_wide=vector("exp", True), vexp_narrow=vector("exp", False),
        vtanh_wide=vector("tanh", True), vtanh_narrow=vector("tanh", False),
    )
