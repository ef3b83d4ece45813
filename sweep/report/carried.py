"""Trials carried in a report's ``trials.csv`` rather than in an MLflow store.

A paper-scale sweep outlives the machine it started on: its store lives outside the checkout, and a
new machine starts with none.  What every report commits is ``trials.csv``, one row per FINISHED
trial with its numbers and seeds.  ``carried_runs`` reads such files back as trial runs, in the shape
``mlflow.search_runs`` gives, so that ``sweep report FILE --trials-csv CSV`` reports the trials of the
store and of the files together: the parts of a sweep run on different machines make one report.
``sweep run FILE --trials-csv CSV`` leaves the same trials out (``carried_keys``), as done elsewhere.

A row is taken only if it is one of the sweep file's own trials: its key is in the file's plan, and its
cell, trial index, grid values and both seeds are the ones the file derives for that key.  Its other
params are the plan's.  A key given twice (in two files, or in a file and the store) must carry the same
numbers, so that a part run again elsewhere confirms the first run instead of silently replacing it.
The same code and seeds give the same numbers to the last bit (the reference trials test this), so the
comparison is exact.

Carried rows have no artifacts.  The Atari learning curves, which read every episode of a trial, take
a carried trial's episodes from ``curves.csv.gz`` beside its trials.csv (which the report writes for Atari
runs), and leave out, with a note, a carried trial that has none there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from sweep.report.summary import METRICS, VALUE_METRICS
from sweep.spec import SweepSpec
from sweep.tracking import TAG_CELL, TAG_KEY, TAG_ROLE, TAG_TRIAL, TrackingError, trial_params

__all__ = [
    "CARRIED",
    "CURVES_FILE",
    "CarriedError",
    "carried_curves",
    "carried_keys",
    "carried_runs",
    "is_carried",
    "merge_runs",
    "trial_keys",
]

CARRIED = "carried"
"""The ``run_id`` prefix of a carried row (``carried:FILE:LINE``): it has no run in any store."""

CURVES_FILE = "curves.csv.gz"
"""Every episode of the Atari trials a report drew (``CURVE_COLUMNS``), beside its trials.csv."""

CURVE_COLUMNS = ("key", "episode", "return", "length")

_NUMBERS = ("steps", *METRICS, *VALUE_METRICS)
"""The per-trial numbers ``trial_values`` reads from a run's metrics, as trials.csv names them."""

_TIMES = ("seconds",)
"""Carried like ``_NUMBERS``, but never compared: the same trial run again elsewhere takes another time."""

_REQUIRED = ("key", "cell", "trial", "outcome", "seed", "hash_seed", "env_id", "hashing", "m", "alpha", "steps")


class CarriedError(TrackingError):
    """A trials.csv that cannot be carried into the report: not this sweep's, or in conflict."""


def carried_runs(spec: SweepSpec, paths: Sequence[str | Path]) -> pd.DataFrame:
    """The rows of ``paths`` (trials.csv files) as FINISHED trial runs of ``spec``; refused with
    ``CarriedError`` (naming the file, line and column) unless every row is one of ``spec``'s trials."""
    plan = {t.key: t for t in spec.trials}
    rows: dict[str, dict] = {}
    where: dict[str, str] = {}
    for path in paths:
        frame = _read(Path(path))
        for i, row in enumerate(frame.to_dict("records")):
            at = f"{path}, line {i + 2}"  # line 1 is the header
            run = _as_run(spec, plan, row, at)
            key = row["key"]
            if key in rows:
                _same_numbers(rows[key], run, f"{where[key]} and {at}")
                continue
            rows[key], where[key] = run, at
    return pd.DataFrame(list(rows.values()))


def carried_keys(spec: SweepSpec, paths: Sequence[str | Path]) -> set[str]:
    """The keys of the trials ``paths`` carry (checked as ``carried_runs`` checks them): ``sweep run
    --trials-csv`` leaves these out, as done elsewhere."""
    return trial_keys(carried_runs(spec, paths))


def trial_keys(runs: pd.DataFrame) -> set[str]:
    """The trial keys of ``runs`` (the shape ``mlflow.search_runs`` gives)."""
    return set(runs[f"tags.{TAG_KEY}"]) if not runs.empty else set()


def is_carried(runs: pd.DataFrame) -> pd.Series:
    """Which of ``runs`` came from a trials.csv (``carried_runs``), not from a store."""
    return runs["run_id"].astype(str).str.startswith(CARRIED + ":")


def carried_curves(paths: Sequence[str | Path], keys: set[str]) -> pd.DataFrame:
    """The episodes of the trials ``keys`` from the ``CURVES_FILE`` beside each of ``paths`` (where there is
    one); a trial whose episodes two files both hold must have the same ones (``CarriedError``)."""
    found: dict[str, pd.DataFrame] = {}
    where: dict[str, Path] = {}
    for path in paths:
        file = Path(path).with_name(CURVES_FILE)
        if not file.is_file():
            continue
        try:
            frame = pd.read_csv(file, dtype={"key": str})
        except (OSError, ValueError) as err:
            raise CarriedError(f"{file}: cannot be read ({err})") from None
        if list(frame.columns) != list(CURVE_COLUMNS):
            raise CarriedError(f"{file}: expected the columns {', '.join(CURVE_COLUMNS)}")
        for key, episodes in frame[frame["key"].isin(keys)].groupby("key"):
            episodes = episodes.sort_values("episode").reset_index(drop=True)
            if key in found and not found[key].equals(episodes):
                raise CarriedError(f"trial {key} has different episodes in {where[key]} and {file}")
            found[key], where[key] = episodes, file
    if not found:
        return pd.DataFrame(columns=list(CURVE_COLUMNS))
    return pd.concat(found.values(), ignore_index=True)


def merge_runs(store: pd.DataFrame, carried: pd.DataFrame) -> pd.DataFrame:
    """The store's trial runs and the carried ones whose key has no FINISHED run there.

    A key FINISHED in both must carry the same numbers (``CarriedError`` otherwise).
    """
    if carried.empty:
        return store
    key = f"tags.{TAG_KEY}"
    if store.empty or key not in store:
        return carried.reset_index(drop=True)
    fin = store[store["status"] == "FINISHED"].drop_duplicates(key).set_index(key)
    both = carried[carried[key].isin(fin.index)]
    for run in both.to_dict("records"):
        _same_numbers(fin.loc[run[key]].to_dict(), run, f"the store and {run['run_id'][len(CARRIED) + 1 :]}")
    extra = carried[~carried[key].isin(fin.index)]
    return pd.concat([store, extra], ignore_index=True) if not extra.empty else store


def _read(path: Path) -> pd.DataFrame:
    try:
        # Seeds are 64-bit values, kept as the text trials.csv wrote (and trial_params logs).
        frame = pd.read_csv(path, dtype={"seed": str, "hash_seed": str, "key": str, "cell": str})
    except (OSError, ValueError) as err:
        raise CarriedError(f"{path}: cannot be read as a trials.csv ({err})") from None
    missing = [c for c in _REQUIRED if c not in frame]
    if missing:
        raise CarriedError(f"{path}: not a report's trials.csv (no column {', '.join(missing)})")
    return frame


def _as_run(spec: SweepSpec, plan: dict, row: dict, at: str) -> dict:
    trial = plan.get(row["key"])
    if trial is None:
        raise CarriedError(f"{at}: key: {row['key']!r} is not a trial of sweep {spec.name!r}")
    params = trial_params(trial.config, spec.feature_kind)
    expected = {
        "cell": trial.cell,
        "trial": str(trial.index),
        "seed": params["seed"],
        "hash_seed": params["hash_seed"],
        "env_id": params["env_id"],
        "hashing": params["hashing"],
        "m": params["m"],
    }
    for column, want in expected.items():
        if str(row[column]) != want:
            raise CarriedError(f"{at}: {column}: {row[column]!r}, where sweep {spec.name!r} has {want!r} for this key")
    if float(row["alpha"]) != float(params["alpha"]):
        raise CarriedError(f"{at}: alpha: {row['alpha']}, where sweep {spec.name!r} has {params['alpha']}")
    run = {
        "run_id": f"{CARRIED}:{at}",
        "status": "FINISHED",
        "start_time": pd.Timestamp(0, tz="UTC"),
        f"tags.{TAG_ROLE}": "trial",
        f"tags.{TAG_KEY}": trial.key,
        f"tags.{TAG_CELL}": trial.cell,
        f"tags.{TAG_TRIAL}": str(trial.index),
        "tags.outcome": str(row["outcome"]),
        **{f"params.{k}": v for k, v in params.items()},
    }
    for name in (*_NUMBERS, *_TIMES):  # a trials.csv written before a column existed lacks it
        value = row.get(name, math.nan)
        if value is not None and not pd.isna(value):
            run[f"metrics.{name}"] = float(value)
    return run


def _same_numbers(first: dict, second: dict, where: str) -> None:
    """Refuse two records of one trial that differ in outcome or in any per-trial number."""
    key = second[f"tags.{TAG_KEY}"]
    if str(first.get("tags.outcome")) != str(second.get("tags.outcome")):
        raise CarriedError(
            f"trial {key} is recorded twice with different outcomes ({first.get('tags.outcome')} and "
            f"{second.get('tags.outcome')}), in {where}"
        )
    for name in _NUMBERS:
        a, b = first.get(f"metrics.{name}", math.nan), second.get(f"metrics.{name}", math.nan)
        a = math.nan if a is None else float(a)
        b = math.nan if b is None else float(b)
        if math.isnan(a) and math.isnan(b):
            continue
        if math.isnan(a) or math.isnan(b):
            continue  # one record predates the metric (a store of an older version): nothing to compare
        if a != b:
            raise CarriedError(f"trial {key} is recorded twice with different {name} ({a!r} and {b!r}), in {where}")
