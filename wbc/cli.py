"""The `wbc` command: one subcommand per standard job.

Each subcommand lives in `wbc/commands/<name>.py` and exposes `HELP` (one line),
`configure(parser)` and `run(args) -> int`. Command modules import their heavy
dependencies inside `run`, so `wbc --help` stays fast. Any `WbcError` is printed
as one line on stderr and the command exits with status 2 (no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from wbc.exceptions import WbcError

#: subcommand name -> module implementing it
COMMANDS: dict[str, str] = {
    "slip": "wbc.commands.slip",
    "bench": "wbc.commands.bench",
    "live": "wbc.commands.live",
    "walk": "wbc.commands.walk",
    "reproduce": "wbc.commands.reproduce",
    "robustness": "wbc.commands.robustness",
}


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (``wbc walk: error: ...``), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of `wbc` with every registered subcommand."""
    from wbc import __version__

    parser = _Parser(
        prog="wbc", description="Whole-body control on the bipedal SLIP template."
    )
    parser.add_argument("--version", action="version", version=f"wbc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.configure(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `wbc` console script; returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (one line, status 2)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args._run(args) or 0)
    except WbcError as exc:
        print(f"wbc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"wbc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
