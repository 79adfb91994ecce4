"""A fused multiply-add for the kernels: fma(a, b, c) = a * b + c rounded once (LLVM's
llvm.fma.f64: one vfmadd on a CPU with FMA, a correctly rounded library call on one
without), so the same floats wherever the kernel was compiled. numba's fastmath
"contract" would let LLVM choose where to fuse, and its choice differed between a kernel
compiled in the process and the same kernel loaded from the cache (core/__init__.py).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c with one rounding (float64)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                            "llvm.fma.f64")
        return builder.call(fn, [context.cast(builder, v, t, types.float64)
                                 for v, t in zip(args, signature.args, strict=True)])

    return sig, codegen
