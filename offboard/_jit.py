"""Optional Numba compilation, its on-disk cache, and the warm-up that fills it.

The control law, the plants and the frame conversions are written as plain numpy/scalar Python that Numba
compiles (`njit`, cached on disk). Numba is what lets one controller step run in microseconds and the 60 s
replication in a fraction of a second (see ``bench/``). Set ``OFFBOARD_NO_JIT=1`` (or ``NUMBA_DISABLE_JIT=1``)
to run the very same functions as pure Python, e.g. for debugging; results are identical to rounding.

The cache directory is keyed by a hash of the sources (``~/.cache/offboard/numba/<hash>``, or
``$NUMBA_CACHE_DIR`` when set). It is chosen when this module is imported, which is before any kernel is
defined; when numba was imported first, its configuration is reloaded so that the choice still holds.

:func:`warm_up` compiles (or, on a warm cache, loads) a set of kernels before anything time-critical starts, and
says so in one line when it has to compile. ``python -m offboard._jit`` warms every kernel of the project (the
service's control step, the replication, the emulator): ``make run`` and ``make test`` do that first. It then
deletes the caches of older source trees beside this one (:func:`prune_caches`; ``OFFBOARD_KEEP_CACHES=1`` keeps
them).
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


def _choose_cache_dir() -> None:
    """Point Numba's cache at the source-keyed directory (unless the user set ``NUMBA_CACHE_DIR``).

    Numba reads ``NUMBA_CACHE_DIR`` when it is imported; if it was imported before this module, its
    configuration is reloaded from the environment, so cached kernels never land in ``__pycache__``.
    """
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = _source_keyed_cache_dir()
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

    Only directories named as :func:`_source_keyed_cache_dir` names them (16 hex digits) are touched."""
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


def service_kernels() -> None:
    """The service's control step, every compiled path (``offboard.service.step.warm_up``), with every controller
    the service flies (``offboard.service.names.CONTROLLERS``: the law, the geometric SE(3) controller's kernel,
    which ``se3`` and ``se3-integral`` share, position targets); each leaves its ``service-<controller>`` marker,
    so that ``offboard run`` says nothing of compiling afterwards."""
    from offboard.service.config import load_service_config
    from offboard.service.names import CONTROLLERS
    from offboard.service.runner import DEFAULT_SERVICE_CONFIG, build_service

    cfg = load_service_config(DEFAULT_SERVICE_CONFIG)
    for controller in CONTROLLERS:
        build_service(cfg.with_overrides(controller=controller), None, say=lambda _: None)


def replication_kernels() -> None:
    """The replication of the paper's run (``offboard replicate``)."""
    from offboard.config import load_config
    from offboard.replicate import run_replication

    cfg = load_config()
    for mode in ("faithful", "paper"):
        run_replication(cfg.with_mode(mode))


def offline_flight_kernels() -> None:
    """The offline flight's compiled engaged phase (``offboard.evaluation.compiled_flight``) on the paper's plant,
    with the law and with the SE(3) controller: a fraction of a simulated second each."""
    import numpy as np

    from offboard.baselines import make_controller
    from offboard.config import load_config
    from offboard.evaluation.flight import REPO_ROOT, fly
    from offboard.references import hover

    cfg = load_config()
    reference = hover(np.array([0.0, 0.0, 5.0]))
    for controller in ("nab", "se3"):
        fly(make_controller(controller, cfg, reference), reference, sim_config=REPO_ROOT / "configs" / "vehicles" /
            "paper.yaml", output="torque", hold_s=0.1)


def _sim_config(config: Any) -> Any:
    from sim_bridge.config import load_sim_config

    return config if hasattr(config, "with_airborne_start") else load_sim_config(config)


def emulator_kernels(config: Any = None) -> Callable[[], None]:
    """The emulator's vehicle (``sim_bridge``) for ``config`` (a ``SimConfig``, a path or None for the
    defaults): on the ground, disarmed and then armed (PX4's ground handling: the level setpoint), then hovering
    in the air, a fraction of a simulated second each."""

    def work() -> None:
        from sim_bridge.vehicle import Vehicle

        cfg = _sim_config(config)
        configs = [cfg]
        try:
            configs.append(cfg.with_airborne_start(5.0))
        except ValueError:  # a plant that cannot start in the air
            pass
        for c in configs:
            vehicle = Vehicle(c)
            vehicle.advance_to(0.5)
            if not vehicle.armed:
                vehicle.advance_to(vehicle.commander.estimator_init_s + 0.1)
                vehicle.arm()
                vehicle.advance_to(vehicle.time_s + 0.2)

    return work


def warm_up_emulator(config: Any = None, say: Callable[[str], None] | None = print) -> bool:
    """:func:`warm_up` of the emulator's kernels for ``config`` (``offboard sim`` calls it before its clock
    starts and before its first heartbeat)."""
    cfg = _sim_config(config)
    return warm_up(emulator_kernels(cfg), f"emulator-{cfg.plant.model}", say)


def warm_all(say: Callable[[str], None] | None = print) -> None:
    """Every kernel of the project: the service's step, the emulator's plants (every ``configs/vehicles`` file's),
    the replication; one line (:data:`COMPILING_LINE`) when anything has to compile."""
    said: list[str] = []

    def once(text: str) -> None:
        if not said and say is not None:
            say(text)
        said.append(text)

    warm_up(service_kernels, "service", once)
    root = Path(__file__).resolve().parent.parent
    seen: set[str] = set()
    for path in sorted((root / "configs" / "vehicles").glob("*.yaml")):
        cfg = _sim_config(path)
        if cfg.plant.model not in seen:
            seen.add(cfg.plant.model)
            warm_up_emulator(cfg, once)
    warm_up(replication_kernels, "replication", once)
    warm_up(offline_flight_kernels, "offline-flight", once)


if __name__ == "__main__":
    import time

    t0 = time.perf_counter()
    warm_all(lambda text: print(text, flush=True))
    where = cache_dir()
    if where is not None and "OFFBOARD_KEEP_CACHES" not in os.environ and where == Path(_source_keyed_cache_dir()):
        pruned = prune_caches(where)
        if pruned:
            print(f"removed {len(pruned)} numba caches of older source trees from {where.parent}")
    print(f"numba kernels warm in {where} ({time.perf_counter() - t0:.1f} s)" if where is not None
          else "numba kernels: compilation off (OFFBOARD_NO_JIT)")
