"""``borrow``: an array without its reference-counted owner, for the compiled hot loops.

Why: numba counts references to every array it moves between variables, and its IR-level inlining
(``inline="always"``, how ``agents.sarsa``'s kernels reach the loops) turns each argument of each
inlined kernel into a new variable.  The pruning pass removes most of the resulting inc/decref
pairs, but not those of a kernel with branches and calls inside it: ``sarsa_act``'s entry alone
kept 11 atomic increfs per step (read off the optimised LLVM IR of ``trials.loops``).

A borrowed array is the same view (data, shape, strides) with a null owner, so every reference
count operation on it is a test of a null pointer, which LLVM removes.  The caller must keep the
owner alive while the borrowed view is used, and the view must not escape: borrow the arguments
of a function, whose caller holds them for the length of the call, never a local array that numba
may free after its last use.
"""

from __future__ import annotations

from numba.core import cgutils, types
from numba.extending import intrinsic

__all__ = ["borrow"]


@intrinsic
def borrow(typingctx, arr):
    """The array ``arr`` with a null owner (see the module docstring for when this is safe)."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, signature, args):
        view = context.make_array(signature.args[0])(context, builder, value=args[0])
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()

    return arr(arr), codegen
