"""The ``sweep`` command: one sub-command per module in ``COMMANDS``.

Each command module exposes ``add_parser(subparsers)``, which registers its sub-parser and sets
``func`` (taking the parsed namespace, returning an exit code).  Usage errors exit with code 2:
argparse's own, and any ``UsageError`` a command raises before it starts work.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys

COMMANDS = ("sweep.trial_cmd", "sweep.run_cmd", "sweep.report_cmd", "sweep.bias_cmd", "sweep.theory_cmd")


class UsageError(Exception):
    """Bad input, found before any work started: printed as ``sweep COMMAND: message``, exit code 2."""


def load_spec_or_fail(path: str):
    """``sweep.spec.load_spec(path)``, with a SpecError turned into a UsageError naming file and key."""
    from sweep.spec import SpecError, load_spec

    try:
        return load_spec(path)
    except SpecError as err:
        raise UsageError(f"{path}: {err.key}: {err.reason}") from None


def add_tracking_uri(parser: argparse.ArgumentParser, store_required: bool = True) -> None:
    """The ``--tracking-uri`` option, the same for every command that reads or writes MLflow.

    ``store_required=False`` (``sweep bias``): with neither the flag nor ``MLFLOW_TRACKING_URI``,
    nothing is logged.  Resolve the value with ``tracking_uri_or_fail``.
    """
    fallback = "sqlite:///mlflow.db here" if store_required else "log nothing"
    parser.add_argument(
        "--tracking-uri",
        default=None,
        metavar="URI",
        help=f"MLflow tracking URI: sqlite:///PATH or http://HOST:PORT (default: MLFLOW_TRACKING_URI, else {fallback})",
    )


def tracking_uri_or_fail(given: str | None, store_required: bool = True) -> str | None:
    """``sweep.tracking.resolve_tracking_uri(given)``, with its TrackingError turned into a UsageError.

    With ``store_required=False``, None when neither ``given`` nor ``MLFLOW_TRACKING_URI`` names a store.
    """
    from sweep.store_uri import TrackingError, resolve_tracking_uri  # no MLflow import: some commands open no store

    if not store_required and not (given or os.environ.get("MLFLOW_TRACKING_URI")):
        return None
    try:
        return resolve_tracking_uri(given)
    except TrackingError as err:
        raise UsageError(f"--tracking-uri: {err}") from None


class Parser(argparse.ArgumentParser):
    """Usage errors are one line naming the argument, and exit with code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="sweep",
        description="Hashed linear SARSA(lambda) (standard vs tug-of-war hashing): trials, sweeps, reports.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


# A value such as -1.2,-0.07 (negative tile bounds).  argparse takes any token that starts with '-'
# and is not a plain negative number for an option, and so refuses ``--low -1.2,-0.07``.
_NEGATIVE_VALUES = re.compile(r"^-(\d|\.\d)[\d.eE+-]*(,[-+]?(\d|\.\d)[\d.eE+-]*)*$")


def _join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--low -1.2,-0.07`` -> ``--low=-1.2,-0.07``, for every option that takes a value."""
    takes_value = set()
    for action in parser._subparsers._group_actions[0].choices.values() if parser._subparsers else ():
        for a in action._actions:
            if a.option_strings and a.nargs is None and not isinstance(a, argparse._StoreConstAction):
                takes_value.update(a.option_strings)
    out: list[str] = []
    for token in argv:
        if out and out[-1] in takes_value and _NEGATIVE_VALUES.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(parser, sys.argv[1:] if argv is None else list(argv)))
    try:
        return int(args.func(args) or 0)
    except UsageError as err:
        print(f"sweep {args.command}: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader went away (``sweep run FILE --dry-run | head``): stop quietly, as Unix tools do.
        # stdout is pointed at /dev/null so that the interpreter's final flush cannot fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE


if __name__ == "__main__":
    # ``python -m sweep.cli`` runs this file as __main__, a second copy of the module: the commands
    # raise sweep.cli.UsageError, which only the canonical module's main() catches.
    from sweep.cli import main as _main

    sys.exit(_main())
