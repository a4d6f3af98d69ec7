"""The `rattlejax` command line. Each subcommand lives in its own module `_cli_<name>.py`
exposing `register(subparsers)`, which adds a parser whose `func(args) -> int` runs it."""

from __future__ import annotations

import argparse
import importlib
import sys

# Subcommand modules, in the order `--help` lists them.
_COMMANDS = ("simulate", "demo", "modes", "identify", "sweep", "plot", "design", "harvest", "sensor", "animate")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rattlejax",
        description="Differentiable rattleback simulator (Nanda, Singla & Karami 2016). SI units, Hz for frequencies.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"rattlejax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMANDS:
        try:
            mod = importlib.import_module(f"rattlejax._cli_{name}")
        except ModuleNotFoundError as e:  # a subcommand not built yet
            if e.name != f"rattlejax._cli_{name}":
                raise
            continue
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ValueError as e:  # bad input: a clear message, no traceback
        print(f"rattlejax {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`
        sys.stderr.close()
        return 0
