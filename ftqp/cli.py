"""The ``ftqp`` command line.

Each subcommand lives in its own module of :mod:`ftqp.commands`, which
provides ``add_parser(subparsers)`` and ``run(args) -> int``.

Joints are numbered 1..n on the command line and in reports, as in the paper;
the Python API is 0-based.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .errors import FtqpError

COMMANDS = ("paper", "map", "solvers", "simulate", "bench", "atlas", "models")
"""Modules of :mod:`ftqp.commands`, one per subcommand, in the order of ``--help``."""

NESTED = {"atlas": ("show",)}
"""Subcommands of a subcommand (``ftqp atlas show``), each with a parser and a help of its own.

Their command's first positional otherwise names an arm, which rules out argparse's
nested subparsers; ``module.nested_parser(name)`` builds the parser of ``ftqp CMD NAME``.
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ftqp",
        description="Fault-tolerant velocity mapping for redundant manipulators. "
        "Joints are numbered 1..n on the command line, as in the paper "
        "(the Python API is 0-based).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"ftqp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"ftqp.commands.{name}")
        p = module.add_parser(sub)
        p.set_defaults(_run=module.run)
    return parser


def parser_for(argv: list[str]) -> tuple[argparse.ArgumentParser, list[str]]:
    """The parser of the command line ``argv`` and the arguments it parses: ``ftqp``'s, or a nested command's."""
    if len(argv) >= 2 and argv[1] in NESTED.get(argv[0], ()):
        module = importlib.import_module(f"ftqp.commands.{argv[0]}")
        return module.nested_parser(argv[1]), argv[2:]
    return build_parser(), argv


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser, rest = parser_for(argv)
    except KeyboardInterrupt:  # Ctrl-C while the commands load
        print("ftqp: interrupted", file=sys.stderr)
        return 130
    args = parser.parse_args(rest)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except FtqpError as exc:
        print(f"ftqp {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # Ctrl-C: one line and the shell's code for SIGINT; commands that write files leave nothing partial.
        print(f"ftqp {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Output piped into `head` and the like: stop quietly, as Unix tools do.
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
