"""The emulator's kernels compiled before its clock starts (``offboard sim`` and ``Emulator`` call
:func:`warm_up_emulator`): a first compilation mid-flight would stall virtual time for seconds."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from offboard._jit import warm_up
from sim_bridge.config import SimConfig, load_sim_config

__all__ = ["emulator_kernels", "warm_up_emulator"]


def _sim_config(config: SimConfig | str | Path | None) -> SimConfig:
    return config if isinstance(config, SimConfig) else load_sim_config(config)


def emulator_kernels(config: SimConfig | str | Path | None = None) -> Callable[[], None]:
    """The emulator's vehicle for ``config`` (a ``SimConfig``, a vehicle file or None for the built-in vehicle): on
    the ground, disarmed and then armed (PX4's ground handling: the level setpoint), then hovering in the air, a
    fraction of a simulated second each."""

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


def warm_up_emulator(config: SimConfig | str | Path | None = None,
                     say: Callable[[str], None] | None = print) -> bool:
    """``offboard._jit.warm_up`` of the emulator's kernels for ``config`` (``offboard sim`` calls it before its clock
    starts and before its first heartbeat)."""
    cfg = _sim_config(config)
    return warm_up(emulator_kernels(cfg), f"emulator-{cfg.plant.model}", say)
