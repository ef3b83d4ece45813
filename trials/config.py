"""Trial configuration and result: the contract between the learner and everything that runs it.

A ``TrialConfig`` fully determines a trial: the same config gives the same numbers.  Names follow
the paper (``alpha``, ``lambda_``, ``epsilon``, ``m``, ``hash_seed``) and are the same in the CLI,
the sweep YAML and the MLflow params.
"""

from __future__ import annotations

import math
import reprlib
import typing
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any

import numpy as np

from agents.table import LAYOUTS
from envs.ale_protocols import PROTOCOLS as ALE_PROTOCOLS
from envs.ale_protocols import is_atari
from features.methods import METHODS

__all__ = [
    "TrialConfig",
    "TrialResult",
    "ConfigError",
    "Setting",
    "SETTINGS",
    "setting",
    "derive_seed",
    "is_atari",
    "default_eval_episodes",
    "not_applicable",
    "TRACES",
    "LAYOUTS",
    "PROTOCOLS",
    "PATHS",
    "OUTCOMES",
    "BYTES_PER_WEIGHT",
    "ACTION_BIAS",
    "short_repr",
]

TRACES = ("accumulating", "replacing")
ACTION_BIAS = ("none", "unhashed")
"""``unhashed`` is the labelled ablation of one unhashed, unsigned, always-active weight per action (Fig. 2 only)."""
PROTOCOLS = tuple(ALE_PROTOCOLS)
"""Atari emulator protocols; ``envs.ale_protocols.PROTOCOLS`` holds each one's emulator settings."""
PATHS = ("auto", "compiled", "generic")
OUTCOMES = ("completed", "diverged", "failed")

BYTES_PER_WEIGHT = 48
"""Learner memory per table entry, with headroom: the exact-trace agent keeps 3 float64 and 2 int64
arrays of the table's size (``agents.sarsa.AgentState``: base, trace, trace_g, live, slot), 40 bytes.
Sweep files and ``sweep trial`` refuse a table whose ``TrialPlan.table_weights`` x this exceeds the machine's memory
before anything starts."""


def short_repr(v: Any) -> str:
    """A bounded repr for error messages: a hostile sweep file's value may be huge (an alias bomb)."""
    return _REPR.repr(v)


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 80
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 6
_REPR.maxlevel = 3


def default_eval_episodes(env_id: str) -> int:
    """100, or 0 for Atari: the paper scores Atari agents on their last 500 training episodes."""
    return 0 if is_atari(env_id) else 100


@dataclass(frozen=True)
class Setting:
    """One trial setting, under each of its names: the single table the CLI, sweep files and MLflow use.

    :param field: the ``TrialConfig`` field (``lambda_``).
    :param key: the sweep-file key (``lambda``, ``features.tilings``, ``env.id``), or None for the
        seeds, which a sweep derives from its own ``seed`` and each trial's key.
    :param param: the MLflow param (``lambda``).
    :param flag: the ``sweep trial`` flag (``--lambda``).
    :param default: the field's default (``env_kwargs``: ``{}``).
    :param type: the field's type, evaluated from its annotation (``int | None``, ``tuple[float, ...] | None``):
        what the CLI parses a value into and how MLflow logs it.  Compared as types, so that an
        annotation may be re-spelled (``Optional[int]``) without changing either.
    :param choices: the allowed values of a string setting, or None.
    :param only: ``"tiles"`` or ``"atari"`` when only that feature kind's learner reads the setting;
        the other kind refuses it rather than ignore it.
    :param case: a ``cases:`` entry may pin it, and a pinned value is then part of the trial key.
        Trial keys name such settings in ``SETTINGS`` order.
    :param grid: a list at this key is a grid axis, and every trial key names it.
    :param legacy: the value a stored run that lacks this param ran with (the setting did not exist
        when it was recorded), for resume's comparison of old runs against a file; None when such a
        run ran with today's default.
    :param help: one line for ``--help``.
    """

    field: str
    key: str | None
    param: str
    flag: str
    default: Any
    type: Any
    choices: tuple[str, ...] | None
    only: str | None
    case: bool
    grid: bool
    legacy: str | None
    help: str


def _field(
    default: Any,
    *,
    key: Any = "",
    flag: str = "",
    choices: tuple[str, ...] | None = None,
    only: str | None = None,
    case: bool = False,
    grid: bool = False,
    legacy: str | None = None,
    factory: Any = None,
    help: str = "",
) -> Any:
    """A dataclass field whose metadata names the setting everywhere (see ``Setting``)."""
    meta = dict(key=key, flag=flag, choices=choices, only=only, case=case, grid=grid, legacy=legacy, help=help)
    if factory is not None:
        return field(default_factory=factory, metadata={"setting": meta})
    return field(default=default, metadata={"setting": meta})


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
            # SeedSequence reads a Python int as its 32-bit words, lowest first; splitting it here and
            # passing one uint32 array gives the same entropy ~9x faster than a list of ints, which it
            # converts one element at a time (3 s of an 11,200-trial sweep file's 3.3 s load).  Tested
            # against the list form.
            value = int(p) & 0xFFFFFFFFFFFFFFFF
            words.append(value & 0xFFFFFFFF)
            if value >> 32:
                words.append(value >> 32)
    state = np.random.SeedSequence(np.array(words, dtype=np.uint32)).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & ((1 << 63) - 1)


@dataclass(frozen=True)
class TrialConfig:
    """One trial of hashed linear SARSA(lambda) (eq. 2 with the features of eq. 3 or 4).

    :param env_id: a gymnasium id.  ``MountainCar-v0``, ``Acrobot-v1`` and ``AcrobotBook-v0`` (the book's
        system) run on the compiled fast path; any other env with Box observations and Discrete actions runs on
        the generic path.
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
    :param action_bias: ``none`` (the paper), or ``unhashed``: the ablation of one unhashed, unsigned weight
        per action, active in every state, so that a constant per action is always representable whatever
        the hash (alpha is still divided by the k tiles).
    """

    env_id: str = _field("MountainCar-v0", key="env.id", flag="--env", case=True, grid=True, help="a gymnasium id")
    hashing: str = _field("tug_of_war", choices=METHODS, case=True, grid=True, help="hash method")
    m: int = _field(1000, case=True, grid=True, help="hash table size (per action under layout per_action)")
    alpha: float = _field(0.5, case=True, grid=True, help="step size, divided by the active features")
    lambda_: float = _field(0.9, key="lambda", case=True, help="trace decay")
    gamma: float = _field(1.0, case=True, help="discount")
    epsilon: float = _field(0.0, case=True, help="exploration rate")
    episodes: int = _field(500, help="training episodes, at most")
    eval_episodes: int = _field(100, help="evaluation episodes with alpha = 0 (0 for Atari, scored on training)")
    seed: int = _field(0, key=None, help="trial seed")
    hash_seed: int | None = _field(None, key=None, help="hash seed (default: derived from the seed)")
    tilings: int | None = _field(None, key="features.tilings", only="tiles", help="tilings (default: per env)")
    bins: int | tuple[int, ...] | None = _field(
        None, key="features.bins", only="tiles", help="tiles per dimension, N or N1,N2,... (default: per env)"
    )
    low: tuple[float, ...] | None = _field(None, key="features.low", only="tiles", help="tile lower bounds")
    high: tuple[float, ...] | None = _field(None, key="features.high", only="tiles", help="tile upper bounds")
    traces: str = _field("accumulating", choices=TRACES, case=True, help="eligibility traces")
    # legacy: runs recorded before this setting existed dropped traces below 0.01 (the old learner).
    trace_threshold: float = _field(
        0.0,
        case=True,
        legacy="0.01",
        help="drop traces below this magnitude (0: exact traces; 0.01 reproduces results before the exact learner)",
    )
    layout: str = _field("per_action", choices=LAYOUTS, case=True, help="action layout")
    max_episode_steps: int = _field(5000, key="env.max_episode_steps", only="tiles", help="episode cap")
    max_steps: int | None = _field(None, only="tiles", help="budget of training agent steps")
    max_frames: int | None = _field(None, only="atari", help="budget of training emulator frames (5 per step)")
    protocol: str = _field("paper", choices=PROTOCOLS, only="atari", help="Atari emulator protocol")
    path: str = _field("auto", choices=PATHS, help="which episode loop runs the trial")
    env_kwargs: dict[str, Any] = _field(
        None,
        key="env.kwargs",
        flag="--env-kwarg",
        only="tiles",
        factory=dict,
        help="extra keyword arguments for gymnasium.make, KEY=VALUE (repeatable)",
    )
    # Last, so that the trial keys of cases that pin it name it after every older setting.
    action_bias: str = _field(
        "none",
        choices=ACTION_BIAS,
        case=True,
        only="tiles",
        help="ablation: unhashed adds one unhashed, unsigned, always-active weight per action",
    )

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``ConfigError`` naming the first invalid setting."""
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ConfigError("env_id", "must be a non-empty string")
        if self.hashing not in METHODS:
            raise ConfigError("hashing", f"must be one of {', '.join(METHODS)}; got {short_repr(self.hashing)}")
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
            raise ConfigError("traces", f"must be one of {', '.join(TRACES)}; got {short_repr(self.traces)}")
        _check_real("trace_threshold", self.trace_threshold, 0.0, 1.0)
        if self.layout not in LAYOUTS:
            raise ConfigError("layout", f"must be one of {', '.join(LAYOUTS)}; got {short_repr(self.layout)}")
        _check_int("max_episode_steps", self.max_episode_steps, 1)
        if self.max_steps is not None:
            _check_int("max_steps", self.max_steps, 1)
        if self.max_frames is not None:
            _check_int("max_frames", self.max_frames, 1)
        if self.protocol not in PROTOCOLS:
            raise ConfigError("protocol", f"must be one of {', '.join(PROTOCOLS)}; got {short_repr(self.protocol)}")
        if not isinstance(self.env_kwargs, dict):
            raise ConfigError("env_kwargs", f"must be a mapping; got {short_repr(self.env_kwargs)}")
        if self.env_kwargs.get("render_mode") is not None:
            # gymnasium builds a rendering env without complaint; it fails (or opens a window) mid-trial.
            raise ConfigError("env_kwargs", "render_mode: a trial never renders; leave render_mode out")
        if self.action_bias not in ACTION_BIAS:
            raise ConfigError(
                "action_bias", f"must be one of {', '.join(ACTION_BIAS)}; got {short_repr(self.action_bias)}"
            )
        if self.path not in PATHS:
            raise ConfigError("path", f"must be one of {', '.join(PATHS)}; got {short_repr(self.path)}")

    @property
    def resolved_hash_seed(self) -> int:
        """The hash seed in force: ``hash_seed`` if given, else derived from ``seed``."""
        return int(self.hash_seed) if self.hash_seed is not None else derive_seed(self.seed, "hash")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hash_seed"] = self.resolved_hash_seed
        return d


def _collect_settings() -> tuple[Setting, ...]:
    out = []
    types = typing.get_type_hints(TrialConfig)  # the annotations are strings (``from __future__``)
    for f in fields(TrialConfig):
        meta = f.metadata["setting"]
        name = f.name.rstrip("_")  # lambda_ is lambda everywhere outside Python
        key = name if meta["key"] == "" else meta["key"]
        default = f.default_factory() if f.default_factory is not MISSING else f.default
        out.append(
            Setting(
                field=f.name,
                key=key,
                param=name,
                flag=meta["flag"] or "--" + name.replace("_", "-"),
                default=default,
                type=types[f.name],
                choices=meta["choices"],
                only=meta["only"],
                case=meta["case"],
                grid=meta["grid"],
                legacy=meta["legacy"],
                help=meta["help"],
            )
        )
    return tuple(out)


SETTINGS = _collect_settings()
"""Every ``TrialConfig`` setting, in field order, with its sweep-file key, MLflow param and CLI flag."""

_BY_FIELD = {s.field: s for s in SETTINGS}


def setting(field_name: str) -> Setting:
    """The ``Setting`` of a ``TrialConfig`` field (``ConfigError.key`` names fields)."""
    return _BY_FIELD[field_name]


_TILE_FEATURES_WHY = "kind atari takes no other feature settings (its features are fixed, Sec. 4.2.2)"
_WHY_NOT_ATARI = {
    "tilings": _TILE_FEATURES_WHY,
    "bins": _TILE_FEATURES_WHY,
    "low": _TILE_FEATURES_WHY,
    "high": _TILE_FEATURES_WHY,
    "max_episode_steps": "does not apply to Atari: the ALE ends every Atari episode at 18,000 frames under both "
    "protocols",
    "env_kwargs": "does not apply to Atari: the Atari learner drives the ALE directly (agents.atari.make_ale); "
    "use protocol",
    "max_steps": "does not apply to Atari: the Atari budget is max_frames (emulator frames, 5 per agent step)",
}


def not_applicable(field_name: str, atari: bool) -> str | None:
    """Why a setting given for a trial does not apply to it (its learner would ignore it), or None if it does.

    Settings are refused rather than silently ignored: ``SETTINGS``' ``only`` says which learner reads each.
    """
    only = _BY_FIELD[field_name].only
    if only == "tiles" and atari:
        return _WHY_NOT_ATARI.get(field_name, "does not apply to Atari")
    if only == "atari" and not atari:
        return "applies to Atari games only (features.kind: atari)"
    return None


_INT64_MAX = (1 << 63) - 1  # the compiled loops hold every count and seed in int64


def _check_int(key: str, value: Any, lo: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ConfigError(key, f"must be an integer; got {short_repr(value)}")
    if value < lo:
        raise ConfigError(key, f"must be >= {lo}; got {value}")
    if value > _INT64_MAX:
        raise ConfigError(key, f"must be at most 2^63 - 1 (a 64-bit integer); got {short_repr(value)}")


def _check_real(key: str, value: Any, lo: float, hi: float | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ConfigError(key, f"must be a number; got {short_repr(value)}")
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
