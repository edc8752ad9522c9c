"""The error a user can fix: one line, exit status 2 (``offboard.cli`` prints it). The base of the project: imports
nothing of it, so that any layer may raise it."""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(Exception):
    """An error with a one-line message for the user (exit status 2)."""
