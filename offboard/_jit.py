"""Optional Numba compilation.

The control law, the plants and the frame conversions are written as plain numpy/scalar Python that Numba
compiles (`njit`, cached on disk). Numba is what lets one controller step run in microseconds and the 60 s
replication in a fraction of a second (see ``bench/``). Set ``OFFBOARD_NO_JIT=1`` (or ``NUMBA_DISABLE_JIT=1``)
to run the very same functions as pure Python, e.g. for debugging; results are identical to rounding.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

JIT_ENABLED = os.environ.get("OFFBOARD_NO_JIT", "") not in ("1", "true", "yes")

if JIT_ENABLED:
    try:
        import numba as _numba
    except ImportError:  # pragma: no cover - numba is a declared dependency
        JIT_ENABLED = False


def njit(*args: Any, **kwargs: Any) -> Any:
    """``numba.njit`` when available and enabled, else the identity decorator (same signature)."""
    if JIT_ENABLED:
        return _numba.njit(*args, **kwargs)
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return args[0]

    def identity(fn: F) -> F:
        return fn

    return identity
