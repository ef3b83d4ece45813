"""Compiled episode loops for Mountain Car and Acrobot: dynamics, tile coding, hashing and learning
all inside one numba call per chunk of episodes, so there is no per-step Python.

The loop calls exactly the kernels of ``agents.sarsa`` and the dynamics of ``envs.dynamics`` that
the generic gymnasium path uses, in the same order and with the same random stream, so the two paths
give identical episodes for the same seeds (tested).

Evaluation shortcut (exact): with learning off, an episode that drew nothing from the agent's random
stream (epsilon = 0 and no tie broken at random) is a deterministic function of its start state and
the weights, neither of which changed.  The following episodes with the same start state are then
the same episode, so they are recorded as copies of it instead of being run (tested against running
them all).  Any random draw, any learning, or a different start, and every episode runs.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from agents.borrow import borrow, borrow_all
from agents.sarsa import begin_episode, block, end_episode, step
from envs import dynamics
from features.tiles import tile_ids

__all__ = ["run_episodes", "Scratch"]


@nb.njit(cache=True, inline="always")
def _same_start(starts, a, b):
    for d in range(starts.shape[1]):
        if starts[a, d] != starts[b, d]:
            return False
    return True


class Scratch(NamedTuple):
    """The loop's working arrays, owned by ``run_episodes`` for the whole call so that ``_loop`` may borrow them."""

    obs: np.ndarray  # float64[obs_dim]: the observation the tiles are cut from
    ids: np.ndarray  # int64[k]: the active state-feature ids
    idx: np.ndarray  # int64[n_actions * entries]: phi~(s, a) of every action, buckets
    sgn: np.ndarray  # float64[n_actions * entries]: and signs
    q: np.ndarray  # float64[n_actions]: Q(s, .)
    state: np.ndarray  # float64[state_dim]: the environment's state


@nb.njit(cache=True)
def run_episodes(
    env,
    variant,
    starts,
    max_episode_steps,
    step_budget,
    agent,
    tables,
    tiles,
    rng,
    returns,
    lengths,
):
    """Run up to ``starts.shape[0]`` episodes from the given start states; returns (episodes, steps, copied).

    ``copied`` counts the episodes recorded by the evaluation shortcut (module docstring) rather than run.

    Stops early when the agent diverges (the diverging episode is not recorded) or when
    ``step_budget`` (< 0 for none) agent steps have been taken (the cut episode is not recorded).

    Args:
      env: a code of ``envs.dynamics`` (``envs.registry.COMPILED[env_id].code``).
      variant: the dynamics variant (``CompiledEnv.variant``: Acrobot's nips equations when True).
      starts: float64[n, state_dim] start states.
      agent: the ``agents.sarsa.AgentState``.
      tables: the ``agents.sarsa.HashTables``.
      tiles: the ``features.tiles.TileArrays`` (``TileCoder.kernel_args``).
      rng: uint64[1] agent random state.
      returns, lengths: float64[n] / int64[n] outputs.
    """
    n_actions = agent.settings.n_actions
    k = tiles.offsets.shape[1]
    entries = block(agent.settings, k)  # entries of phi~(s, a): k, or k + 1 under the action-bias ablation
    scratch = Scratch(
        obs=np.zeros(tiles.low.shape[0], dtype=np.float64),
        ids=np.zeros(k, dtype=np.int64),
        idx=np.zeros(n_actions * entries, dtype=np.int64),
        sgn=np.zeros(n_actions * entries, dtype=np.float64),
        q=np.zeros(n_actions, dtype=np.float64),
        state=np.zeros(starts.shape[1], dtype=np.float64),
    )
    return _loop(
        env, variant, starts, max_episode_steps, step_budget, agent, tables, tiles, rng, returns, lengths, scratch
    )


@nb.njit(cache=True)
def _loop(env, variant, starts, max_episode_steps, step_budget, agent, tables, tiles, rng, returns, lengths, scratch):
    """``run_episodes`` on borrowed arrays (``agents.borrow``): its caller owns every one of them."""
    agent, tables, tiles, scratch = borrow_all(agent), borrow_all(tables), borrow_all(tiles), borrow_all(scratch)
    starts, rng, returns, lengths = borrow(starts), borrow(rng), borrow(returns), borrow(lengths)
    obs, ids, idx, sgn, q, state = scratch.obs, scratch.ids, scratch.idx, scratch.sgn, scratch.q, scratch.state
    status = agent.status[0]
    k = tiles.offsets.shape[1]
    n = starts.shape[0]
    total = 0
    copied = 0
    ep = 0
    while ep < n:
        state[:] = starts[ep]
        draws_before = rng[0]
        learning_before = status.learning
        dynamics.observe(env, state, obs, True)
        tile_ids(obs, tiles, ids)
        a = begin_episode(agent, tables, ids, k, idx, sgn, q, rng)
        ret = 0.0
        t = 0
        cut = False  # stopped by the step budget: not a finished episode
        while True:
            terminated, r = dynamics.step(env, variant, state, a)
            ret += r
            t += 1
            if terminated:
                end_episode(agent, r)
                break
            dynamics.observe(env, state, obs, False)
            tile_ids(obs, tiles, ids)
            a = step(agent, tables, r, ids, k, idx, sgn, q, rng)
            if t >= max_episode_steps or status.diverged:
                break
            if 0 <= step_budget <= total + t:
                cut = True
                break
        total += t
        if status.diverged or cut:
            return ep, total, copied
        returns[ep] = ret
        lengths[ep] = t
        ep += 1
        if 0 <= step_budget <= total:
            return ep, total, copied
        if not learning_before and rng[0] == draws_before and step_budget < 0:
            # A deterministic episode under frozen weights: its repeats from the same start are copies.
            while ep < n and _same_start(starts, ep, ep - 1):
                returns[ep] = ret
                lengths[ep] = t
                total += t
                copied += 1
                ep += 1
    return n, total, copied
