"""``offboard`` command line: ``run | sim | demo | replicate | plot | faults``.

Each subcommand lives with the package that owns it and registers itself here through a
``register(subparsers)`` function; heavy imports happen inside the handlers, so ``offboard --help`` is fast.
Errors a user can fix (bad config, missing file, unreachable port) print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from offboard.configtools import ConfigError

# (module, attribute) of each subcommand group's register function, in --help order.
_REGISTRARS: tuple[str, ...] = (
    "offboard.service.cli",
    "sim_bridge.cli",
    "offboard.replicate",
    "offboard.plots",
    "offboard.faults",
)


class UserError(Exception):
    """An error with a one-line message for the user (exit status 2)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="offboard",
        description="Neuro-adaptive backstepping offboard controller for PX4/MAVLink, and its PX4-like emulator.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in _REGISTRARS:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # that part of the tool is not installed in this tree
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except (ConfigError, UserError, FileNotFoundError, PermissionError) as exc:
        print(f"offboard {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"offboard {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
