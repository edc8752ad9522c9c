"""``python -m offboard.warm`` (``make warm``): every Numba kernel of the project compiled into its cache once, so
that no command compiles while a clock runs.

An application: it imports the service, the replication, the offline flight and the emulator to run each of them
for a fraction of a simulated second; nothing of the core imports it. The compilation machinery itself (``njit``,
the source-keyed cache, ``warm_up``) is ``offboard._jit``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

from offboard._jit import cache_dir, prune_caches, source_keyed_cache_dir, warm_up
from offboard.configtools import REPO_ROOT

__all__ = ["offline_flight_kernels", "replication_kernels", "service_kernels", "warm_all"]


def service_kernels() -> None:
    """The service's control step, every compiled path (``offboard.service.step.warm_up``), with every controller
    the service flies (``offboard.control.names.CONTROLLERS``: the law, the geometric SE(3) controller's kernel,
    which ``se3`` and ``se3-integral`` share, position targets); each leaves its ``service-<controller>`` marker,
    so that ``offboard run`` says nothing of compiling afterwards."""
    from offboard.control.names import CONTROLLERS
    from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
    from offboard.service.runner import build_service

    cfg = load_service_config(DEFAULT_SERVICE_CONFIG)
    for controller in CONTROLLERS:
        build_service(cfg.with_overrides(controller=controller), None, say=lambda _: None)


def replication_kernels() -> None:
    """The replication of the paper's run (``offboard replicate``)."""
    from offboard.config import load_config
    from offboard.simulation import run_replication

    cfg = load_config()
    for mode in ("faithful", "paper"):
        run_replication(cfg.with_mode(mode))


def offline_flight_kernels() -> None:
    """The offline flight's compiled engaged phase (``offboard.evaluation.compiled_flight``) on the paper's plant,
    with the law and with the SE(3) controller: a fraction of a simulated second each."""
    import numpy as np

    from offboard.baselines import make_controller
    from offboard.config import load_config
    from offboard.evaluation.flight import fly
    from offboard.references import hover

    cfg = load_config()
    reference = hover(np.array([0.0, 0.0, 5.0]))
    for controller in ("nab", "se3"):
        fly(make_controller(controller, cfg, reference), reference,
            sim_config=REPO_ROOT / "configs" / "vehicles" / "paper.yaml", output="torque", hold_s=0.1)


def warm_all(say: Callable[[str], None] | None = print) -> None:
    """Every kernel of the project: the service's step, the emulator's plants (every ``configs/vehicles`` file's),
    the replication; one line (``offboard._jit.COMPILING_LINE``) when anything has to compile."""
    from sim_bridge.config import load_sim_config
    from sim_bridge.warm import warm_up_emulator

    said: list[str] = []

    def once(text: str) -> None:
        if not said and say is not None:
            say(text)
        said.append(text)

    warm_up(service_kernels, "service", once)
    seen: set[str] = set()
    for path in sorted((REPO_ROOT / "configs" / "vehicles").glob("*.yaml")):
        cfg = load_sim_config(path)
        if cfg.plant.model not in seen:
            seen.add(cfg.plant.model)
            warm_up_emulator(cfg, once)
    warm_up(replication_kernels, "replication", once)
    warm_up(offline_flight_kernels, "offline-flight", once)


def main() -> int:
    t0 = time.perf_counter()
    warm_all(lambda text: print(text, flush=True))
    where = cache_dir()
    if where is not None and "OFFBOARD_KEEP_CACHES" not in os.environ and where == Path(source_keyed_cache_dir()):
        pruned = prune_caches(where)
        if pruned:
            print(f"removed {len(pruned)} numba caches of older source trees from {where.parent}")
    print(f"numba kernels warm in {where} ({time.perf_counter() - t0:.1f} s)" if where is not None
          else "numba kernels: compilation off (OFFBOARD_NO_JIT)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
