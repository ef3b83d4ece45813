"""The ``sweep`` command: one sub-command per module in ``COMMANDS``.

Each command module exposes ``add_parser(subparsers)``, which registers its sub-parser and sets
``func`` (taking the parsed namespace, returning an exit code).  Usage errors exit with code 2:
argparse's own, and any ``UsageError`` a command raises before it starts work.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

COMMANDS = ("sweep.trial_cmd", "sweep.run_cmd", "sweep.report_cmd", "sweep.bias_cmd")


class UsageError(Exception):
    """Bad input, found before any work started: printed as ``sweep COMMAND: message``, exit code 2."""


def load_spec_or_fail(path: str):
    """``sweep.spec.load_spec(path)``, with a SpecError turned into a UsageError naming file and key."""
    from sweep.spec import SpecError, load_spec

    try:
        return load_spec(path)
    except SpecError as err:
        raise UsageError(f"{path}: {err.key}: {err.reason}") from None


def tracking_uri_or_fail(given: str | None) -> str:
    """``sweep.tracking.resolve_tracking_uri(given)``, with its TrackingError turned into a UsageError."""
    from sweep.tracking import TrackingError, resolve_tracking_uri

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


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
    sys.exit(main())
