"""A cache hint for the compiled kernels: fetch a line that a later iteration will write.

The per-particle kernels walk short runs of nodes scattered through fields far larger than the
cache, so each run waits for memory; a loop body that long keeps only about two runs' loads in
flight. Issuing the fetch a few runs ahead overlaps those waits (LLVM's ``llvm.prefetch``,
which compiles to PREFETCHW on x86 and PRFM on ARM; it never faults, and changes no result).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

# runs (or ghost nodes) ahead that a loop prefetches: 4 halved a relaxation sweep's time on the
# development machine; 8 and 16 did no better
AHEAD = 4


@intrinsic
def prefetch(typingctx, arr, idx):
    """Hint that ``arr[idx]`` (a 1-D array) will be written soon; no bounds check, no effect
    on values."""
    if not isinstance(arr, types.Array) or arr.ndim != 1 or not isinstance(idx, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        i32 = ir.IntType(32)
        if getattr(ptr.type, "is_opaque", False):
            name = "llvm.prefetch.p0"
        else:  # typed pointers (older LLVM): the intrinsic takes an i8*
            ptr = builder.bitcast(ptr, ir.IntType(8).as_pointer())
            name = "llvm.prefetch.p0i8"
        fnty = ir.FunctionType(ir.VoidType(), [ptr.type, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, name)
        # write, high temporal locality, data cache
        builder.call(fn, [ptr, ir.Constant(i32, 1), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return types.void(arr, idx), codegen
