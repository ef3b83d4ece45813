"""The ``sweep`` command: one sub-command per module in ``COMMANDS``.

Each command module exposes ``add_parser(subparsers)``, which registers its sub-parser and sets
``func`` (taking the parsed namespace, returning an exit code).  Usage errors exit with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = ("sweep.trial_cmd", "sweep.run_cmd", "sweep.report_cmd", "sweep.bias_cmd")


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
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
