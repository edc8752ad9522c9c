"""Optional Numba compilation, its on-disk cache, and the warm-up that fills it.

The control law, the plants and the frame conversions are written as plain numpy/scalar Python that Numba
compiles (`njit`, cached on disk). Numba is what lets one controller step run in microseconds and the 60 s
replication in a fraction of a second (see ``bench/``). Set ``OFFBOARD_NO_JIT=1`` (or ``NUMBA_DISABLE_JIT=1``)
to run the very same functions as pure Python, e.g. for debugging; results are identical to rounding.

The cache directory is keyed by a hash of the sources (``~/.cache/offboard/numba/<hash>``, or
``$NUMBA_CACHE_DIR`` when set). It is chosen when this module is imported, which is before any kernel is
defined; when numba was imported first, its configuration is reloaded so that the choice still holds.

:func:`warm_up` compiles (or, on a warm cache, loads) a set of kernels before anything time-critical starts, and
says so in one line when it has to compile. ``python -m offboard.warm`` (an application, ``make warm``) warms every
kernel of the project (the service's control step, the replication, the emulator): ``make run`` and ``make test`` do
that first. It then deletes the caches of older source trees beside this one (:func:`prune_caches`;
``OFFBOARD_KEEP_CACHES=1`` keeps them). This module imports nothing of the project: every layer may use it.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

JIT_ENABLED = os.environ.get("OFFBOARD_NO_JIT", "") not in ("1", "true", "yes")



def source_keyed_cache_dir() -> str:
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


def _choose_cache_dir() -> None:
    """Point Numba's cache at the source-keyed directory (unless the user set ``NUMBA_CACHE_DIR``).

    Numba reads ``NUMBA_CACHE_DIR`` when it is imported; if it was imported before this module, its
    configuration is reloaded from the environment, so cached kernels never land in ``__pycache__``.
    """
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = source_keyed_cache_dir()
    config = sys.modules.get("numba.core.config")
    if config is not None and getattr(config, "CACHE_DIR", None) != os.environ["NUMBA_CACHE_DIR"]:
        config.reload_config()


if JIT_ENABLED:
    _choose_cache_dir()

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


COMPILING_LINE = "compiling control kernels (first run only) …"


def cache_dir() -> Path | None:
    """Numba's cache directory for this source tree (None when compilation is off)."""
    return Path(os.environ["NUMBA_CACHE_DIR"]) if JIT_ENABLED else None


def prune_caches(current: Path, keep: int = 4, min_age_s: float = 3600.0, now_s: float | None = None) -> list[Path]:
    """Delete the cache directories of other source trees beside ``current`` (each edit or upgrade of the sources
    starts a new one, ~10 MB each): all but the ``keep`` most recently used, and none used in the last
    ``min_age_s`` (another checkout may be running from it). Returns the directories deleted.

    Only directories named as :func:`source_keyed_cache_dir` names them (16 hex digits) are touched."""
    import shutil
    import time

    now = time.time() if now_s is None else now_s
    others = [d for d in current.parent.iterdir() if d.is_dir() and d != current and len(d.name) == 16
              and all(c in "0123456789abcdef" for c in d.name)]
    others.sort(key=lambda d: d.stat().st_mtime, reverse=True)
    stale = [d for d in others[max(keep - 1, 0):] if now - d.stat().st_mtime > min_age_s]
    for d in stale:
        shutil.rmtree(d, ignore_errors=True)
    return stale


def warm_up(work: Callable[[], object], name: str, say: Callable[[str], None] | None = print) -> bool:
    """Run ``work()`` now, so that every kernel it calls is compiled (or loaded from the cache) before anything
    time-critical starts (a clock, a heartbeat, a control loop).

    When the cache has not been warmed for ``name`` yet (a fresh clone, an edit of the sources), ``say`` gets
    :data:`COMPILING_LINE` first; a marker file records that ``name`` is warm. Without compilation
    (``OFFBOARD_NO_JIT=1``) nothing is run.

    Parameters
    ----------
    work
        Calls the kernels to warm (its result is ignored).
    name
        What is warmed (the marker file's name: letters, digits, ``-`` and ``_``).
    say
        Receives the one line (None: silent).

    Returns
    -------
    bool
        True when the kernels had to be compiled (the cache was cold for ``name``).
    """
    directory = cache_dir()
    if directory is None:
        return False
    marker = directory / f"warm-{name}"
    cold = not marker.is_file()
    if cold and say is not None:
        say(COMPILING_LINE)
    work()
    if cold:
        try:
            directory.mkdir(parents=True, exist_ok=True)
            marker.touch()
        except OSError:  # a read-only cache: compiled again next time, nothing worse
            pass
    return cold
