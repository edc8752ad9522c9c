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
from pathlib import Path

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


def signing_key_option(path: Path | None, flag: str = "--signing-key") -> bytes | None:
    """The 32-byte MAVLink 2 signing key of a ``--signing-key FILE`` option (None without the option).

    The one check of a key file for every subcommand (``offboard.link.signing.load_signing_key``: a regular
    file of the user's own, mode 600 or stricter, 32 raw bytes or 64 hex digits).

    Raises
    ------
    UserError
        One line naming the flag and what is wrong with the file (never its content).
    """
    if path is None:
        return None
    from offboard.link.signing import load_signing_key

    try:
        return load_signing_key(path)
    except (OSError, ValueError) as exc:
        raise UserError(f"{flag}: {exc}") from None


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
