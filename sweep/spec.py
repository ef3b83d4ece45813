"""Sweep files: parse, validate and expand one YAML file into the trials it names.

A sweep file fixes every setting of ``agents.config.TrialConfig`` either to one value or, at the
four grid keys ``env.id``, ``hashing``, ``m`` and ``alpha``, to a list of values (a grid axis).
``cases:`` lists explicit combinations instead, for when alpha must be paired with (hashing, m) as
in the paper's Atari settings (Sec. 4.2).  ``trials: N`` gives N trials per grid cell.

Every trial has a key, ``env_id=...,hashing=...,m=...,alpha=...,trial=i`` (plus any other setting a
case pins), which is its identity in MLflow: resume skips keys that already have a FINISHED run.  Its
``seed`` and ``hash_seed`` derive from the file's ``seed`` and that key (``derive_seed``), so the
same file always gives the same trials, seeds and numbers, and adding grid values or trials later
leaves the existing trials' keys and seeds unchanged.

Validation happens here, before anything starts: every expanded trial is built as a ``TrialConfig``
and its ``ConfigError`` is reported under the YAML key (``lambda``, ``features.tilings``,
``m[1]``, ``cases[2].alpha``) that supplied the bad value.

Feature kinds (``features.kind``): ``tiles`` (grid tile coding of an observation vector, Sec. 4.2.1)
for every non-Atari environment, and ``atari`` (the exhaustive colour-pattern features of the
screen, Sec. 4.2.2; ``features.atari``) for ``ALE/...`` ids, with no other feature settings.  A file
has one kind; left out, it is ``atari`` when every env id is an ``ALE/...`` id and ``tiles``
otherwise.  Under ``atari``, ``eval_episodes`` defaults to 0 (the paper scores Atari agents on their
last 500 training episodes), and the settings the Atari learner does not use are refused rather
than ignored: ``env.max_episode_steps`` (the ALE ends every episode at 18,000 frames under both
protocols), ``env.kwargs`` and ``max_steps`` (its budget is ``max_frames``).  Conversely
``max_frames`` and ``protocol`` are refused under ``tiles``.
"""

from __future__ import annotations

import difflib
import itertools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from agents.config import (
    SETTINGS,
    ConfigError,
    TrialConfig,
    default_eval_episodes,
    derive_seed,
    is_atari,
    not_applicable,
)

__all__ = [
    "SpecError",
    "Trial",
    "SweepSpec",
    "load_spec",
    "parse_spec",
    "GRID_KEYS",
    "CASE_KEYS",
    "TOP_KEYS",
    "FEATURE_KINDS",
    "DEFAULT_MAX_RETRIES",
]

# Every name below derives from the one table of settings, ``agents.config.SETTINGS``.
_SWEEP_SETTINGS = tuple(s for s in SETTINGS if s.key is not None)

GRID_KEYS = tuple(s.key for s in _SWEEP_SETTINGS if s.grid)
"""The keys at which a list is a grid axis; every trial key names all four."""

CASE_KEYS = tuple(s.key for s in _SWEEP_SETTINGS if s.case)
"""The settings one entry of ``cases:`` may pin (``env.id`` is written ``env: {id: ...}``), in the
order a trial key names them.  A key names the grid keys and the settings its case pins, so a
setting added here changes no existing trial's key."""

FEATURE_KINDS = ("tiles", "atari")
"""``tiles``: tile coding of an observation vector; ``atari``: colour patterns of an ``ALE/...`` screen."""

# Settings that only one feature kind's learner reads; the other kind refuses them.
_TILES_ONLY = tuple(s.key for s in _SWEEP_SETTINGS if s.only == "tiles")
_ATARI_ONLY = tuple(s.key for s in _SWEEP_SETTINGS if s.only == "atari")
DEFAULT_MAX_RETRIES = 3

# YAML key -> TrialConfig field, for the per-trial settings, and back.
_FIELDS = {s.key: s.field for s in _SWEEP_SETTINGS}
_YAML_KEY = {field: key for key, field in _FIELDS.items()}
_STRING_KEYS = tuple(s.key for s in _SWEEP_SETTINGS if s.choices is not None or s.field == "path")
_ENV_KEYS = tuple(k.split(".", 1)[1] for k in _FIELDS if k.startswith("env."))
_FEATURE_KEYS = ("kind",) + tuple(k.split(".", 1)[1] for k in _FIELDS if k.startswith("features."))
_SWEEP_KEYS = ("name", "description", "seed", "trials", "max_retries", "episode_metrics_every", "cases")
_FLAT_KEYS = tuple(k for k in _FIELDS if "." not in k)
TOP_KEYS = _SWEEP_KEYS + ("env", "features") + _FLAT_KEYS
"""Every key a sweep file may have at its top level."""

_KEY_NAME = {"env.id": "env_id"}


class SpecError(ValueError):
    """A sweep file is invalid; ``key`` is the YAML key (path) at fault and ``reason`` says why."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


@dataclass(frozen=True)
class Trial:
    """One trial of a sweep.

    :param key: the trial's identity (MLflow tag ``sweep.trial_key``).
    :param cell: the key of its grid cell, i.e. ``key`` without the trial index (``sweep.cell``).
    :param index: the trial index within its cell, ``0 <= index < trials``.
    :param config: the complete trial configuration, seeds included.
    """

    key: str
    cell: str
    index: int
    config: TrialConfig


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    :param name: the sweep's identity and its MLflow experiment name.
    :param seed: the root seed that every trial's ``seed`` and ``hash_seed`` derive from.
    :param trials_per_cell: the file's ``trials``.
    :param max_retries: how many times a trial whose worker was lost is run again.
    :param episode_metrics_every: log ``episode_return``/``episode_length`` for every k-th episode
        (and the last); 1 logs every episode; 0 (the file's ``auto``, the default) picks k so that a
        trial logs at most ``tracking.EPISODE_METRIC_POINTS`` points per metric.  ``curve.csv``
        always has every episode.
    :param description: free text, shown as the parent run's description in MLflow.
    :param feature_kind: the file's ``features.kind``.
    :param trials: every trial, in grid order (cells in file order, then trial index).
    :param source: the file the spec came from, if any.
    :param text: the file's text, logged on the parent run.
    """

    name: str
    seed: int
    trials_per_cell: int
    max_retries: int
    description: str
    feature_kind: str
    episode_metrics_every: int
    trials: tuple[Trial, ...]
    source: str | None = None
    text: str = ""

    @property
    def cells(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(t.cell for t in self.trials))

    def trial(self, key: str) -> Trial:
        for t in self.trials:
            if t.key == key:
                return t
        raise KeyError(key)


# --------------------------------------------------------------------------------------- loading


class _Loader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and reads ``1e-3`` as a float (YAML 1.2), not a string."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if isinstance(key, (dict, list)):  # e.g. `env: {{id: X}}`: YAML reads the inner mapping as a key
            line = key_node.start_mark.line + 1
            kind = "a mapping" if isinstance(key, dict) else "a list"
            raise SpecError(f"line {line}", f"{kind} is used as a key; a key must be a plain name (doubled braces?)")
        if key in seen:
            line = key_node.start_mark.line + 1
            raise SpecError(str(key), f"duplicate key (line {line})")
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; raises ``SpecError`` naming the key at fault."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise SpecError(str(path), f"cannot read the sweep file ({err.strerror or err})") from None
    return parse_spec(text, source=str(path))


def parse_spec(text: str | Mapping[str, Any], source: str | None = None) -> SweepSpec:
    """Validate a sweep file's text (or its already-parsed mapping) and expand it into trials."""
    if isinstance(text, str):
        try:
            doc = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
        except yaml.MarkedYAMLError as err:
            mark = err.problem_mark
            where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown position"
            raise SpecError("<yaml>", f"not valid YAML at {where}: {err.problem}") from None
        raw_text = text
    else:
        doc = dict(text)
        raw_text = yaml.safe_dump(doc, sort_keys=False)
    if not isinstance(doc, Mapping):
        raise SpecError("<top>", "a sweep file must be a YAML mapping of keys to values")
    return _Parser(doc).spec(source, raw_text)


# --------------------------------------------------------------------------------------- parsing


def _unknown(key: str, allowed: Sequence[str], where: str = "") -> SpecError:
    close = difflib.get_close_matches(key.split(".")[-1], [a.split(".")[-1] for a in allowed], n=1)
    hint = f"; did you mean {where}{close[0]}?" if close else ""
    return SpecError(f"{where}{key}", f"unknown key (allowed: {', '.join(allowed)}){hint}")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _numbers(key: str, v: Any) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        raise SpecError(key, f"must be a non-empty list of numbers; got {v!r}")
    for i, x in enumerate(v):
        if not _is_number(x) or not math.isfinite(x):
            raise SpecError(f"{key}[{i}]", f"must be a finite number; got {x!r}")
    return tuple(float(x) for x in v)


class _Parser:
    """Turns the parsed YAML mapping into settings keyed by YAML key, remembering where each came from."""

    def __init__(self, doc: Mapping[str, Any]) -> None:
        self.doc = doc
        # YAML key -> (value, origin) for scalars; or -> [(value, origin), ...] for grid axes.
        self.fixed: dict[str, tuple[Any, str]] = {}
        self.axes: dict[str, list[tuple[Any, str]]] = {}

    def spec(self, source: str | None, text: str) -> SweepSpec:
        doc = self.doc
        for key in doc:
            if not isinstance(key, str) or key not in TOP_KEYS:
                raise _unknown(str(key), TOP_KEYS)

        name = doc.get("name")
        if not isinstance(name, str) or not name.strip():
            raise SpecError("name", f"required: a non-empty string, the MLflow experiment name; got {name!r}")
        if name != name.strip() or len(name) > 200 or "'" in name:
            raise SpecError("name", "must have no surrounding spaces, no quote (') and at most 200 characters")
        seed = self._int("seed", 0, lo=0)
        trials = self._int("trials", 1, lo=1)
        max_retries = self._int("max_retries", DEFAULT_MAX_RETRIES, lo=0)
        if self.doc.get("episode_metrics_every", "auto") == "auto":
            every = 0
        else:
            every = self._int("episode_metrics_every", 1, lo=1)
        description = doc.get("description", "")
        if not isinstance(description, str):
            raise SpecError("description", f"must be a string; got {description!r}")

        self._env(doc.get("env"))
        given_kind = self._features(doc.get("features", {}))
        for key in _FLAT_KEYS:
            if key in doc:
                self._setting(key, doc[key])

        cases = self._cases(doc.get("cases"))
        kind = self._feature_kind(given_kind, cases)
        for key in ("hashing", "m", "alpha"):
            if key not in self.fixed and key not in self.axes and any(key not in c for c in cases):
                raise SpecError(key, "required: give it at the top level or in every entry of cases")
        out = self._expand(cases, seed, trials)
        return SweepSpec(
            name=name,
            seed=seed,
            trials_per_cell=trials,
            max_retries=max_retries,
            description=description,
            feature_kind=kind,
            episode_metrics_every=every,
            trials=tuple(out),
            source=source,
            text=text,
        )

    def _int(self, key: str, default: int, lo: int) -> int:
        v = self.doc.get(key, default)
        if not _is_int(v):
            raise SpecError(key, f"must be an integer; got {v!r}")
        if v < lo:
            raise SpecError(key, f"must be >= {lo}; got {v}")
        return v

    def _env(self, env: Any) -> None:
        if env is None:
            raise SpecError("env", "required: a mapping with at least an id, e.g. {id: MountainCar-v0}")
        if not isinstance(env, Mapping):
            raise SpecError("env", f"must be a mapping such as {{id: MountainCar-v0}}; got {env!r}")
        for key in env:
            if key not in _ENV_KEYS:
                raise _unknown(str(key), _ENV_KEYS, "env.")
        if "id" not in env:
            raise SpecError("env.id", "required: a gymnasium environment id, or a list of them")
        for key in _ENV_KEYS:
            if key in env:
                self._setting(f"env.{key}", env[key])

    def _features(self, features: Any) -> str | None:
        """Record the tile settings; return the given ``features.kind``, or None if it is left out."""
        if features is None:
            features = {}
        if not isinstance(features, Mapping):
            raise SpecError("features", f"must be a mapping such as {{kind: tiles, tilings: 10}}; got {features!r}")
        for key in features:
            if key not in _FEATURE_KEYS:
                raise _unknown(str(key), _FEATURE_KEYS, "features.")
        kind = features.get("kind")
        if kind is not None and kind not in FEATURE_KINDS:
            raise SpecError("features.kind", f"must be one of {', '.join(FEATURE_KINDS)}; got {kind!r}")
        for key in ("tilings", "bins", "low", "high"):
            if key in features:
                self._setting(f"features.{key}", features[key])
        return kind

    def _feature_kind(self, given: str | None, cases: list[dict[str, tuple[Any, str]]]) -> str:
        """The file's feature kind, checked against every env id it names and against its settings."""
        ids = list(self.axes.get("env.id", []))
        if "env.id" in self.fixed:
            ids.append(self.fixed["env.id"])
        ids += [case["env.id"] for case in cases if "env.id" in case]
        atari = [(v, o) for v, o in ids if is_atari(v)]
        other = [(v, o) for v, o in ids if not is_atari(v)]
        if given is None:
            if atari and other:
                raise SpecError(
                    "features.kind",
                    f"the file mixes Atari games ({atari[0][0]} at {atari[0][1]}) and other environments "
                    f"({other[0][0]} at {other[0][1]}), which need different features (atari, tiles); "
                    "a sweep file has one kind: split it into two files",
                )
            kind = "atari" if atari else "tiles"
        else:
            kind = given
        if kind == "atari" and other:
            v, o = other[0]
            raise SpecError(
                "features.kind",
                f"atari (colour patterns of the Atari screen) needs ALE/... environment ids; {v} ({o}) is not "
                "one: use kind: tiles",
            )
        if kind == "tiles" and atari:
            v, o = atari[0]
            raise SpecError(
                "features.kind",
                f"tiles (tile coding of an observation vector) cannot be used with the Atari game {v} ({o}): "
                "use kind: atari, or leave features out",
            )
        atari_kind = kind == "atari"
        for key in _TILES_ONLY if atari_kind else _ATARI_ONLY:
            # env.kwargs: {} (or left empty) asks for nothing, so Atari files may carry it.
            if key in self.fixed and self.fixed[key][0] != {}:
                raise SpecError(key, not_applicable(_FIELDS[key], atari_kind) or "")
        if atari_kind and "eval_episodes" not in self.fixed:
            self.fixed["eval_episodes"] = (default_eval_episodes(atari[0][0]), "eval_episodes")
        return kind

    def _setting(self, key: str, value: Any) -> None:
        """Record one top-level setting: a list at a grid key is an axis, anything else is fixed."""
        if key in GRID_KEYS and isinstance(value, list):
            if not value:
                raise SpecError(key, "is an empty list, which gives an empty grid")
            seen: dict[Any, int] = {}
            axis = []
            for i, v in enumerate(value):
                v = self._value(f"{key}[{i}]", key, v)
                marker = (type(v).__name__, v)
                if marker in seen:
                    raise SpecError(f"{key}[{i}]", f"repeats {key}[{seen[marker]}] ({v!r})")
                seen[marker] = i
                axis.append((v, f"{key}[{i}]"))
            self.axes[key] = axis
        else:
            self.fixed[key] = (self._value(key, key, value), key)

    @staticmethod
    def _value(origin: str, key: str, v: Any) -> Any:
        """Type-normalise one value; range checks are TrialConfig's."""
        if isinstance(v, list | dict) and key not in ("features.bins", "features.low", "features.high", "env.kwargs"):
            what = "a list" if isinstance(v, list) else "a mapping"
            hint = (
                f"a list is a grid axis only at {', '.join(GRID_KEYS)}; use cases: to vary {key}"
                if isinstance(v, list) and key in CASE_KEYS
                else f"must be a single value, not {what}"
            )
            raise SpecError(origin, hint)
        if key == "env.id":
            if not isinstance(v, str) or not v:
                raise SpecError(origin, f"must be a gymnasium environment id (a string); got {v!r}")
            _check_env_id(origin, v)
        elif key == "alpha" and _is_number(v):
            v = float(v)
        elif key == "env.kwargs":
            if v is None:
                v = {}
            if not isinstance(v, Mapping) or not all(isinstance(k, str) for k in v):
                raise SpecError(origin, f"must be a mapping of keyword arguments for gymnasium.make; got {v!r}")
            v = dict(v)
        elif key == "features.bins":
            if isinstance(v, list):
                if not v:
                    raise SpecError(origin, "must be an integer or a non-empty list of integers")
                v = tuple(v)
        elif key in ("features.low", "features.high"):
            v = None if v is None else _numbers(origin, v)
        elif key in _STRING_KEYS and not isinstance(v, str):
            raise SpecError(origin, f"must be a string; got {v!r}")
        return v

    def _cases(self, cases: Any) -> list[dict[str, tuple[Any, str]]]:
        if cases is None:
            return [{}]
        if not isinstance(cases, list):
            raise SpecError(
                "cases", f"must be a list of mappings such as {{hashing: standard, m: 1000}}; got {cases!r}"
            )
        if not cases:
            raise SpecError("cases", "is an empty list, which gives an empty grid")
        out = []
        for i, case in enumerate(cases):
            where = f"cases[{i}]"
            if not isinstance(case, Mapping) or not case:
                raise SpecError(where, f"must be a non-empty mapping of settings; got {case!r}")
            entry: dict[str, tuple[Any, str]] = {}
            for key, v in case.items():
                if key == "env":
                    if not isinstance(v, Mapping) or set(v) != {"id"}:
                        raise SpecError(f"{where}.env", "a case may pin only env.id, written env: {id: ...}")
                    key, v = "env.id", v["id"]
                if key not in CASE_KEYS:
                    raise _unknown(str(key), [k if k != "env.id" else "env" for k in CASE_KEYS], f"{where}.")
                origin = f"{where}.{key}"
                if isinstance(v, list):
                    raise SpecError(origin, "a case is one combination: give a single value")
                entry[key] = (self._value(origin, key, v), origin)
            out.append(entry)
        return out

    def _expand(self, cases: list[dict[str, tuple[Any, str]]], seed: int, trials: int) -> list[Trial]:
        out: list[Trial] = []
        seen: dict[str, str] = {}
        for ci, case in enumerate(cases):
            axes = [k for k in GRID_KEYS if k in self.axes and k not in case]
            for combo in itertools.product(*(self.axes[k] for k in axes)):
                cell = {k: v for k, v in self.fixed.items()}
                cell.update(zip(axes, combo, strict=True))
                cell.update(case)
                named = [k for k in CASE_KEYS if k in GRID_KEYS or k in case]
                cell_key = ",".join(f"{_KEY_NAME.get(k, k)}={_fmt(cell[k][0])}" for k in named)
                if cell_key in seen:
                    where = f"cases[{ci}]" if case else "cases"
                    raise SpecError(where, f"gives the grid cell {cell_key} again (first from {seen[cell_key]})")
                seen[cell_key] = f"cases[{ci}]" if case else "the grid"
                for index in range(trials):
                    key = f"{cell_key},trial={index}"
                    out.append(Trial(key, cell_key, index, _config(cell, key, seed)))
                _runnable(cell, out[-1].config)
        if not out:
            raise SpecError("cases", "the grid is empty")
        return out


def _fmt(v: Any) -> str:
    return repr(v) if isinstance(v, float) else str(v)


def _config(cell: dict[str, tuple[Any, str]], key: str, seed: int) -> TrialConfig:
    kwargs = {_FIELDS[k]: v for k, (v, _) in cell.items()}
    kwargs["seed"] = derive_seed(seed, key, "seed")
    kwargs["hash_seed"] = derive_seed(seed, key, "hash")
    try:
        return TrialConfig(**kwargs)
    except ConfigError as err:
        yaml_key = _YAML_KEY.get(err.key, err.key)
        origin = cell[yaml_key][1] if yaml_key in cell else yaml_key
        raise SpecError(origin, err.reason) from None
    except (TypeError, ValueError) as err:  # e.g. a wrongly typed bound that TrialConfig's checks trip over
        raise SpecError(_origin_for(cell, str(err)), f"invalid value ({err})") from None


def _origin_for(cell: dict[str, tuple[Any, str]], message: str) -> str:
    for yaml_key, (_, origin) in cell.items():
        if _FIELDS[yaml_key] in message:
            return origin
    return "<settings>"


def _runnable(cell: dict[str, tuple[Any, str]], config: TrialConfig) -> None:
    """Ask the learner whether a cell's configuration can run (bounds, env kwargs, ...), doing no work."""
    from agents.trial import validate

    try:
        validate(config)
    except ConfigError as err:
        yaml_key = _YAML_KEY.get(err.key, err.key)
        origin = cell[yaml_key][1] if yaml_key in cell else yaml_key
        raise SpecError(origin, err.reason) from None
    except Exception as err:  # e.g. gymnasium.make refusing env.kwargs
        key = "env.kwargs" if "env.kwargs" in cell else "env.id"
        origin = cell[key][1] if key in cell else key
        raise SpecError(origin, f"{config.env_id} cannot be built: {type(err).__name__}: {err}") from None


_ENV_IDS: set[str] | None = None


def _check_env_id(origin: str, env_id: str) -> None:
    """Refuse ids that gymnasium (with the ALE's ids registered) does not know."""
    global _ENV_IDS
    if _ENV_IDS is None:
        import gymnasium

        try:
            import ale_py

            gymnasium.register_envs(ale_py)
        except ImportError:  # pragma: no cover - ale-py is a dependency; without it ALE ids are unknown
            pass
        _ENV_IDS = set(gymnasium.registry)
    if env_id not in _ENV_IDS:
        close = difflib.get_close_matches(env_id, sorted(_ENV_IDS), n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        raise SpecError(origin, f"unknown environment id {env_id!r} (not in the gymnasium registry){hint}")
