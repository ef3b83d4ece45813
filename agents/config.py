"""Trial configuration and result: the contract between the learner and everything that runs it.

A ``TrialConfig`` fully determines a trial: the same config gives the same numbers.  Names follow
the paper (``alpha``, ``lambda_``, ``epsilon``, ``m``, ``hash_seed``) and are the same in the CLI,
the sweep YAML and the MLflow params.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from features.hashing import METHODS

__all__ = ["TrialConfig", "TrialResult", "ConfigError", "derive_seed", "TRACES", "LAYOUTS", "OUTCOMES"]

TRACES = ("accumulating", "replacing")
LAYOUTS = ("per_action", "shared")
OUTCOMES = ("completed", "diverged", "failed")


class ConfigError(ValueError):
    """A trial setting is invalid; ``key`` names it, so that CLIs and sweep files can point at it."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


def derive_seed(*parts: int | str) -> int:
    """A 63-bit seed derived deterministically from ``parts`` (ints or strings), via SeedSequence.

    Used for every seed a trial needs (hash function, agent RNG, environment), so that all of them
    follow from the sweep file's ``seed`` and the trial's key.
    """
    words: list[int] = []
    for p in parts:
        if isinstance(p, str):
            words.extend(p.encode("utf-8"))
            words.append(0x100)  # separator, outside the byte range
        else:
            words.append(int(p) & 0xFFFFFFFFFFFFFFFF)
    state = np.random.SeedSequence(words).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & ((1 << 63) - 1)


@dataclass(frozen=True)
class TrialConfig:
    """One trial of hashed linear SARSA(lambda) (eq. 2 with the features of eq. 3 or 4).

    :param env_id: a gymnasium id.  ``MountainCar-v0`` and ``Acrobot-v1`` run on the compiled fast
        path; any other env with Box observations and Discrete actions runs on the generic path.
    :param hashing: ``none``, ``standard`` (eq. 3), ``tug_of_war`` (eq. 4) or ``dependent_sign``.
    :param m: hash table size.  Under ``layout="per_action"`` each action has its own table of m
        weights (memory = m * n_actions); under ``"shared"`` all actions share one table of m
        weights and the action is part of the hashed key.  Ignored for ``hashing="none"``.
    :param alpha: step size before division by the number of active features (Sec. 4.2.1).
    :param lambda_: trace decay lambda.
    :param gamma: discount.
    :param epsilon: exploration rate of the epsilon-greedy policy.
    :param episodes: training episodes.
    :param eval_episodes: evaluation episodes after training, with alpha = 0 and the same epsilon.
    :param seed: the trial seed; the agent and environment seeds derive from it.
    :param hash_seed: the hash function's seed; derived from ``seed`` when None.
    :param tilings: tile-coding tilings (default per environment).
    :param bins: tiles per dimension, an int or one per dimension (default per environment).
    :param low: tile-coding lower bounds (default: the observation space's, after the env's
        observation transform).
    :param high: tile-coding upper bounds.
    :param traces: ``accumulating`` or ``replacing``.
    :param trace_threshold: 0 (default) keeps every eligibility trace, which is eq. (2)/(5) exactly.
        A value > 0 is an approximation, opt-in: traces whose magnitude falls below it are dropped
        (0.01 is the cut-off of Sutton's tile-coding code, and of this project's results before the
        exact learner), kept to reproduce those results and for the ablation.
    :param layout: ``per_action`` (default) or ``shared``; see ``m``.
    :param max_episode_steps: episode cap (5,000 in the paper).
    :param max_steps: optional budget of agent steps over all training episodes.
    :param max_frames: optional budget of emulator frames over all training episodes (Atari; 5 per step).
    :param protocol: Atari protocol, ``paper`` (frame skip 5, no sticky actions, 18 actions, 18,000-frame
        episodes) or ``machado2018`` (the same with sticky actions 0.25); see ``agents.atari``.
    :param path: ``auto`` (compiled where available), ``compiled`` or ``generic``.
    :param env_kwargs: extra keyword arguments for ``gymnasium.make`` (e.g. ``book_or_nips``).
    """

    env_id: str = "MountainCar-v0"
    hashing: str = "tug_of_war"
    m: int = 1000
    alpha: float = 0.5
    lambda_: float = 0.9
    gamma: float = 1.0
    epsilon: float = 0.0
    episodes: int = 500
    eval_episodes: int = 100
    seed: int = 0
    hash_seed: int | None = None
    tilings: int | None = None
    bins: int | tuple[int, ...] | None = None
    low: tuple[float, ...] | None = None
    high: tuple[float, ...] | None = None
    traces: str = "accumulating"
    trace_threshold: float = 0.0
    layout: str = "per_action"
    max_episode_steps: int = 5000
    max_steps: int | None = None
    max_frames: int | None = None
    protocol: str = "paper"
    path: str = "auto"
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``ConfigError`` naming the first invalid setting."""
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ConfigError("env_id", "must be a non-empty string")
        if self.hashing not in METHODS:
            raise ConfigError("hashing", f"must be one of {', '.join(METHODS)}; got {self.hashing!r}")
        _check_int("m", self.m, 1)
        _check_real("alpha", self.alpha, 0.0)
        _check_real("lambda_", self.lambda_, 0.0, 1.0)
        _check_real("gamma", self.gamma, 0.0, 1.0)
        _check_real("epsilon", self.epsilon, 0.0, 1.0)
        _check_int("episodes", self.episodes, 1)
        _check_int("eval_episodes", self.eval_episodes, 0)
        _check_int("seed", self.seed, 0)
        if self.hash_seed is not None:
            _check_int("hash_seed", self.hash_seed, 0)
        if self.tilings is not None:
            _check_int("tilings", self.tilings, 1)
        if self.bins is not None:
            for b in np.atleast_1d(np.asarray(self.bins, dtype=object)):
                _check_int("bins", b, 2)
        if (self.low is None) != (self.high is None):
            raise ConfigError("low" if self.low is None else "high", "low and high must be given together")
        if self.low is not None and self.high is not None:
            if len(self.low) != len(self.high):
                raise ConfigError("high", f"has {len(self.high)} values but low has {len(self.low)}")
            for lo, hi in zip(self.low, self.high, strict=True):
                if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
                    raise ConfigError("high", f"each bound must be finite with high > low; got [{lo}, {hi}]")
        if self.traces not in TRACES:
            raise ConfigError("traces", f"must be one of {', '.join(TRACES)}; got {self.traces!r}")
        _check_real("trace_threshold", self.trace_threshold, 0.0, 1.0)
        if self.layout not in LAYOUTS:
            raise ConfigError("layout", f"must be one of {', '.join(LAYOUTS)}; got {self.layout!r}")
        _check_int("max_episode_steps", self.max_episode_steps, 1)
        if self.max_steps is not None:
            _check_int("max_steps", self.max_steps, 1)
        if self.max_frames is not None:
            _check_int("max_frames", self.max_frames, 1)
        if self.protocol not in ("paper", "machado2018"):
            raise ConfigError("protocol", f"must be paper or machado2018; got {self.protocol!r}")
        if self.path not in ("auto", "compiled", "generic"):
            raise ConfigError("path", f"must be auto, compiled or generic; got {self.path!r}")

    @property
    def resolved_hash_seed(self) -> int:
        """The hash seed in force: ``hash_seed`` if given, else derived from ``seed``."""
        return int(self.hash_seed) if self.hash_seed is not None else derive_seed(self.seed, "hash")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hash_seed"] = self.resolved_hash_seed
        return d


def _check_int(key: str, value: Any, lo: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ConfigError(key, f"must be an integer; got {value!r}")
    if value < lo:
        raise ConfigError(key, f"must be >= {lo}; got {value}")


def _check_real(key: str, value: Any, lo: float, hi: float | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ConfigError(key, f"must be a number; got {value!r}")
    if not math.isfinite(value) or value < lo or (hi is not None and value > hi):
        bound = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ConfigError(key, f"must be {bound}; got {value}")


@dataclass
class TrialResult:
    """What a trial produced.  ``summary()`` is the JSON object that ``sweep trial --json`` prints.

    ``episode_returns``/``episode_lengths`` hold every training episode that ran (fewer than
    ``config.episodes`` when the trial diverged or hit ``max_steps``); they never contain NaN.
    """

    config: TrialConfig
    outcome: str
    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    eval_returns: np.ndarray
    eval_lengths: np.ndarray
    steps: int
    seconds: float
    path: str
    n_features: int
    diverged_episode: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.seconds if self.seconds > 0 else 0.0

    def final_score(self, last: int = 500) -> float:
        """Mean training return over the last min(``last``, episodes run) episodes (Sec. 4.2.2)."""
        r = self.episode_returns[-last:]
        return float(r.mean()) if r.size else float("nan")

    def summary(self) -> dict[str, Any]:
        c = self.config
        return {
            "env": c.env_id,
            "hashing": c.hashing,
            "m": c.m,
            "seed": c.seed,
            "hash_seed": c.resolved_hash_seed,
            "episodes": int(self.episode_returns.size),
            "steps": int(self.steps),
            "seconds": round(self.seconds, 4),
            "steps_per_second": round(self.steps_per_second, 1),
            "outcome": self.outcome,
            "train_return_last100": _mean_or_none(self.episode_returns[-100:]),
            "final_score": _mean_or_none(self.episode_returns[-500:]),
            "eval_return_mean": _mean_or_none(self.eval_returns),
            "eval_length_mean": _mean_or_none(self.eval_lengths),
            "path": self.path,
            **self.extra,
        }


def _mean_or_none(a: np.ndarray) -> float | None:
    return float(np.mean(a)) if a.size else None
