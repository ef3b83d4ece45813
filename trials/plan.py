"""A trial resolved once: everything a ``TrialConfig`` means before it runs, in one ``TrialPlan``.

``plan_trial(config)`` resolves the environment (its spec, or the Atari game), the feature map (tile
coding's tilings, bins and bounds, with the environment's defaults, or Atari's colour patterns), the
hashing (method, m, seed; under ``none`` m is the number of keys, the full vector), the table size, the
number of actions, whether h and xi are tabulated, and which loop runs the trial.  It raises
``ConfigError``, naming the setting at fault, for a config that cannot run.

Everything that needs one of these reads it from the plan, so that each rule has one home:
``trials.trial.run_trial`` and the Atari trial (``trials.atari``), the memory check of sweep files and
``sweep trial`` (``sweep.spec.check_memory``), Figure 1's replays (``experiments.bias``) and ``sweep
bias``.  The sizes themselves come from ``agents.table``, the rules the agents allocate by.

This module imports nothing heavy (no numba, gymnasium or ALE): ``plan_trial`` imports the environment
registry, or the ALE's ROM list, only when it resolves a config.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from agents.table import hashed_keys, table_size, tabulated_keys
from envs.ale_protocols import ATARI_ACTIONS, is_atari
from features.methods import MERSENNE_P
from trials.config import ConfigError, TrialConfig

if TYPE_CHECKING:
    from envs.registry import EnvSpec

__all__ = ["TrialPlan", "plan_trial", "LOOPS", "FEATURE_KINDS", "MAX_FEATURE_ID"]

LOOPS = ("compiled", "generic", "atari")
FEATURE_KINDS = ("tiles", "atari")
"""``tiles``: tile coding of an observation vector; ``atari``: colour patterns of an ``ALE/...`` screen."""
MAX_FEATURE_ID = MERSENNE_P - 1
"""The largest key a trial may hash: the hash families take keys below their prime, 2^61 - 1
(``features.hashing``), and the compiled kernels hold ids in int64."""


@dataclass(frozen=True)
class TrialPlan:
    """One trial, resolved: what it runs on, how it sees and hashes, how big its table is, which loop runs it.

    :param config: the config it resolves (the learning settings: alpha, lambda_, traces, episodes, ...).
    :param env: the environment's ``envs.registry.EnvSpec`` (dynamics, observation transform, fixed start),
        or None for Atari, whose ROM the trial loads.
    :param loop: ``compiled`` (``trials.loops``), ``generic`` (a gymnasium env stepped from Python) or
        ``atari`` (``trials.atari``).
    :param n_actions: the agent's actions (Atari: the ALE's full set of 18).
    :param feature_kind: ``tiles`` or ``atari`` (the colour patterns of Sec. 4.2.2).
    :param tilings: tile-coding tilings (the config's, or the environment's default); 0 for Atari.
    :param bins: tiles per dimension, one per dimension; () for Atari.
    :param low: tile-coding lower bounds (the config's, or the observation space's); () for Atari.
    :param high: tile-coding upper bounds; () for Atari.
    :param n_state_features: the state features there are: tilings x prod(bins), or Atari's 569,856,000.
    :param max_active: the most state features active in one state: tilings, or Atari's ``MAX_ACTIVE``.
    :param hashing: the hash method.
    :param m: the hash function's m: the config's, or under ``none`` the number of keys (the full vector).
    :param hash_seed: the hash seed in force (``TrialConfig.resolved_hash_seed``).
    :param layout: ``per_action`` or ``shared``.
    :param action_bias: the ablation of one unhashed weight per action (never on Atari, whose learner has none).
    :param table_weights: the weights the agent holds (``agents.table.table_size``), what the memory check
        charges for.
    :param tabulated_keys: the keys whose h and xi the agent tabulates once (``agents.table.tabulated_keys``);
        0 when it hashes every step.
    """

    config: TrialConfig
    env: EnvSpec | None
    loop: str
    n_actions: int
    feature_kind: str
    tilings: int
    bins: tuple[int, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    n_state_features: int
    max_active: int
    hashing: str
    m: int
    hash_seed: int
    layout: str
    action_bias: bool
    table_weights: int
    tabulated_keys: int

    @property
    def dims(self) -> int:
        """The tiled dimensions (0 for Atari)."""
        return len(self.low)


def plan_trial(config: TrialConfig) -> TrialPlan:
    """Resolve ``config`` into its ``TrialPlan``, doing no work beyond reading the environment's spaces.

    Raises ConfigError if the trial cannot run: an unknown environment or game, bounds that are missing or
    do not match the observation, bins of the wrong length, feature ids beyond the hash functions' keys, a
    compiled path the environment lacks, or ``none`` hashing on Atari.
    """
    if is_atari(config.env_id):
        return _plan_atari(config)
    return _plan_tiles(config)


def _plan_tiles(config: TrialConfig) -> TrialPlan:
    from envs.errors import EnvError
    from envs.registry import env_spec

    try:
        spec = env_spec(config.env_id, config.env_kwargs)
    except EnvError as err:
        raise ConfigError(err.key, err.reason) from None
    dims = spec.low.shape[0]
    low = spec.low if config.low is None else np.asarray(config.low, dtype=np.float64)
    high = spec.high if config.high is None else np.asarray(config.high, dtype=np.float64)
    if low.shape != spec.low.shape:
        raise ConfigError("low", f"{config.env_id} tiles {dims} dimensions; got {low.shape[0]} bounds")
    bad = np.flatnonzero(~(np.isfinite(low) & np.isfinite(high)))
    if bad.size:
        raise ConfigError(
            "low",
            f"the observation space of {config.env_id} is unbounded in dimension(s) "
            f"{', '.join(map(str, bad))}; give explicit low and high bounds",
        )
    if np.any(high <= low):  # the tile coder's own condition, checked before it is built
        raise ConfigError("low", "each high bound must exceed its low bound")
    bins_given = np.atleast_1d(np.asarray(spec.bins if config.bins is None else config.bins, dtype=np.int64))
    if bins_given.size not in (1, dims):
        raise ConfigError("bins", f"give one value or {dims}; got {bins_given.size}")
    bins = tuple(int(b) for b in np.broadcast_to(bins_given, (dims,)))
    tilings = int(config.tilings or spec.tilings)
    n_state_features = tilings * math.prod(bins)  # exact: in int64 a large grid wraps round
    _check_feature_ids(tilings, n_state_features, spec.n_actions)
    if config.path == "compiled" and spec.compiled is None:
        raise ConfigError("path", f"no compiled path for {config.env_id}; use path auto or generic")
    keys = hashed_keys(n_state_features, spec.n_actions, config.layout)
    m = keys if config.hashing == "none" else int(config.m)
    action_bias = config.action_bias == "unhashed"
    return TrialPlan(
        config=config,
        env=spec,
        loop="compiled" if spec.compiled is not None and config.path != "generic" else "generic",
        n_actions=spec.n_actions,
        feature_kind="tiles",
        tilings=tilings,
        bins=bins,
        low=tuple(float(v) for v in low),
        high=tuple(float(v) for v in high),
        n_state_features=n_state_features,
        max_active=tilings,
        hashing=config.hashing,
        m=m,
        hash_seed=config.resolved_hash_seed,
        layout=config.layout,
        action_bias=action_bias,
        table_weights=table_size(m, spec.n_actions, config.layout, action_bias),
        tabulated_keys=tabulated_keys(n_state_features, spec.n_actions, config.layout),
    )


def _check_feature_ids(tilings: int, n_state_features: int, n_actions: int) -> None:
    """Raise ConfigError (``bins`` or ``tilings``) if a trial's feature ids would not fit the hash keys.

    Ids are ``tilings x prod(bins)`` state features times the actions; in int64 they wrapped round, to
    negative ids (``bins: 1e9``) or to an empty feature space (``bins: 2^32``), and the trial still ran.
    """
    if n_state_features * n_actions - 1 <= MAX_FEATURE_ID:
        return
    per_tiling = n_state_features // max(tilings, 1)
    key = "bins" if per_tiling * n_actions - 1 > MAX_FEATURE_ID else "tilings"
    raise ConfigError(
        key,
        f"{tilings:,} tilings of {per_tiling:,} tiles x {n_actions} actions give feature ids up to "
        f"{n_state_features * n_actions - 1:.3g}, beyond the {MAX_FEATURE_ID:.3g} the hash functions take; "
        "use fewer",
    )


def _plan_atari(config: TrialConfig) -> TrialPlan:
    from envs.ale import rom_name
    from envs.errors import EnvError
    from features import atari as fa

    try:
        rom_name(config.env_id)
    except EnvError as err:
        raise ConfigError(err.key, err.reason) from None
    if config.hashing == "none":
        raise ConfigError(
            "hashing",
            "'none' needs the full vector: 569,856,000 weights per action; use standard, tug_of_war or dependent_sign",
        )
    return TrialPlan(
        config=config,
        env=None,
        loop="atari",
        n_actions=ATARI_ACTIONS,
        feature_kind="atari",
        tilings=0,
        bins=(),
        low=(),
        high=(),
        n_state_features=fa.FEATURE_SPACE_SIZE,
        max_active=fa.MAX_ACTIVE,
        hashing=config.hashing,
        m=int(config.m),
        hash_seed=config.resolved_hash_seed,
        layout=config.layout,
        action_bias=False,
        table_weights=table_size(config.m, ATARI_ACTIONS, config.layout),
        tabulated_keys=0,  # 569,856,000 keys (x 18 shared): the Atari agent hashes every step
    )
