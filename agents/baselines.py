"""Reference levels for the figures: the uniformly random policy (Figure 2's "random agent")."""

from __future__ import annotations

import numba as nb
import numpy as np

from agents import dynamics
from agents.config import derive_seed
from agents.loops import ACROBOT, MOUNTAIN_CAR
from agents.sarsa import rand_below

__all__ = ["random_agent_lengths"]


@nb.njit(cache=True)
def _random_episodes(env, nips, starts, n_actions, cap, rng, lengths):
    state = np.zeros(starts.shape[1])
    for ep in range(starts.shape[0]):
        state[:] = starts[ep]
        t = 0
        while t < cap:
            a = rand_below(rng, n_actions)
            t += 1
            if env == MOUNTAIN_CAR:
                done = dynamics.mountain_car_step(state, a)
            else:
                done = dynamics.acrobot_step(state, a, nips)
            if done:
                break
        lengths[ep] = t


def random_agent_lengths(env_id: str, episodes: int = 500, max_episode_steps: int = 5000, seed: int = 0,
                         book_or_nips: str = "book") -> np.ndarray:
    """Episode lengths (steps to goal, capped) of the uniformly random policy on Mountain Car or Acrobot.

    ``book_or_nips`` is Acrobot's dynamics, ``book`` by default as in ``agents.envs``.
    """
    if book_or_nips not in ("book", "nips"):
        raise ValueError(f"book_or_nips must be 'book' or 'nips'; got {book_or_nips!r}")
    if env_id == "MountainCar-v0":
        env, starts = MOUNTAIN_CAR, np.tile(np.asarray(dynamics.MOUNTAIN_CAR_START, dtype=np.float64), (episodes, 1))
    elif env_id == "Acrobot-v1":
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(derive_seed(seed, "env"))))
        env, starts = ACROBOT, dynamics.acrobot_initial_states(rng, episodes)
    else:
        raise ValueError(f"no random-agent reference for {env_id}")
    lengths = np.zeros(episodes, dtype=np.int64)
    agent_rng = np.array([derive_seed(seed, "random-agent")], dtype=np.uint64)
    _random_episodes(env, book_or_nips == "nips", starts, 3, max_episode_steps, agent_rng, lengths)
    return lengths
