"""Sweep files: parse, validate and expand one YAML file into the trials it names.

A sweep file fixes every setting of ``trials.config.TrialConfig`` either to one value or, at the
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

import dataclasses
import difflib
import itertools
import math
import os
import re
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from trials.config import (
    BYTES_PER_WEIGHT,
    SETTINGS,
    ConfigError,
    TrialConfig,
    default_eval_episodes,
    derive_seed,
    is_atari,
    not_applicable,
)
from trials.config import short_repr as _show
from trials.plan import FEATURE_KINDS, TrialPlan, plan_trial

__all__ = [
    "SpecError",
    "Trial",
    "SweepSpec",
    "load_spec",
    "parse_spec",
    "select_trials",
    "GRID_KEYS",
    "CASE_KEYS",
    "TOP_KEYS",
    "FEATURE_KINDS",
    "DEFAULT_MAX_RETRIES",
]

# Every name below derives from the one table of settings, ``trials.config.SETTINGS``.
_SWEEP_SETTINGS = tuple(s for s in SETTINGS if s.key is not None)

GRID_KEYS = tuple(s.key for s in _SWEEP_SETTINGS if s.grid)
"""The keys at which a list is a grid axis; every trial key names all four."""

CASE_KEYS = tuple(s.key for s in _SWEEP_SETTINGS if s.case)
"""The settings one entry of ``cases:`` may pin (``env.id`` is written ``env: {id: ...}``), in the
order a trial key names them.  A key names the grid keys and the settings its case pins, so a
setting added here changes no existing trial's key."""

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
    :param name: a short name that leads with what varies across the sweep's cells, e.g.
        ``tug_of_war m=50 α=0.5 #3`` (the MLflow run name; the key stays in ``sweep.trial_key``).
    """

    key: str
    cell: str
    index: int
    config: TrialConfig
    name: str = ""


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


def cell_values(cell: str) -> dict[str, str]:
    """A cell key as its settings: ``"hashing=standard,m=50"`` -> ``{"hashing": "standard", "m": "50"}``."""
    return dict(kv.split("=", 1) for kv in cell.split(","))


def _same_value(asked: str, stored: str) -> bool:
    try:  # numbers compare as numbers: m=100.0 is m=100, alpha=.1 is alpha=0.1
        return float(asked) == float(stored)
    except ValueError:
        return asked == stored


# The trial index's name in the trial keys ("...,trial=3"): ``--only trial=0,1`` runs the first trials of
# every cell, so a sweep trimmed to fewer trials is still the whole sweep's first part, and the rest of
# its trials can run later under the same name.
TRIAL_INDEX_KEY = "trial"


def _trial_values(t: Trial) -> dict[str, str]:
    return {**cell_values(t.cell), TRIAL_INDEX_KEY: str(t.index)}


def select_trials(spec: SweepSpec, only: Sequence[str]) -> tuple[Trial, ...]:
    """The trials whose cell matches every ``KEY=V1,V2,...`` of ``only`` (one of the values at each key).

    This runs part of a grid under the sweep's own name, keys and seeds (``sweep run --only``): the
    part's results are the whole sweep's, and the rest can run later.  ``trial`` selects trial indices
    (``trial=0,1``: the first two trials of every cell).  A key that no cell names, or a value that no
    cell has, is refused (``SpecError`` at ``--only``) before anything starts.
    """
    if not only:
        return spec.trials
    names = list(_trial_values(spec.trials[0])) if spec.trials else []
    wanted: dict[str, list[str]] = {}
    for item in only:
        key, eq, values = item.partition("=")
        key = key.strip()
        if not eq or not key or not values.strip():
            raise SpecError("--only", f"expected KEY=VALUE[,VALUE...], e.g. m=100,153; got {item!r}")
        key = _KEY_NAME.get(key, key)
        if key not in names:
            raise SpecError("--only", f"unknown key {key!r} (the trials of this file are named by {', '.join(names)})")
        wanted.setdefault(key, []).extend(v.strip() for v in values.split(","))
    per_trial = [_trial_values(t) for t in spec.trials]
    have: dict[str, list[str]] = {k: [] for k in names}
    for named in per_trial:
        for k, v in named.items():
            if v not in have[k]:
                have[k].append(v)
    for key, values in wanted.items():
        for v in values:
            if not any(_same_value(v, h) for h in have[key]):
                raise SpecError("--only", f"{key}={v} matches no cell of this file ({key}: {', '.join(have[key])})")
    # A key has few distinct values: match them once, not once per trial (11,200-trial files).
    matching = {k: {h for h in have[k] if any(_same_value(v, h) for v in vs)} for k, vs in wanted.items()}
    picked = tuple(
        t for t, named in zip(spec.trials, per_trial, strict=True) if all(named[k] in matching[k] for k in wanted)
    )
    if not picked:
        raise SpecError("--only", f"no cell of this file matches all of {' '.join(only)}")
    return picked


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


# YAML 1.1 reads ``1:10`` as the base-60 integer 70 (and ``1:10.5`` as a float): a typo of a list or
# a range would run with a number nobody wrote.  As in YAML 1.2, such a scalar is text, which every
# numeric setting then refuses under its own key.  Inserted first, because the first matching
# resolver wins.
_BASE_60 = re.compile(r"^[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+(?:\.[0-9_]*)?$")
for _first in "+-0123456789":
    _Loader.yaml_implicit_resolvers.setdefault(_first, []).insert(0, ("tag:yaml.org,2002:str", _BASE_60))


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


MAX_FILE_BYTES = 1 << 20
"""A sweep file is at most 1 MiB: the paper's largest preset is 3 kB."""
MAX_YAML_NODES = 100_000
"""At most this many YAML values once aliases are expanded (a 584-byte alias bomb expands to 10^9)."""
MAX_TRIALS = 100_000
"""At most this many trials in one file: 15 times the paper-scale Mountain Car preset (6,400).  Checked
before the grid is expanded, so a file asking for millions is refused at once."""


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; raises ``SpecError`` naming the key at fault."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise SpecError(str(path), f"cannot read the sweep file ({err.strerror or err})") from None
    if len(data) > MAX_FILE_BYTES:
        raise SpecError("<file>", f"is larger than {MAX_FILE_BYTES:,} bytes; a sweep file is a few kB of settings")
    try:
        text = data.decode("utf-8-sig")  # a UTF-8 byte-order mark is harmless
    except UnicodeDecodeError as err:
        bom = " (it starts with a UTF-16 byte-order mark)" if data[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise SpecError(
            "<file>", f"is not UTF-8 text{bom}: byte {data[err.start]:#04x} at offset {err.start}; save it as UTF-8"
        ) from None
    return parse_spec(text, source=str(path))


def _check_size(root: yaml.Node) -> None:
    """Refuse a document whose aliases expand it beyond ``MAX_YAML_NODES`` values, or refer to themselves.

    Composing is cheap (an alias is the same node object again); expanding is not, so the expanded
    size is counted on the node graph, each distinct node once, before any value is constructed.
    """
    size: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        ident = id(node)
        if children_done:
            on_path.discard(ident)
            kids = _children(node)
            size[ident] = 1 + sum(size[id(k)] for k in kids)
            if size[ident] > MAX_YAML_NODES:
                raise SpecError(
                    f"line {node.start_mark.line + 1}",
                    f"the file expands to more than {MAX_YAML_NODES:,} values (YAML aliases?); a sweep file "
                    "is a few settings",
                )
            continue
        if ident in size:
            continue
        if ident in on_path:
            raise SpecError(f"line {node.start_mark.line + 1}", "a YAML alias refers to the value that contains it")
        on_path.add(ident)
        stack.append((node, True))
        stack.extend((k, False) for k in _children(node) if id(k) not in size)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _load_yaml(text: str) -> Any:
    loader = _Loader(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        _check_size(root)
        return loader.construct_document(root)
    finally:
        loader.dispose()


def parse_spec(text: str | Mapping[str, Any], source: str | None = None) -> SweepSpec:
    """Validate a sweep file's text (or its already-parsed mapping) and expand it into trials."""
    if isinstance(text, str):
        if len(text) > MAX_FILE_BYTES:
            raise SpecError("<file>", f"is larger than {MAX_FILE_BYTES:,} bytes; a sweep file is a few kB of settings")
        try:
            doc = _load_yaml(text)
        except SpecError:
            raise
        except yaml.MarkedYAMLError as err:
            mark = err.problem_mark
            where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown position"
            raise SpecError("<yaml>", f"not valid YAML at {where}: {err.problem}") from None
        except yaml.YAMLError as err:  # e.g. a control character, which the reader refuses
            raise SpecError("<yaml>", f"not valid YAML: {' '.join(str(err).split())}") from None
        except RecursionError:
            raise SpecError("<yaml>", "values are nested too deeply") from None
        except ValueError as err:  # e.g. an integer of more digits than Python converts
            raise SpecError("<yaml>", f"a value cannot be read: {err}") from None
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


# Format (Cf: zero-width spaces and joiners, the bidirectional embeddings, overrides and isolates),
# control (Cc) and line/paragraph separators (Zl, Zp): none of them shows on screen.
_HIDDEN_CATEGORIES = ("Cf", "Cc", "Zl", "Zp")


def _hidden_characters(text: str) -> str:
    """A description of the first invisible or bidirectional control character in ``text``, or ""."""
    for i, ch in enumerate(text):
        if unicodedata.category(ch) in _HIDDEN_CATEGORIES or unicodedata.bidirectional(ch) in _BIDI_CONTROLS:
            label = unicodedata.name(ch, "a control character")
            return f"U+{ord(ch):04X} ({label}) at character {i}"
    return ""


# The explicit bidirectional formatting classes (embeddings, overrides, isolates, marks).
_BIDI_CONTROLS = ("LRE", "RLE", "LRO", "RLO", "PDF", "LRI", "RLI", "FSI", "PDI")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _numbers(key: str, v: Any) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        raise SpecError(key, f"must be a non-empty list of numbers; got {_show(v)}")
    for i, x in enumerate(v):
        if not _is_number(x) or not math.isfinite(x):
            raise SpecError(f"{key}[{i}]", f"must be a finite number; got {_show(x)}")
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
            raise SpecError("name", f"required: a non-empty string, the MLflow experiment name; got {_show(name)}")
        if name != name.strip() or len(name) > 200 or "'" in name:
            raise SpecError("name", "must have no surrounding spaces, no quote (') and at most 200 characters")
        hidden = _hidden_characters(name)
        if hidden:
            raise SpecError(
                "name",
                f"holds {hidden}, which no one can see: the name would look like another sweep's and be a "
                "different experiment; type it again",
            )
        seed = self._int("seed", 0, lo=0)
        trials = self._int("trials", 1, lo=1)
        max_retries = self._int("max_retries", DEFAULT_MAX_RETRIES, lo=0)
        if self.doc.get("episode_metrics_every", "auto") == "auto":
            every = 0
        else:
            every = self._int("episode_metrics_every", 1, lo=1)
        description = doc.get("description", "")
        if not isinstance(description, str):
            raise SpecError("description", f"must be a string; got {_show(description)}")

        self._env(doc.get("env"))
        given_kind = self._features(doc.get("features", {}))
        for key in _FLAT_KEYS:
            if key in doc:
                self._record_setting(key, doc[key])

        cases = self._cases(doc.get("cases"))
        kind = self._feature_kind(given_kind, cases)
        for key in ("hashing", "m", "alpha"):
            if key not in self.fixed and key not in self.axes and any(key not in c for c in cases):
                raise SpecError(key, "required: give it at the top level or in every entry of cases")
        self._check_count(cases, trials)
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

    def _check_count(self, cases: list[dict[str, tuple[Any, str]]], trials: int) -> None:
        """Refuse a file of more than ``MAX_TRIALS`` trials before expanding it."""
        cells = sum(math.prod(len(self.axes[k]) for k in GRID_KEYS if k in self.axes and k not in c) for c in cases)
        if cells * trials > MAX_TRIALS:
            axes = " x ".join(f"{len(v)} {k}" for k, v in self.axes.items())
            raise SpecError(
                "trials",
                f"the file asks for {cells * trials:,} trials ({cells:,} grid cells ({axes or 'no axes'}; "
                f"{len(cases)} cases) x {trials:,} trials), more than the {MAX_TRIALS:,} one sweep may have; "
                "split it into several sweeps",
            )

    def _int(self, key: str, default: int, lo: int) -> int:
        v = self.doc.get(key, default)
        if not _is_int(v):
            raise SpecError(key, f"must be an integer; got {_show(v)}")
        if v < lo:
            raise SpecError(key, f"must be >= {lo}; got {v}")
        return v

    def _env(self, env: Any) -> None:
        if env is None:
            raise SpecError("env", "required: a mapping with at least an id, e.g. {id: MountainCar-v0}")
        if not isinstance(env, Mapping):
            raise SpecError("env", f"must be a mapping such as {{id: MountainCar-v0}}; got {_show(env)}")
        for key in env:
            if key not in _ENV_KEYS:
                raise _unknown(str(key), _ENV_KEYS, "env.")
        if "id" not in env:
            raise SpecError("env.id", "required: a gymnasium environment id, or a list of them")
        for key in _ENV_KEYS:
            if key in env:
                self._record_setting(f"env.{key}", env[key])

    def _features(self, features: Any) -> str | None:
        """Record the tile settings; return the given ``features.kind``, or None if it is left out."""
        if features is None:
            features = {}
        if not isinstance(features, Mapping):
            raise SpecError(
                "features", f"must be a mapping such as {{kind: tiles, tilings: 10}}; got {_show(features)}"
            )
        for key in features:
            if key not in _FEATURE_KEYS:
                raise _unknown(str(key), _FEATURE_KEYS, "features.")
        kind = features.get("kind")
        if kind is not None and kind not in FEATURE_KINDS:
            raise SpecError("features.kind", f"must be one of {', '.join(FEATURE_KINDS)}; got {_show(kind)}")
        for key in ("tilings", "bins", "low", "high"):
            if key in features:
                self._record_setting(f"features.{key}", features[key])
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

    def _record_setting(self, key: str, value: Any) -> None:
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
                    raise SpecError(f"{key}[{i}]", f"repeats {key}[{seen[marker]}] ({_show(v)})")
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
                raise SpecError(origin, f"must be a gymnasium environment id (a string); got {_show(v)}")
            _check_env_id(origin, v)
        elif key == "alpha" and _is_number(v):
            v = float(v)
        elif key == "env.kwargs":
            if v is None:
                v = {}
            if not isinstance(v, Mapping) or not all(isinstance(k, str) for k in v):
                raise SpecError(origin, f"must be a mapping of keyword arguments for gymnasium.make; got {_show(v)}")
            v = dict(v)
        elif key == "features.bins":
            if isinstance(v, list):
                if not v:
                    raise SpecError(origin, "must be an integer or a non-empty list of integers")
                v = tuple(v)
        elif key in ("features.low", "features.high"):
            v = None if v is None else _numbers(origin, v)
        elif key in _STRING_KEYS and not isinstance(v, str):
            raise SpecError(origin, f"must be a string; got {_show(v)}")
        return v

    def _cases(self, cases: Any) -> list[dict[str, tuple[Any, str]]]:
        if cases is None:
            return [{}]
        if not isinstance(cases, list):
            raise SpecError(
                "cases", f"must be a list of mappings such as {{hashing: standard, m: 1000}}; got {_show(cases)}"
            )
        if not cases:
            raise SpecError("cases", "is an empty list, which gives an empty grid")
        out = []
        for i, case in enumerate(cases):
            where = f"cases[{i}]"
            if not isinstance(case, Mapping) or not case:
                raise SpecError(where, f"must be a non-empty mapping of settings; got {_show(case)}")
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
        return _named(out)


# How a run name shows each setting that varies; the key keeps the plain names.
_NAME_LABELS = {"env.id": "", "hashing": "", "alpha": "α=", "lambda": "λ=", "gamma": "γ=", "epsilon": "ε="}


def _named(trials: list[Trial]) -> list[Trial]:
    """Give each trial a short run name: the values of the settings that vary between cells, then ``#i``.

    MLflow's runs table shows the start of a run name: the key's ``env_id=MountainCar-v0,...``
    is the same on every row, so the names lead with what tells the rows apart.
    """
    values: dict[str, list[Any]] = {k: [] for k in CASE_KEYS}
    for t in trials:
        for k in CASE_KEYS:
            values[k].append(getattr(t.config, _FIELDS[k]))
    varying = [k for k in CASE_KEYS if len({(type(v).__name__, v) for v in values[k]}) > 1]
    out = []
    for i, t in enumerate(trials):
        parts = []
        for k in varying:
            v = values[k][i]
            if k == "env.id":
                v = re.sub(r"-v\d+$", "", v.removeprefix("ALE/"))
            parts.append(f"{_NAME_LABELS.get(k, k + '=')}{_fmt(v)}")
        out.append(dataclasses.replace(t, name=" ".join(parts + [f"#{t.index}"])))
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


def machine_memory() -> int:
    """Bytes of memory here: the physical memory, or the cgroup's limit if that is lower."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    for limit in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(limit).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            total = min(total, int(text))
    return total


def trial_memory(plan: TrialPlan) -> dict[str, int]:
    """An estimate of a trial's memory, in bytes, by the ``TrialConfig`` field that drives each part.

    ``m``: the table, ``plan.table_weights`` (``hashing`` when ``none``: the full vector) x
    ``trials.config.BYTES_PER_WEIGHT``; ``tilings``: the tile coder's offsets; ``episodes``: the
    per-episode returns and lengths.  Planning builds no environment beyond reading its spaces.
    """
    config = plan.config
    return {
        "hashing" if plan.hashing == "none" else "m": plan.table_weights * BYTES_PER_WEIGHT,
        "tilings": plan.tilings * max(plan.dims, 1) * 8 * 4,
        "episodes": (config.episodes + config.eval_episodes) * 16,
    }


def _bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:,.0f} {unit}" if unit == "B" else f"{n:,.1f} {unit}"
        n /= 1000
    raise AssertionError("unreachable")


def check_memory(plan: TrialPlan, available: int | None = None) -> None:
    """Raise ConfigError, naming the setting at fault, if one trial would need more than the machine has.

    Each trial running at once holds its own table; this checks one trial against the whole memory
    of the machine that validates (on a cluster, the driver's), so it refuses what can never run.
    """
    config = plan.config
    parts = trial_memory(plan)
    need = sum(parts.values())
    have = machine_memory() if available is None else available
    if need <= have:
        return
    key = max(parts, key=parts.__getitem__)
    if key in ("m", "hashing"):
        per = "" if config.layout == "shared" and config.hashing != "none" else " x actions"
        what = f"m = {config.m:,}{per}" if key == "m" else "the full feature vector (hashing none)"
        why = f"its table of {what} needs {_bytes(parts[key])} at {BYTES_PER_WEIGHT} bytes a weight"
    elif key == "tilings":
        why = f"{plan.tilings:,} tilings need {_bytes(parts[key])}"
    else:
        why = f"{config.episodes + config.eval_episodes:,} episodes of results need {_bytes(parts[key])}"
    raise ConfigError(key, f"a trial would need about {_bytes(need)}: {why}; this machine has {_bytes(have)}")


def _runnable(cell: dict[str, tuple[Any, str]], config: TrialConfig) -> None:
    """Ask the learner whether a cell's configuration can run (bounds, env kwargs, memory), doing no work."""
    try:
        check_memory(plan_trial(config))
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

        import envs.registry  # noqa: F401  (registers the project's own ids: AcrobotBook-v0)

        try:
            import ale_py

            gymnasium.register_envs(ale_py)
        except ImportError:  # pragma: no cover - ale-py is a dependency; without it ALE ids are unknown
            pass
        _ENV_IDS = set(gymnasium.registry)
    if env_id not in _ENV_IDS:
        close = difflib.get_close_matches(env_id, sorted(_ENV_IDS), n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        raise SpecError(origin, f"unknown environment id {_show(env_id)} (not in the gymnasium registry){hint}")
