"""A vehicle file: the one description of an airframe every tool reads.

A vehicle file (``configs/vehicles/*.yaml``; every key in docs/emulator.md) describes the airframe as the emulator
flies it: mass and inertia, and what the controllers are told of them (``plant.told``); geometry and motors (arm,
mixer, motor time constant), the motors' thrust curve, the actuator limits, the vehicle's own inner loops (PX4's
parameters under ``vehicle.params``: MC_ROLL_P, MC_*RATE_K, MPC_*), sensor noise, and the estimator's rate and
delay. ``offboard sim``, ``demo`` and ``campaign`` fly it as it is; from the same file

- :func:`service_vehicle` gives what ``offboard run --vehicle`` normalizes its outputs with: the told mass, and the
  hover thrust and actuator limits the vehicle publishes for that file (``VehicleModel.with_published``, the rule
  the service applies to a live vehicle's parameters and the offline flight to the emulator's);
- :func:`description_from_vehicle` gives what ``offboard tune`` and ``offboard check --vehicle`` design and check
  for.

The file is parsed once, by the emulator's reader (``sim_bridge.config``), so that every tool sees one airframe.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from offboard.analysis import InnerLoop, px4_attitude_cascade
from offboard.service.config import HOVER_THRUST_PARAM, LIMIT_PARAMS, VehicleModel
from sim_bridge.config import SimConfig, load_sim_config
from sim_bridge.control import DGYRO_CUTOFF_HZ, px4_attitude_gains, px4_rate_gains
from sim_bridge.mixer import normalized_mix

__all__ = ["VehicleDescription", "attitude_loop", "description_from_vehicle", "load_vehicle_description",
           "load_vehicle_file", "service_vehicle"]

DEFAULT_CONTROL_RATE_HZ = 100.0  # the service's state rate: the law steps once per sample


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


@dataclass(frozen=True)
class VehicleDescription:
    """What ``offboard tune`` needs of a vehicle (SI units, FRD body axes).

    Attributes
    ----------
    source : str
        The file.
    name : str
    mass_kg : float
    gravity_m_s2 : float
    inertia_kg_m2 : ndarray (3, 3)
        Body inertia, body order (Ixx, Iyy, Izz).
    attitude_bandwidth_rad_s : float or None
        The vehicle's attitude loop as a first-order lag (PX4: MC_ROLL_P), rad/s; needed for attitude output.
    motor_time_constant_s : float or None
        First-order motor lag, s (0: none); needed for torque output.
    position_bandwidth_rad_s : float or None
        The position bandwidth wanted (None: the largest the margins allow), rad/s.
    control_rate_hz : float
        The law's update rate, Hz.
    state_delay_s : float
        How late the state the law sees is (the estimator's delay), s: with attitude output the design slows the
        vehicle's attitude loop by it before taking its margin (``offboard.tune.DELAY_WEIGHT``).
    attitude_loop : InnerLoop or None
        The vehicle's attitude and rate loops linearized at hover (:func:`attitude_loop`), what ``offboard check``
        flies the attitude output through as flown; None: first order at ``attitude_bandwidth_rad_s``.
    """

    source: str
    name: str
    mass_kg: float
    gravity_m_s2: float
    inertia_kg_m2: np.ndarray
    attitude_bandwidth_rad_s: float | None
    motor_time_constant_s: float | None
    position_bandwidth_rad_s: float | None
    control_rate_hz: float
    state_delay_s: float = 0.0
    attitude_loop: InnerLoop | None = None

    def inner_loop(self) -> InnerLoop:
        """The attitude loop as flown: :attr:`attitude_loop`, else first order at the attitude bandwidth."""
        if self.attitude_loop is not None:
            return self.attitude_loop
        if self.attitude_bandwidth_rad_s is None:
            raise ValueError(f"{self.source}: no attitude loop described")
        return InnerLoop.first_order(self.attitude_bandwidth_rad_s)


def attitude_loop(vehicle: SimConfig) -> InnerLoop | None:
    """The vehicle's own attitude and rate loops (its PX4 parameters MC_*_P, MC_*RATE_P/I/D/K/FF) on its airframe
    (the quad-X mixer's torque per unit command, the true inertia, angular drag and motor lag, the rate loop's
    step ``plant.dt_s``), linearized at hover (``offboard.analysis.px4_attitude_cascade``); None without a mixer
    (the paper's plant takes generalized torques)."""
    plant = vehicle.plant
    if plant.model != "rigid_body" or plant.mixer is None:
        return None
    params = vehicle.build_params()
    att, rate = px4_attitude_gains(params), px4_rate_gains(params)
    rb = plant.rigid_body
    unit = normalized_mix(plant.mixer.effectiveness())[1][:3]
    inertia = np.diag(np.asarray(rb.inertia_kg_m2, dtype=float))
    return px4_attitude_cascade(att.p, rate.p, rate.i, rate.d, rate.ff, unit, inertia, rb.motor_time_constant_s,
                                rb.drag_angular_nm_s, DGYRO_CUTOFF_HZ, plant.dt_s,
                                name=f"PX4's attitude and rate loops of {vehicle.name}")


def description_from_vehicle(vehicle: SimConfig) -> VehicleDescription:
    """What ``tune`` designs for on ``vehicle``: the told mass and inertia; the attitude loop's bandwidth, the slower
    of MC_ROLL_P and MC_PITCH_P (PX4's attitude loop is first order at that gain); the motors' time constant (the
    paper's plant has none: its step, dt_s); the control rate, the estimator's rate at most
    ``DEFAULT_CONTROL_RATE_HZ`` (the service steps once per state sample)."""
    params = vehicle.build_params()
    told = vehicle.plant.nominal
    motor_s = (vehicle.plant.rigid_body.motor_time_constant_s if vehicle.plant.model == "rigid_body"
               else vehicle.plant.dt_s)
    rate = vehicle.estimator.rate_hz
    return VehicleDescription(
        source=vehicle.source, name=vehicle.name, mass_kg=float(told.mass_kg), gravity_m_s2=float(told.gravity_m_s2),
        inertia_kg_m2=np.asarray(told.inertia_kg_m2, dtype=float),
        attitude_bandwidth_rad_s=float(min(params["MC_ROLL_P"], params["MC_PITCH_P"])),
        motor_time_constant_s=float(motor_s), position_bandwidth_rad_s=None,
        control_rate_hz=float(min(rate, DEFAULT_CONTROL_RATE_HZ)) if rate > 0.0 else DEFAULT_CONTROL_RATE_HZ,
        state_delay_s=float(vehicle.estimator.delay_s), attitude_loop=attitude_loop(vehicle))


def load_vehicle_description(path: str | Path) -> VehicleDescription:
    """Read a vehicle file (``offboard.vehicles``) as ``tune`` takes it; ``ConfigError`` naming the file and the key on
    any problem."""
    return description_from_vehicle(load_vehicle_file(path))
