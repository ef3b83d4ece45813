"""The episode loop shared by every Python-driven path (gymnasium envs, Atari through the ALE), and
the train-then-evaluate protocol shared by every trial (``train_then_evaluate``).

An environment is wrapped in a small adapter with three methods, so that one loop can run the
Dopamine-style agent interface (``begin_episode`` / ``step`` / ``end_episode``) of both
``agents.sarsa.SarsaAgent`` and ``agents.atari.AtariAgent``:

* ``reset() -> tuple``: start an episode; the agent's ``begin_episode`` arguments;
* ``act(action) -> (reward, terminal, truncated)``: one agent step;
* ``observe() -> tuple``: the agent's ``step`` arguments after the reward (the next state).

The bookkeeping lives here once: an episode cut short by the step budget or by divergence is not
recorded, the budget stops the run between episodes, and progress is reported at most every
``REPORT_SECONDS``.  (The compiled classic-control path, ``trials.loops.run_episodes``, keeps the
same rules inside numba.)
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from trials.config import TrialConfig, TrialResult

__all__ = ["EpisodeEnv", "Progress", "REPORT_SECONDS", "play_episodes", "train_then_evaluate", "training_share"]

Progress = Callable[[int, int, int, int], None]
"""progress(episodes_done, episodes_planned, agent_steps_so_far, step_budget), the budget -1 for none."""


def training_share(episodes_done: int, episodes_planned: int, steps: int, step_budget: int) -> float:
    """How much of training is done, in [0, 1]: of the episodes, or of the step budget where there is one.

    Training ends at whichever comes first, so the larger share is the nearer end. An Atari trial's
    episodes are a cap it rarely reaches (10,000 against about 120 in 1,000,000 frames); by episodes
    alone its progress read 1% at the end and the sweep's ETA was 100 times too long.
    """
    share = episodes_done / max(episodes_planned, 1)
    if step_budget > 0:
        share = max(share, steps / step_budget)
    return min(share, 1.0)


REPORT_SECONDS = 0.5
"""Least wall time between two progress reports (each is one call into the driver's callback)."""


class EpisodeEnv(Protocol):
    def reset(self) -> tuple: ...

    def act(self, action: int) -> tuple[float, bool, bool]: ...

    def observe(self) -> tuple: ...


def _play_one(env: EpisodeEnv, agent: Any, steps: int, budget: int) -> tuple[float, int, bool]:
    """One episode; returns (return, agent steps, cut by the budget)."""
    action = agent.begin_episode(*env.reset())
    ret, t = 0.0, 0
    while True:
        reward, terminal, truncated = env.act(action)
        ret += reward
        t += 1
        if terminal:
            agent.end_episode(reward)
            return ret, t, False
        action = agent.step(reward, *env.observe())
        if truncated or agent.diverged:
            return ret, t, False
        if 0 <= budget <= steps + t:
            return ret, t, True


def play_episodes(
    env: EpisodeEnv, agent: Any, episodes: int, budget: int = -1, progress: Progress | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """Run up to ``episodes`` episodes of ``agent`` on ``env``; returns (returns, lengths, agent steps).

    :param budget: the most agent steps in all (-1 for none). The episode it cuts is not recorded.
    :param progress: called now and then, and once at the end.
    """
    returns: list[float] = []
    lengths: list[int] = []
    steps = 0
    last_report = time.perf_counter()
    for _ in range(episodes):
        ret, t, cut = _play_one(env, agent, steps, budget)
        steps += t
        if cut or agent.diverged:
            break
        returns.append(ret)
        lengths.append(t)
        if progress is not None and time.perf_counter() - last_report > REPORT_SECONDS:
            progress(len(returns), episodes, steps, budget)
            last_report = time.perf_counter()
        if 0 <= budget <= steps:
            break
    if progress is not None:
        progress(len(returns), episodes, steps, budget)
    return np.asarray(returns, dtype=np.float64), np.asarray(lengths, dtype=np.int64), steps


Run = Callable[[int, int, "Progress | None"], tuple[np.ndarray, np.ndarray, int]]
"""run(episodes, step_budget or -1, progress) -> (returns, lengths, agent steps): one phase of episodes."""


def train_then_evaluate(
    run: Run, agent: Any, config: TrialConfig, budget: int, progress: Progress | None, **fields: Any
) -> TrialResult:
    """The trial protocol of every path: train, then evaluate with learning off.

    Trains ``config.episodes`` within ``budget`` agent steps (-1 for none).  Unless the weights
    diverged, then runs ``config.eval_episodes`` with alpha = 0 and the same epsilon.  ``fields``
    are the path's own TrialResult fields (``path``, ``n_features``, ...).
    """
    t0 = time.perf_counter()
    train_r, train_l, train_steps = run(config.episodes, budget, progress)
    diverged = agent.diverged
    eval_r, eval_l, eval_steps = np.zeros(0), np.zeros(0, dtype=np.int64), 0
    if not diverged and config.eval_episodes > 0:
        agent.set_learning(False)
        eval_r, eval_l, eval_steps = run(config.eval_episodes, -1, None)
    return TrialResult(
        config=config,
        outcome="diverged" if diverged else "completed",
        episode_returns=train_r,
        episode_lengths=train_l,
        eval_returns=eval_r,
        eval_lengths=eval_l,
        steps=train_steps + eval_steps,
        seconds=time.perf_counter() - t0,
        diverged_episode=int(train_r.size) if diverged else None,
        **fields,
    )
