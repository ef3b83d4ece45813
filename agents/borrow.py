"""``borrow``: an array without its reference-counted owner, for the compiled hot loops.

Why: numba counts references to every array it moves between variables, and its IR-level inlining
(``inline="always"``, how ``agents.sarsa``'s kernels reach the loops) turns each argument of each
inlined kernel into a new variable.  The pruning pass removes most of the resulting inc/decref
pairs, but not those of a kernel with branches and calls inside it: the step kernel's entry alone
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

__all__ = ["borrow", "borrow_all"]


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


def _borrowable(member) -> bool:
    """An array (borrowed), or a value that carries no reference count (passed through as it is)."""
    if isinstance(member, types.Array):
        return True
    if isinstance(member, types.BaseTuple):
        return all(isinstance(x, (types.Number, types.Boolean)) for x in member.types)
    return isinstance(member, (types.Number, types.Boolean))


@intrinsic
def borrow_all(typingctx, tup):
    """The tuple (or NamedTuple) ``tup`` with every array member borrowed, its other members unchanged.

    So a hot loop borrows a whole ``AgentState`` in one call, and a state array added to that NamedTuple is
    borrowed with no edit here.  Only arrays and plain scalars (or tuples of scalars) are accepted: any other
    member could carry a reference count that this would not clear.
    """
    if not isinstance(tup, types.BaseTuple) or not all(_borrowable(x) for x in tup.types):
        return None

    def codegen(context, builder, signature, args):
        value = args[0]
        for i, member in enumerate(signature.args[0].types):
            if isinstance(member, types.Array):
                view = context.make_array(member)(context, builder, value=builder.extract_value(value, i))
                view.meminfo = cgutils.get_null_value(view.meminfo.type)
                view.parent = cgutils.get_null_value(view.parent.type)
                value = builder.insert_value(value, view._getvalue(), i)
        return value

    return tup(tup), codegen
