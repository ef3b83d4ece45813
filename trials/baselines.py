"""Reference levels for the figures: the uniformly random policy (Figure 2's "random agent", and the
random play that the Atari learning curves are read against)."""

from __future__ import annotations

import numba as nb
import numpy as np

from agents.sarsa import rand_below
from envs import dynamics
from envs.registry import COMPILED
from trials.config import derive_seed

__all__ = ["random_agent_lengths", "random_agent_atari"]


@nb.njit(cache=True)
def _random_episodes(env, variant, starts, n_actions, cap, rng, lengths):
    state = np.zeros(starts.shape[1])
    for ep in range(starts.shape[0]):
        state[:] = starts[ep]
        t = 0
        while t < cap:
            a = rand_below(rng, n_actions)
            t += 1
            done, _ = dynamics.step(env, variant, state, a)
            if done:
                break
        lengths[ep] = t


def random_agent_lengths(
    env_id: str, episodes: int = 500, max_episode_steps: int = 5000, seed: int = 0, book_or_nips: str = "book"
) -> np.ndarray:
    """Episode lengths (steps to goal, capped) of the uniformly random policy on a compiled environment.

    ``env_id`` is a key of ``envs.registry.COMPILED``: Mountain Car, Acrobot-v1 or AcrobotBook-v0 (the
    book's Acrobot: 1,998.7 steps on average over 200 episodes at the 5,000 cap, seed 0; docs/acrobot.md).
    ``book_or_nips`` is Acrobot-v1's dynamics, ``book`` by default as in ``envs.registry``; the other
    environments have no such choice and ignore it.
    """
    if book_or_nips not in ("book", "nips"):
        raise ValueError(f"book_or_nips must be 'book' or 'nips'; got {book_or_nips!r}")
    env = COMPILED.get(env_id)
    if env is None:
        raise ValueError(f"no random-agent reference for {env_id}")
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(derive_seed(seed, "env"))))
    starts = env.starts(rng, episodes)
    lengths = np.zeros(episodes, dtype=np.int64)
    agent_rng = np.array([derive_seed(seed, "random-agent")], dtype=np.uint64)
    variant = env.variant({**env.kwargs, "book_or_nips": book_or_nips} if "book_or_nips" in env.kwargs else env.kwargs)
    _random_episodes(env.code, variant, starts, 3, max_episode_steps, agent_rng, lengths)
    return lengths


def random_agent_atari(
    env_id: str, episodes: int, protocol: str = "paper", seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Scores and lengths (agent steps) of ``episodes`` episodes of uniformly random play on an ``ALE/...`` game.

    The agent's protocol (``envs.ale_protocols.PROTOCOLS``: frame skip, sticky actions, the episode cap)
    and its full 18-action set; each agent step draws an action uniformly.  The emulator and the action
    stream are seeded from ``seed`` alone, so a report draws the same random play every time.
    """
    from envs.ale import make_ale  # ale-py only when an Atari reference is asked for

    ale = make_ale(env_id, protocol, derive_seed(seed, "env"))
    actions = ale.getLegalActionSet()
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(derive_seed(seed, "random-agent"))))
    scores = np.zeros(episodes)
    lengths = np.zeros(episodes, dtype=np.int64)
    for ep in range(episodes):
        ale.reset_game()
        total, t = 0.0, 0
        while not (ale.game_over(with_truncation=False) or ale.game_truncated()):
            total += ale.act(actions[rng.integers(len(actions))])
            t += 1
        scores[ep], lengths[ep] = total, t
    return scores, lengths
