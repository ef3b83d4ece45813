"""``sweep trial``: run one trial locally, with no Ray and no MLflow."""

from __future__ import annotations

import argparse
import json
import sys
import time
import typing
from typing import Any

from trials.config import SETTINGS, ConfigError, TrialConfig, default_eval_episodes, is_atari, not_applicable, setting
from trials.episodes import training_share


def flag(field_name: str) -> str:
    """The flag a user typed for a ``TrialConfig`` field, so that errors name what the user wrote."""
    try:
        return setting(field_name).flag
    except KeyError:
        return "--" + field_name.replace("_", "-")


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _ints(text: str) -> int | tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or comma-separated integers, got {text!r}") from None
    return values[0] if len(values) == 1 else values


def _kwarg(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


# How ``sweep trial`` reads each kind of setting from text, by the field's type.
def _parse_kinds() -> dict[object, object]:
    return {
        str: str,
        int: int,
        int | None: int,
        float: float,
        int | tuple[int, ...] | None: _ints,
        tuple[float, ...] | None: _floats,
        dict[str, Any]: _kwarg,
    }


def _is_tuple(t: object) -> bool:
    """``tuple[...]``, alone or in a union (``int | tuple[int, ...] | None``)."""
    return typing.get_origin(t) is tuple or any(typing.get_origin(a) is tuple for a in typing.get_args(t))


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "trial",
        help="run one trial locally (no Ray, no MLflow)",
        description="Train hashed linear SARSA(lambda) on one environment, then evaluate with alpha = 0.",
    )
    kinds = _parse_kinds()
    for s in SETTINGS:
        extra: dict[str, object] = {}
        if typing.get_origin(s.type) is dict:
            extra = dict(action="append", metavar="KEY=VALUE")
        elif s.choices is not None:
            extra = dict(choices=s.choices)
        elif _is_tuple(s.type):
            extra = dict(metavar="N or N1,N2,..." if int in typing.get_args(s.type) else "V1,V2,...")
        else:
            extra = dict(metavar=s.param.upper())
        shown = (
            ""
            if s.default is None or typing.get_origin(s.type) is dict or s.field == "eval_episodes"
            else (f" (default: {s.default})")
        )
        where = {"tiles": " [not Atari]", "atari": " [Atari only]"}.get(s.only or "", "")
        # SUPPRESS: only the flags the user gave reach the namespace, so that a setting that does
        # not apply to the environment is refused when given, and otherwise TrialConfig's default holds.
        p.add_argument(
            s.flag,
            dest=s.field,
            type=kinds[s.type],
            default=argparse.SUPPRESS,
            help=s.help.replace("%", "%%") + shown + where,
            **extra,
        )
    p.add_argument("--json", action="store_true", help="print one JSON summary as the last line")
    p.set_defaults(func=run, _parser=p)


def config_from_args(args: argparse.Namespace) -> TrialConfig:
    """The TrialConfig of the flags given; raises ConfigError naming a flag that does not apply."""
    given = {s.field: getattr(args, s.field) for s in SETTINGS if hasattr(args, s.field)}
    env_id = given.get("env_id", setting("env_id").default)
    for name in given:
        why = not_applicable(name, is_atari(env_id))
        if why is not None:
            raise ConfigError(name, f"{why} ({env_id})")
    if "env_kwargs" in given:
        given["env_kwargs"] = dict(given["env_kwargs"])
    given.setdefault("eval_episodes", default_eval_episodes(env_id))
    return TrialConfig(**given)


def run(args: argparse.Namespace) -> int:
    from sweep.spec import check_memory
    from trials.plan import plan_trial

    try:
        config = config_from_args(args)
        plan = plan_trial(config)
        check_memory(plan)
    except ConfigError as err:
        args._parser.error(f"{flag(err.key)}: {err.reason}")
    except Exception as err:  # gymnasium.make refusing the env or its kwargs, or a missing dependency
        # One line, as for any bad argument: the environment is the user's input, not our bug.
        what = "--env-kwarg" if config.env_kwargs else "--env"
        reason = " ".join(str(err).split())
        args._parser.error(f"{what}: {config.env_id} cannot be built: {type(err).__name__}: {reason}")
    from trials.trial import run_trial  # after the checks: it loads numba, which a refused input need not wait for

    bar = None if args.json else _Bar(sys.stderr)
    result = run_trial(plan, progress=bar)
    if bar is not None:
        bar.close(result.outcome, int(result.episode_returns.size))
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
    else:
        width = max(len(k) for k in summary)
        for key, value in summary.items():
            shown = f"{value:.4g}" if isinstance(value, float) else value
            print(f"{key:<{width}}  {shown}")
    return 0


class _Bar:
    """A one-line progress bar on a terminal stream: episodes, agent steps/s, ETA."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.t0 = time.perf_counter()
        self.tty = stream.isatty()
        self.last = 0.0
        self.total = 0
        self.steps = 0
        self.share = 0.0
        # numba loads the learner from its cache; only the first run on a machine compiles it
        self.stream.write("sweep trial: starting (the first run on a machine compiles the learner, ~30 s, once)\n")
        self.stream.flush()

    def __call__(self, done: int, total: int, steps: int, budget: int) -> None:
        now = time.perf_counter()
        share = training_share(done, total, steps, budget)
        if not self.tty and now - self.last < 5 and share < 1.0:
            return
        self.last = now
        self.total, self.steps, self.share = total, steps, share
        elapsed = now - self.t0
        rate = steps / elapsed if elapsed > 0 else 0.0
        eta = elapsed * (1.0 - share) / share if share > 0 else float("nan")
        filled = int(30 * share)
        of_budget = f" {steps:,}/{budget:,} steps" if budget > 0 else ""
        line = (
            f"[{'#' * filled}{'.' * (30 - filled)}] {done}/{total} episodes{of_budget}  {rate:,.0f} steps/s  "
            f"ETA {eta:.0f}s"
        )
        self.stream.write(("\r" if self.tty else "") + line + ("" if self.tty else "\n"))
        self.stream.flush()

    def close(self, outcome: str, episodes: int) -> None:
        """The last line says how training ended, not an ETA for episodes that will never run."""
        total = max(self.total, episodes)
        share = self.share if outcome == "diverged" else 1.0  # trained: to the episodes or the step budget
        filled = int(30 * share)
        ending = "diverged: learning stopped" if outcome == "diverged" else "trained"
        line = f"[{'#' * filled}{'.' * (30 - filled)}] {episodes}/{total} episodes  {ending}"
        self.stream.write(("\r\033[K" if self.tty else "") + line + "\n")
        self.stream.flush()
