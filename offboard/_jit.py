"""Optional Numba compilation.

The control law, the plants and the frame conversions are written as plain numpy/scalar Python that Numba
compiles (`njit`, cached on disk). Numba is what lets one controller step run in microseconds and the 60 s
replication in a fraction of a second (see ``bench/``). Set ``OFFBOARD_NO_JIT=1`` (or ``NUMBA_DISABLE_JIT=1``)
to run the very same functions as pure Python, e.g. for debugging; results are identical to rounding.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

JIT_ENABLED = os.environ.get("OFFBOARD_NO_JIT", "") not in ("1", "true", "yes")



def _source_keyed_cache_dir() -> str:
    """A Numba cache directory keyed by a hash of the project's sources.

    Numba invalidates a cached function when its own file changes, not when a compiled function it calls (in
    another module) changes; keying the whole cache by the sources makes every edit or upgrade start clean.
    """
    digest = hashlib.sha256()
    root = Path(__file__).resolve().parent.parent
    for package in ("offboard", "sim_bridge"):
        for path in sorted((root / package).rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "offboard" / "numba"
    return str(base / digest.hexdigest()[:16])


if JIT_ENABLED and "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = _source_keyed_cache_dir()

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
