"""Environments as the paper runs them (Sec. 4.2.1): what to build, how to observe, what to tile.

* ``MountainCar-v0``: gymnasium's dynamics, with the paper's fixed start state (position -0.5,
  velocity 0) instead of gymnasium's uniform start, "to reduce the variance in our results".
  10 tilings of 9 x 9 over (position, velocity).
* ``Acrobot-v1``: gymnasium's dynamics with ``book_or_nips="book"`` by default (gymnasium's own
  default).  The paper takes "the standard environment dynamics [22]", [22] being Sutton (1996,
  NIPS), whose printed equations lack a term of the book's.  Gymnasium's ``AcrobotEnv`` docstring
  (gymnasium 1.4, ``gymnasium/envs/classic_control/acrobot.py``) says: "R. Sutton confirmed in
  personal correspondence that the experimental results shown in the paper and the book were
  generated with the equations shown in the book."  So the book's equations are the standard
  dynamics.  ``env_kwargs={"book_or_nips": "nips"}`` keeps the paper's printed equations as an
  option (this project's default before).  Tiles are over (theta1, theta2, dtheta1, dtheta2),
  recovered from gymnasium's (cos, sin) observation with atan2.  48 tilings of 6^4.
* Anything else with a 1-D Box observation and Discrete actions runs on the generic path, tiled over
  the observation space's bounds (or explicit ``low``/``high``), 8 tilings of 8 bins by default.

Episodes are capped at ``max_episode_steps`` (5,000 in the paper) by gymnasium's TimeLimit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from agents import dynamics
from agents.config import ConfigError, TrialConfig
from agents.loops import ACROBOT, MOUNTAIN_CAR

__all__ = ["EnvSpec", "env_spec", "make_env", "is_known_env"]


@dataclass(frozen=True)
class EnvSpec:
    """How one environment id is run: tiling defaults, bounds, observation transform, fast path."""

    env_id: str
    n_actions: int
    low: np.ndarray
    high: np.ndarray
    tilings: int
    bins: int
    compiled: int | None  # MOUNTAIN_CAR, ACROBOT or None (generic path only)
    transform: Callable[[np.ndarray], np.ndarray] | None
    fixed_start: tuple[float, ...] | None
    env_kwargs: dict


def _acrobot_transform(obs: np.ndarray) -> np.ndarray:
    out = np.empty(4, dtype=np.float64)
    dynamics.acrobot_angles(np.asarray(obs, dtype=np.float64), out)
    return out


_SPECIAL = {
    "MountainCar-v0": dict(
        tilings=10, bins=9, compiled=MOUNTAIN_CAR, transform=None,
        fixed_start=dynamics.MOUNTAIN_CAR_START, kwargs={},
        low=dynamics.MOUNTAIN_CAR_LOW, high=dynamics.MOUNTAIN_CAR_HIGH,
    ),
    "Acrobot-v1": dict(
        tilings=48, bins=6, compiled=ACROBOT, transform=_acrobot_transform,
        fixed_start=None, kwargs={"book_or_nips": "book"},
        low=dynamics.ACROBOT_LOW, high=dynamics.ACROBOT_HIGH,
    ),
}
GENERIC_TILINGS = 8
GENERIC_BINS = 8


def is_known_env(env_id: str) -> bool:
    """True if gymnasium's registry knows ``env_id``."""
    return env_id in gym.envs.registry


def env_spec(config: TrialConfig) -> EnvSpec:
    """Resolve how ``config.env_id`` is run; raises ConfigError for unknown or unsupported envs."""
    env_id = config.env_id
    if not is_known_env(env_id):
        close = [k for k in gym.envs.registry if k.lower().startswith(env_id.split("-")[0].lower()[:4])][:5]
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ConfigError("env_id", f"unknown gymnasium environment {env_id!r}{hint}")
    special = _SPECIAL.get(env_id)
    if special is not None:
        unknown = set(config.env_kwargs) - set(special["kwargs"])
        if unknown:
            raise ConfigError("env_kwargs", f"{env_id} takes only {sorted(special['kwargs'])}; got {sorted(unknown)}")
        kwargs = {**special["kwargs"], **config.env_kwargs}
        if special["compiled"] == ACROBOT and kwargs["book_or_nips"] not in ("book", "nips"):
            raise ConfigError("env_kwargs", f"book_or_nips must be 'book' or 'nips'; got {kwargs['book_or_nips']!r}")
        return EnvSpec(env_id, 3, np.asarray(special["low"], float), np.asarray(special["high"], float),
                       special["tilings"], special["bins"], special["compiled"], special["transform"],
                       special["fixed_start"], kwargs)
    env = gym.make(env_id, **config.env_kwargs)
    try:
        obs_space, act_space = env.observation_space, env.action_space
    finally:
        env.close()
    if not isinstance(act_space, gym.spaces.Discrete):
        raise ConfigError("env_id", f"{env_id} has {type(act_space).__name__} actions; SARSA needs Discrete")
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise ConfigError("env_id", f"{env_id} needs a 1-D Box observation space for tile coding")
    return EnvSpec(env_id, int(act_space.n), np.asarray(obs_space.low, float), np.asarray(obs_space.high, float),
                   GENERIC_TILINGS, GENERIC_BINS, None, None, None, dict(config.env_kwargs))


def make_env(spec: EnvSpec, max_episode_steps: int) -> gym.Env:
    """A gymnasium env for the generic path, capped at ``max_episode_steps``."""
    if spec.compiled is None:
        return gym.make(spec.env_id, max_episode_steps=max_episode_steps, **spec.env_kwargs)
    env = gym.make(spec.env_id, max_episode_steps=max_episode_steps)
    # Acrobot's book_or_nips is a class attribute in gymnasium, not a constructor argument.
    for key, value in spec.env_kwargs.items():
        setattr(env.unwrapped, key, value)
    return env


def reset(env: gym.Env, spec: EnvSpec, seed: int | None) -> np.ndarray:
    """Reset (seeding on the first episode only) and apply the fixed start and observation transform."""
    obs, _ = env.reset(seed=seed)
    if spec.fixed_start is not None:
        env.unwrapped.state = np.array(spec.fixed_start, dtype=np.float64)
        obs = np.array(env.unwrapped.state, dtype=np.float32)
    return observe(spec, obs)


def observe(spec: EnvSpec, obs: np.ndarray) -> np.ndarray:
    """The vector that is tiled: the observation, through the env's transform if it has one."""
    return spec.transform(obs) if spec.transform is not None else np.asarray(obs, dtype=np.float64)
