"""Compiled episode loops for Mountain Car and Acrobot: dynamics, tile coding, hashing and learning
all inside one numba call per chunk of episodes, so there is no per-step Python.

The loop calls exactly the kernels of ``agents.sarsa`` and the dynamics of ``agents.dynamics`` that
the generic gymnasium path uses, in the same order and with the same random stream, so the two paths
give identical episodes for the same seeds (tested).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from agents import dynamics
from agents.sarsa import I_DIVERGED, begin_episode, end_episode, step
from features.tiles import tile_ids

__all__ = ["MOUNTAIN_CAR", "ACROBOT", "run_episodes"]

MOUNTAIN_CAR = 0
ACROBOT = 1


@nb.njit(cache=True, inline="always")
def _env_step(env, nips, state, action):
    if env == MOUNTAIN_CAR:
        terminated = dynamics.mountain_car_step(state, action)
        return terminated, dynamics.mountain_car_reward(terminated)
    terminated = dynamics.acrobot_step(state, action, nips)
    return terminated, dynamics.acrobot_reward(terminated)


@nb.njit(cache=True, inline="always")
def _observe(env, state, obs, fresh):
    if env == MOUNTAIN_CAR:
        dynamics.mountain_car_observe(state, obs)
    elif fresh:
        # gymnasium's reset state is float32, observed with numpy's float32 sin/cos
        dynamics.acrobot_observe_reset(state, obs)
    else:
        dynamics.acrobot_observe(state, obs)


@nb.njit(cache=True)
def run_episodes(
    env, nips, starts, max_episode_steps, step_budget,
    agent, hsh, tiles, rng, returns, lengths,
):
    """Run up to ``starts.shape[0]`` episodes from the given start states; returns (episodes, steps).

    Stops early when the agent diverges (the diverging episode is not recorded) or when
    ``step_budget`` (< 0 for none) agent steps have been taken (the cut episode is not recorded).

    Args:
      env: MOUNTAIN_CAR or ACROBOT.
      nips: Acrobot dynamics of Sutton 1996 (True) or the book's (False).
      starts: float64[n, state_dim] start states.
      agent: the tuple from ``agents.sarsa.make_agent_state``.
      hsh: the hash tuple from ``agents.sarsa.tabulate``.
      tiles: the tuple ``TileCoder.kernel_args``.
      rng: uint64[1] agent random state.
      returns, lengths: float64[n] / int64[n] outputs.
    """
    low, high, inv_width, offsets, strides, bins = tiles
    k = offsets.shape[0]
    n_actions = agent[5][3]
    obs = np.zeros(low.shape[0], dtype=np.float64)
    ids = np.zeros(k, dtype=np.int64)
    idx = np.zeros((n_actions, k), dtype=np.int64)
    sgn = np.zeros((n_actions, k), dtype=np.float64)
    q = np.zeros(n_actions, dtype=np.float64)
    cur_idx = np.zeros(k, dtype=np.int64)
    cur_sgn = np.zeros(k, dtype=np.float64)
    state = np.zeros(starts.shape[1], dtype=np.float64)
    total = 0
    for ep in range(starts.shape[0]):
        state[:] = starts[ep]
        _observe(env, state, obs, True)
        tile_ids(obs, low, high, inv_width, offsets, strides, bins, ids)
        a = begin_episode(agent, hsh, ids, k, idx, sgn, q, cur_idx, cur_sgn, rng)
        ret = 0.0
        t = 0
        while True:
            terminated, r = _env_step(env, nips, state, a)
            ret += r
            t += 1
            if terminated:
                end_episode(agent, r, cur_idx, cur_sgn)
                break
            _observe(env, state, obs, False)
            tile_ids(obs, low, high, inv_width, offsets, strides, bins, ids)
            a = step(agent, hsh, r, ids, k, idx, sgn, q, cur_idx, cur_sgn, rng)
            if t >= max_episode_steps or agent[5][I_DIVERGED] != 0:
                break
            if step_budget >= 0 and total + t >= step_budget:
                break
        total += t
        if agent[5][I_DIVERGED] != 0 or (step_budget >= 0 and total >= step_budget and t < max_episode_steps
                                          and not terminated):
            return ep, total
        returns[ep] = ret
        lengths[ep] = t
        if step_budget >= 0 and total >= step_budget:
            return ep + 1, total
    return starts.shape[0], total
