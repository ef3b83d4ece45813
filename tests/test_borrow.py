"""agents.borrow: the same view with a null owner, so that the hot loops carry no reference counting."""

import re
import sys

import numba as nb
import numpy as np

from agents.borrow import borrow, borrow_all
from agents.sarsa import SarsaAgent, choose, end_episode
from features.hashing import Hasher


@nb.njit
def _scale_borrowed(a, k):
    v = borrow(a)
    for i in range(v.shape[0]):
        v[i] *= k
    return v.sum()


def test_a_borrowed_view_reads_and_writes_its_owner_and_leaks_nothing():
    a = np.arange(6.0).reshape(2, 3)[:, 1]  # a strided view: shape and strides are kept
    assert _scale_borrowed(a, 2.0) == 2 * (1.0 + 4.0)
    assert a.tolist() == [2.0, 8.0]
    counts = sys.getrefcount(a), sys.getrefcount(a.base)
    for _ in range(100):
        _scale_borrowed(a, 1.0)
    assert (sys.getrefcount(a), sys.getrefcount(a.base)) == counts


# Two of the learner's kernels, inlined into a loop as trials.loops inlines the learner: numba's pruning
# leaves reference counting in the loop on an owned state, and none on a borrowed one.  choose reads
# the weights and the traces; end_episode writes them, the live list and the status.  (The whole
# ``step`` shows the same, 103 and 0 calls here, but costs about 30 s of compile per loop: these cost 4.)
@nb.njit
def _loop_borrowed(n, agent, k, idx, sgn, q, rng):
    agent = borrow_all(agent)
    idx, sgn, q, rng = borrow(idx), borrow(sgn), borrow(q), borrow(rng)
    for _ in range(n):
        choose(agent, idx, sgn, k, rng, q)
        end_episode(agent, -1.0)


@nb.njit
def _loop_owned(n, agent, k, idx, sgn, q, rng):
    for _ in range(n):
        choose(agent, idx, sgn, k, rng, q)
        end_episode(agent, -1.0)


def _refcount_calls(fn, *args) -> int:
    fn(*args)
    ir = fn.inspect_llvm(fn.signatures[0])
    body = re.search(r"define [^\n]*@_ZN[^\n]*" + fn.__name__ + r"[^\n]*\{\n(.*?)\n\}\n", ir, re.S).group(1)
    return body.count("@NRT_incref") + body.count("@NRT_decref")


def test_a_loop_over_a_borrowed_state_compiles_without_reference_counting():
    def args(agent):
        ids = np.array([1, 5], np.int64)
        agent.begin_episode(ids)
        return 100, agent.state, ids.shape[0], agent.idx, agent.sgn, agent.q, agent.rng  # k: features hashed

    owned, borrowed = (
        SarsaAgent(
            3,
            Hasher("tug_of_war", 50, seed=1),
            2,
            seed=1,
            alpha=0.1,
            gamma=1.0,
            lambda_=0.9,
            epsilon=0.1,
            n_state_features=10,
        )
        for _ in range(2)
    )
    assert _refcount_calls(_loop_owned, *args(owned)) > 0  # what borrowing removes
    assert _refcount_calls(_loop_borrowed, *args(borrowed)) == 0
    # the same arithmetic either way
    for name in ("base", "trace", "trace_g", "live", "slot"):
        np.testing.assert_array_equal(getattr(borrowed.state, name), getattr(owned.state, name))
    assert borrowed.state.status[0] == owned.state.status[0]
