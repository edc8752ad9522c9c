"""``offboard`` command line: ``run | sim | demo | replicate | plot | faults | campaign | check | tune``.

Each subcommand lives with the package that owns it and registers itself here through a
``register(subparsers)`` function. Only the module of the subcommand being run is imported: ``offboard --help``
and ``offboard --version`` list the subcommands from :data:`_COMMANDS` and import neither numpy nor numba.
Errors a user can fix (bad config, missing file, unreachable port) print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from offboard import __version__
from offboard.errors import UserError

# The modules whose ``register(subparsers)`` adds subcommands, in --help order.
_REGISTRARS: tuple[str, ...] = (
    "offboard.service.cli",
    "sim_bridge.cli",
    "offboard.replicate",
    "offboard.plots",
    "offboard.faults",
    "offboard.check",
    "offboard.tune",
    "offboard.evaluation.cli",
)

# Each subcommand: (name, registering module, one-line help as its module registers it). The top-level help is
# drawn from this table, so that listing the subcommands imports none of them (tests check it against the
# registrars).
_COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("run", "offboard.service.cli", "fly the neuro-adaptive backstepping law over a MAVLink link"),
    ("demo", "offboard.service.cli", "emulator + service over loopback UDP: the paper's flight, end to end"),
    ("sim", "sim_bridge.cli", "run the PX4-like MAVLink vehicle emulator"),
    ("replicate", "offboard.replicate", "offline replication of the paper's Section V (figures, metrics, CSV)"),
    ("plot", "offboard.plots", "draw the paper's Figures 1-6 from a replication or a flight log directory"),
    ("faults", "offboard.faults", "fly the link-fault scenarios against the emulator and print the table"),
    ("check", "offboard.check", "Theorem 1's margins and the law's poles at hover for a controller config"),
    ("tune", "offboard.tune", "write a controller config whose poles suit a vehicle file"),
    ("campaign", "offboard.evaluation.cli", "fly a robustness campaign (controllers × missions × scenarios × seeds)"),
)


def _base_parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    parser = argparse.ArgumentParser(
        prog="offboard",
        description="Neuro-adaptive backstepping offboard controller for PX4/MAVLink, and its PX4-like emulator.",
    )
    parser.add_argument("--version", action="version", version=f"offboard {__version__}")
    return parser, parser.add_subparsers(dest="command", metavar="COMMAND")


def _register(module_name: str, sub: argparse._SubParsersAction) -> None:
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            return  # that part of the tool is not installed in this tree
        raise
    module.register(sub)


def build_parser(command: str | None = None, *, listing_only: bool = False) -> argparse.ArgumentParser:
    """The command line's parser.

    Parameters
    ----------
    command
        Register only the module of this subcommand (the others are listed by name and help, not imported).
    listing_only
        Import no subcommand module at all: enough for ``--help`` and ``--version``.
    """
    parser, sub = _base_parser()
    if listing_only or command is not None:
        owner = next((module for name, module, _ in _COMMANDS if name == command), None)
        if owner is not None and not listing_only:
            _register(owner, sub)
        for name, _, text in _COMMANDS:
            if name not in sub.choices:
                sub.add_parser(name, help=text, add_help=False)
        return parser
    for module_name in _REGISTRARS:
        _register(module_name, sub)
    return parser


def _parser_for(argv: Sequence[str]) -> argparse.ArgumentParser:
    """The parser that ``argv`` needs: the chosen subcommand's module only, or just the listing."""
    command = next((a for a in argv if not a.startswith("-")), None)
    if command in {name for name, _, _ in _COMMANDS}:
        return build_parser(command)
    return build_parser(listing_only=True)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser_for(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except (UserError, FileNotFoundError, PermissionError) as exc:
        print(f"offboard {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (FileExistsError, NotADirectoryError) as exc:  # an output directory where a file is (e.g. --out FILE)
        print(f"offboard {args.command}: error: {exc.filename}: a file is where a directory must be",
              file=sys.stderr)
        return 2
    except Exception as exc:
        from offboard.configtools import ConfigError

        if not isinstance(exc, ConfigError):
            raise
        print(f"offboard {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"offboard {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
