"""A vehicle file: the one description of an airframe every tool reads.

A vehicle file (``configs/vehicles/*.yaml``; every key in docs/emulator.md) describes the airframe as the emulator
flies it: mass and inertia, and what the controllers are told of them (``plant.told``); geometry and motors (arm,
mixer, motor time constant), the motors' thrust curve, the actuator limits, the vehicle's own inner loops (PX4's
parameters under ``vehicle.params``: MC_ROLL_P, MC_*RATE_K, MPC_*), sensor noise, and the estimator's rate and
delay. ``offboard sim``, ``demo`` and ``campaign`` fly it as it is; from the same file

- :func:`service_vehicle` gives what ``offboard run --vehicle`` normalizes its outputs with: the told mass, and the
  hover thrust and actuator limits the vehicle publishes for that file (``VehicleModel.with_published``, the rule
  the service applies to a live vehicle's parameters and the offline flight to the emulator's);
- ``offboard.tune.description_from_vehicle`` gives what ``offboard tune`` and ``offboard check --vehicle`` design and
  check for.

The file is parsed once, by the emulator's reader (``sim_bridge.config``), so that every tool sees one airframe.
"""

from __future__ import annotations

from pathlib import Path

from offboard.service.config import HOVER_THRUST_PARAM, LIMIT_PARAMS, VehicleModel
from sim_bridge.config import SimConfig, load_sim_config

__all__ = ["load_vehicle_file", "service_vehicle"]


def load_vehicle_file(path: str | Path) -> SimConfig:
    """Read a vehicle file; ``ConfigError`` naming the file and the key on any problem, ``ValueError`` naming a
    parameter the vehicle would refuse."""
    cfg = load_sim_config(path)
    cfg.build_params()  # a parameter out of its range is an error of the file, found here and not in flight
    return cfg


def service_vehicle(vehicle: SimConfig) -> VehicleModel:
    """What the service normalizes by for ``vehicle``: the mass its controllers are told and the constants it
    publishes (hover thrust; thrust and torque limits), so that ``offboard run --vehicle`` on a link that publishes
    nothing normalizes as one that publishes them."""
    params = vehicle.build_params()
    published = {n: params[n] for n in (HOVER_THRUST_PARAM, *LIMIT_PARAMS)}
    model = VehicleModel(name=vehicle.name, mass_kg=float(vehicle.plant.nominal.mass_kg))
    return model.with_published(published, "attitude").with_published(published, "torque")
