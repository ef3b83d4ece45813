"""The learner's state has one shape: every kernel takes the whole ``AgentState`` and reads its fields by name,
and a hot loop borrows it whole (``agents.borrow.borrow_all``).  These tests pin what that shape promises."""

from __future__ import annotations

import inspect

import numba as nb
import numpy as np
import pytest

import agents.sarsa as sarsa
from agents.borrow import borrow_all
from agents.sarsa import AgentState, make_agent_state
from features.hashing import Hasher
from trials.config import BYTES_PER_WEIGHT

FIELDS = list(AgentState._fields)
ARRAYS = set(FIELDS) - {"settings"}


def _state(n_actions=3, m=17, **kw) -> AgentState:
    return make_agent_state(
        n_actions, Hasher("tug_of_war", m, seed=4), alpha=0.1, gamma=1.0, lambda_=0.9, epsilon=0.0, max_active=5, **kw
    )


@nb.njit
def _borrowed(agent):
    return borrow_all(agent)


def test_borrowing_a_state_keeps_every_field_in_its_place():
    """Each field of the borrowed state is the same memory as the owner's field of that name; a field added to
    AgentState is borrowed with it (the test walks the fields, it does not list them)."""
    agent = _state()
    borrowed = _borrowed(agent)
    assert type(borrowed).__name__ == "AgentState" and borrowed._fields == agent._fields
    for name in FIELDS:
        mine, theirs = getattr(borrowed, name), getattr(agent, name)
        if isinstance(theirs, np.ndarray):
            assert np.shares_memory(mine, theirs) and mine.shape == theirs.shape, name
        else:
            assert mine == theirs, name


def test_a_tuple_holding_a_reference_counted_member_is_not_borrowed():
    """Only arrays and plain scalars: a nested tuple of arrays would keep reference counts that borrowing skips."""
    with pytest.raises(nb.core.errors.TypingError):
        _borrowed((np.zeros(2), (np.zeros(2), np.zeros(2))))


def test_no_public_kernel_takes_the_state_arrays_one_by_one():
    """The shape that made a swapped pair of float64 arrays run silently is gone from the learner's API: the
    public kernels take ``agent`` (or ``settings``), never ``base``, ``trace``, ... positionally."""
    kernels = {n: o.py_func for n, o in vars(sarsa).items() if getattr(o, "py_func", None) is not None}
    public = {n: list(inspect.signature(f).parameters) for n, f in kernels.items() if not n.startswith("_")}
    assert {"update", "learn", "step", "begin_episode", "end_episode", "choose", "q_value"} <= public.keys()
    for name, params in public.items():
        assert not set(params) & ARRAYS, f"{name} takes {params}"


@pytest.mark.parametrize("layout", ["per_action", "shared"])
def test_bytes_per_weight_covers_the_arrays_the_state_keeps_per_weight(layout):
    """``BYTES_PER_WEIGHT`` (the memory check's rate) is at least what a real AgentState allocates per weight of
    its table, read off the arrays themselves, and keeps under 1.25x of it as headroom."""
    agent = _state(layout=layout)
    size = agent.base.shape[0]
    per_weight = sum(
        getattr(agent, name).nbytes / size
        for name in FIELDS
        if isinstance(getattr(agent, name), np.ndarray) and getattr(agent, name).shape == (size,)
    )
    assert per_weight == 40  # base, trace, trace_g (float64) and live, slot (int64)
    assert per_weight <= BYTES_PER_WEIGHT <= 1.25 * per_weight
