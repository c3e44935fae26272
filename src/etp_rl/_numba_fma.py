"""Fused multiply-add for numba kernels that must round as torch's and BLAS's CPU kernels do.

torch's CPU kernels (``vector_norm``, ``cdist``, ``addcmul``) and OpenBLAS's ``ddot`` are compiled with FMA
contraction: ``a * b + c`` is rounded once. A numba kernel that writes ``a * b + c`` rounds twice and differs in
the last bit in a few percent of cases, enough to move a nearest-node choice or a texel edge. ``fma32`` /
``fma64`` emit ``llvm.fma`` (one rounding, a hardware FMA on x86-64 with FMA3), and ``norm32`` is torch's
float32 Euclidean norm of a short vector (an fma chain, then ``sqrt``). Used by the renderer, the topological
map, the nearest-viewpoint search and FastDTW; each has a bit-equality test against the code it matches.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["fma32", "fma64", "norm32"]


def _fma_intrinsic(nb_type, ir_type):
    def typer(typingctx, a, b, c):
        sig = nb_type(nb_type, nb_type, nb_type)

        def codegen(context, builder, signature, args):
            fn = builder.module.declare_intrinsic("llvm.fma", [ir_type], ir.FunctionType(ir_type, [ir_type] * 3))
            return builder.call(fn, args)

        return sig, codegen

    return intrinsic(typer)


fma32 = _fma_intrinsic(types.float32, ir.FloatType())
fma32.__doc__ = "float32 ``a * b + c`` with one rounding (``llvm.fma``)."
fma64 = _fma_intrinsic(types.float64, ir.DoubleType())
fma64.__doc__ = "float64 ``a * b + c`` with one rounding (``llvm.fma``)."


@numba.njit(cache=True, nogil=True, inline="always")
def norm32(x, y, z):
    """‖(x, y, z)‖ in float32 exactly as torch's CPU ``vector_norm`` / ``cdist`` (p=2, no matmul): the squares
    summed by an fma chain from the first coordinate, then ``sqrt``. Pass ``z = 0`` for a 2-vector."""
    acc = fma32(np.float32(y), np.float32(y), np.float32(x) * np.float32(x))
    acc = fma32(np.float32(z), np.float32(z), acc)
    return np.float32(np.sqrt(acc))
