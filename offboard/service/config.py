"""``offboard run`` configuration: link ids, control loop, outputs, mission, safety, vehicle thrust model.

Loaded from YAML with ``offboard.configtools`` (one-line errors naming the key): ``configs/service.yaml``, this
module's keys, documented in ``docs/service.md``. What the service must know of the airframe to normalize its
outputs (:class:`VehicleModel`) comes from the parameters the vehicle publishes (:meth:`VehicleModel.with_published`),
and before that from the vehicle file ``offboard run --vehicle`` names (``offboard.vehicles``); without either it is
the paper's 1 kg vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from offboard.configtools import REPO_ROOT, Section, load_yaml
from offboard.control.names import CONTROLLERS, PX4_POSITION
from offboard.service.names import LANDING_BY, TAKEOFF_BY

__all__ = ["ACTIONS", "CONTROLLERS", "LANDING_BY", "OUTPUTS", "PX4_POSITION", "STATE_SOURCES", "TAKEOFF_BY",
           "ServiceConfig", "VehicleModel", "load_service_config", "published_param_names"]

GRAVITY_M_S2 = 9.81
DEFAULT_SERVICE_CONFIG = REPO_ROOT / "configs" / "service.yaml"
OUTPUTS = ("attitude", "torque")
STATE_SOURCES = ("auto", "odometry", "local_position")
ACTIONS = ("hold", "land")
# The parameters a vehicle publishes that set the constants the service normalizes by: PX4's hover thrust (attitude
# output with the hover thrust model) and the emulator's actuator limits (torque output).
HOVER_THRUST_PARAM = "MPC_THR_HOVER"
LIMIT_PARAMS = ("SIM_THR_MAX_N", "SIM_TAU_MAX_R", "SIM_TAU_MAX_P", "SIM_TAU_MAX_Y")
HOVER_THRUST_RANGE = (0.05, 0.95)  # a published hover thrust outside this is not believed


def published_param_names(output: str, thrust_model: str) -> tuple[str, ...]:
    """The parameters whose published values set the normalization of ``output`` (see
    :meth:`VehicleModel.with_published`)."""
    if output == "torque":
        return LIMIT_PARAMS
    return (HOVER_THRUST_PARAM,) if thrust_model == "hover" else ()


@dataclass(frozen=True)
class VehicleModel:
    """What the service needs to know of the airframe to normalize thrust and torques.

    ``thrust_model = "hover"``: normalized thrust = ``hover_thrust · thrust_n / (mass_kg · g)`` (PX4's
    MPC_THR_HOVER model); ``"max"``: normalized thrust = ``thrust_n / max_thrust_n``. Torque mode always
    divides by ``max_thrust_n`` and ``max_torque_nm`` (body FRD).
    """

    name: str = "paper-quad"
    mass_kg: float = 1.0
    thrust_model: str = "hover"
    hover_thrust: float = 0.5
    max_thrust_n: float = 2.0 * GRAVITY_M_S2
    max_torque_nm: np.ndarray = field(default_factory=lambda: np.array([5.0, 5.0, 5.0]))

    def normalized_thrust(self, thrust_n: float) -> float:
        """Collective thrust (N) → 0..1 (unclipped) by the configured model."""
        if self.thrust_model == "hover":
            return self.hover_thrust * thrust_n / (self.mass_kg * GRAVITY_M_S2)
        return thrust_n / self.max_thrust_n

    def thrust_n(self, normalized: float) -> float:
        """Normalized thrust 0..1 → collective thrust (N): the inverse of :meth:`normalized_thrust`."""
        if self.thrust_model == "hover":
            return normalized * self.mass_kg * GRAVITY_M_S2 / self.hover_thrust
        return normalized * self.max_thrust_n

    @property
    def hover_thrust_normalized(self) -> float:
        """The normalized thrust of the model's weight ``m g`` (unclipped)."""
        return self.normalized_thrust(self.mass_kg * GRAVITY_M_S2)

    def with_published(self, params: Mapping[str, float], output: str) -> VehicleModel:
        """A copy normalizing ``output`` with the vehicle's published parameters: MPC_THR_HOVER for attitude output
        (hover thrust model; believed within 0.05..0.95), SIM_THR_MAX_N and SIM_TAU_MAX_R/P/Y for torque output
        (all four, each > 0). A value missing or not believed keeps this model's. The one rule the service over a
        link, the offline flight and a vehicle file (``offboard.vehicles``) all normalize by."""
        names = published_param_names(output, self.thrust_model)
        if not names or any(n not in params for n in names):
            return self
        values = [float(params[n]) for n in names]
        if output == "torque":
            if all(math.isfinite(x) and x > 0.0 for x in values):
                return replace(self, max_thrust_n=values[0], max_torque_nm=np.array(values[1:], dtype=float))
            return self
        low, high = HOVER_THRUST_RANGE
        return replace(self, hover_thrust=values[0]) if low <= values[0] <= high else self


@dataclass(frozen=True)
class ServiceConfig:
    """All settings of the service (see ``docs/service.md`` for each key)."""

    source: str = "<defaults>"
    controller_config: Path | None = None
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    # link
    system_id: int = 1
    component_id: int = 191
    target_system: int = 1
    target_component: int = 1
    heartbeat_rate_hz: float = 1.0
    # loop
    max_rate_hz: float = 100.0
    stream_rate_hz: float = 0.0  # 0: max_rate_hz
    state_source: str = "auto"
    output: str = "attitude"
    controller: str = "nab"  # CONTROLLERS: what makes the setpoints (offboard.baselines, or the vehicle's own)
    gains: Path | None = None  # a gains file (offboard.baselines.load_gains) for the controller; None: its defaults
    feedforward_rates: bool = False
    thrust_at_current_tilt: bool = True  # attitude output: thrust for the demanded vertical force at the current tilt
    read_vehicle_params: bool = True
    quiet_streams: bool = True
    # mission
    arm: bool = False
    takeover: bool = False  # fly a vehicle someone else armed (already flying) without --arm
    prestream_s: float = 1.0
    offboard_retries: int = 5
    command_timeout_s: float = 1.5
    command_retries: int = 3
    command_deadline_s: float = 15.0
    trajectory_start: str = "current"  # current | config
    takeoff: str = "law"  # law: the service's ground phases (offboard.service.ground) | px4: AUTO.TAKEOFF |
    # reference: the law flies the reference from the ground as written, after the spool-up
    landing: str = "law"  # the end action land: law (the service descends, cuts the thrust, disarms) | px4: AUTO.LAND
    takeoff_altitude_m: float | None = None  # above the ground; None: the vehicle's MIS_TAKEOFF_ALT
    settle_s: float = 1.0  # hover at the takeoff altitude (or where the law engaged in the air) before the trajectory
    end_action: str = "land"
    hold_s: float = 5.0
    end_tolerance_m: float = 1.0  # farther than this from the end point after the hold: the flight failed
    resume_after_loss: bool = True
    max_resumes: int = 2
    discovery_timeout_s: float = 30.0
    # safety
    max_state_age_s: float = 0.2
    failsafe_after_s: float = 1.0
    failsafe_action: str = "hold"
    exit_action: str = "hold"
    max_tilt_rad: float = math.radians(35.0)
    min_vertical_force_frac: float = 0.25  # a saturated setpoint asks at least this fraction of m·g upward
    thrust_min: float = 0.0
    thrust_max: float = 0.95
    weight_norm_max: float = 100.0
    # logging
    tlog: bool = True
    csv: bool = True
    status_period_s: float = 10.0  # status line and STATUSTEXT with the rejection counters; 0: off

    @property
    def stream_rate(self) -> float:
        """Requested state stream rate (Hz)."""
        return self.stream_rate_hz if self.stream_rate_hz > 0.0 else self.max_rate_hz

    def with_overrides(self, **changes: object) -> ServiceConfig:
        """A copy with some fields changed (CLI flags)."""
        return replace(self, **changes)  # type: ignore[arg-type]

    def normalizing_for(self, controller_mass_kg: float) -> ServiceConfig:
        """A copy whose thrust model divides by the mass the flying controller is told: with the hover model a
        controller's thrust ``F`` is normalized to ``hover_thrust · F / (m g)``, and only the controller's own
        ``m`` makes its hover force ``m g`` the vehicle's hover throttle. Every path that flies a controller (the
        service, the offline flight) normalizes through here.

        Raises
        ------
        ValueError
            A mass that is not a positive number.
        """
        if not (math.isfinite(controller_mass_kg) and controller_mass_kg > 0.0):
            raise ValueError(f"controller mass must be > 0 kg, got {controller_mass_kg}")
        return replace(self, vehicle=replace(self.vehicle, mass_kg=float(controller_mass_kg)))


def _gains_path(loop: Section, base: Path) -> Path | None:
    """``loop.gains``: a gains file relative to the service file (None when absent or null)."""
    name = loop.raw("gains", None)
    if name is None:
        return None
    if not isinstance(name, str) or not name:
        raise loop.error("gains", "must be the path of a gains file (configs/baselines/*.yaml)")
    path = base / name
    if not path.is_file():
        raise loop.error("gains", f"file not found: {path}")
    return path


def _optional_altitude(s: Section, key: str) -> float | None:
    """``key``: null (the vehicle's own) or a height above the ground, m (0.3 .. 100)."""
    if s.raw(key, None) is None:
        return None
    return s.number(key, min_value=0.3, max_value=100.0)


def load_service_config(path: str | Path) -> ServiceConfig:
    """Read ``configs/service.yaml``; file references are relative to the file's directory."""
    src = str(path)
    base = Path(path).parent
    root = Section(load_yaml(path), src)
    controller = root.string("controller_config", "airframe.yaml")
    if root.raw("vehicle", None) is not None:
        raise root.error("vehicle", "the service's vehicle is a vehicle file given to offboard run --vehicle "
                                    "(configs/vehicles/*.yaml), not a key of this file")
    link = root.section("link")
    loop = root.section("loop")
    mission = root.section("mission")
    safety = root.section("safety")
    logs = root.section("log")
    cfg = ServiceConfig(
        source=src,
        controller_config=base / controller,
        system_id=link.integer("system_id", 1, min_value=1),
        component_id=link.integer("component_id", 191, min_value=0),
        target_system=link.integer("target_system", 1, min_value=1),
        target_component=link.integer("target_component", 1, min_value=0),
        heartbeat_rate_hz=link.number("heartbeat_rate_hz", 1.0, positive=True),
        max_rate_hz=loop.number("max_rate_hz", 100.0, positive=True, max_value=2000.0),
        stream_rate_hz=loop.number("stream_rate_hz", 0.0, min_value=0.0),
        state_source=loop.string("state_source", "auto", choices=STATE_SOURCES),
        output=loop.string("output", "attitude", choices=OUTPUTS),
        controller=loop.string("controller", "nab", choices=CONTROLLERS),
        gains=_gains_path(loop, base),
        feedforward_rates=loop.boolean("feedforward_rates", False),
        thrust_at_current_tilt=loop.boolean("thrust_at_current_tilt", True),
        read_vehicle_params=loop.boolean("read_vehicle_params", True),
        quiet_streams=loop.boolean("quiet_streams", True),
        arm=mission.boolean("arm", False),
        takeover=mission.boolean("takeover", False),
        prestream_s=mission.number("prestream_s", 1.0, min_value=0.0),
        offboard_retries=mission.integer("offboard_retries", 5, min_value=1),
        command_timeout_s=mission.number("command_timeout_s", 1.5, positive=True),
        command_retries=mission.integer("command_retries", 3, min_value=1),
        command_deadline_s=mission.number("command_deadline_s", 15.0, positive=True),
        trajectory_start=mission.string("trajectory_start", "current", choices=("current", "config")),
        takeoff=mission.string("takeoff", "law", choices=TAKEOFF_BY),
        landing=mission.string("landing", "law", choices=LANDING_BY),
        takeoff_altitude_m=_optional_altitude(mission, "takeoff_altitude_m"),
        settle_s=mission.number("settle_s", 1.0, min_value=0.0, max_value=60.0),
        end_action=mission.string("end_action", "land", choices=ACTIONS),
        hold_s=mission.number("hold_s", 5.0, min_value=0.0),
        end_tolerance_m=mission.number("end_tolerance_m", 1.0, positive=True),
        resume_after_loss=mission.boolean("resume_after_loss", True),
        max_resumes=mission.integer("max_resumes", 2, min_value=0),
        discovery_timeout_s=mission.number("discovery_timeout_s", 30.0, positive=True),
        max_state_age_s=safety.number("max_state_age_s", 0.2, positive=True),
        failsafe_after_s=safety.number("failsafe_after_s", 1.0, min_value=0.0),
        failsafe_action=safety.string("failsafe_action", "hold", choices=ACTIONS),
        exit_action=safety.string("exit_action", "hold", choices=ACTIONS),
        max_tilt_rad=math.radians(safety.number("max_tilt_deg", 35.0, positive=True, max_value=89.0)),
        min_vertical_force_frac=safety.number("min_vertical_force_frac", 0.25, positive=True, max_value=1.0),
        thrust_min=safety.number("thrust_min", 0.0, min_value=0.0, max_value=1.0),
        thrust_max=safety.number("thrust_max", 0.95, min_value=0.0, max_value=1.0),
        weight_norm_max=safety.number("weight_norm_max", 100.0, positive=True),
        tlog=logs.boolean("tlog", True),
        csv=logs.boolean("csv", True),
        status_period_s=logs.number("status_period_s", 10.0, min_value=0.0),
    )
    if cfg.thrust_min >= cfg.thrust_max:
        raise safety.error("thrust_min", f"must be below thrust_max ({cfg.thrust_max:g})")
    if cfg.takeoff == "reference" and cfg.controller == PX4_POSITION:
        raise mission.error("takeoff", f"reference is a law's take-off; {PX4_POSITION} takes off by the vehicle's "
                                       "own take-off handling (law) or AUTO.TAKEOFF (px4)")
    for s in (link, loop, mission, safety, logs, root):
        s.close()
    return cfg
