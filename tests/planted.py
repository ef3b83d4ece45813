"""Trial results planted in a real store by the report tests, shaped as a sweep logs them."""

from __future__ import annotations

import numpy as np

from trials.config import TrialConfig, TrialResult


def figure2_result(
    config: TrialConfig,
    eval_steps: float | None,
    returns: np.ndarray | None = None,
    length: int = 500,
    extra: dict | None = None,
) -> TrialResult:
    """A Mountain Car / Acrobot trial whose evaluation episodes each take ``eval_steps`` steps; None is a
    diverged trial (stopped, not evaluated).  Training episodes are ``length`` steps long, with return
    ``returns`` (default ``-length`` each); ``extra`` holds the value statistics (``q_min`` ...)."""
    diverged = eval_steps is None
    ev = np.zeros(0) if diverged else np.full(config.eval_episodes, -float(eval_steps))
    return TrialResult(
        config=config,
        outcome="diverged" if diverged else "completed",
        episode_returns=np.full(config.episodes, -float(length)) if returns is None else returns,
        episode_lengths=np.full(config.episodes, length, dtype=np.int64),
        eval_returns=ev,
        eval_lengths=(-ev).astype(np.int64),
        steps=length * config.episodes,
        seconds=1.0,
        path="compiled",
        n_features=810,
        diverged_episode=config.episodes if diverged else None,
        extra=extra or {},
    )
