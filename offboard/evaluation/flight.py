"""One offline flight: any controller with the law's interface, on the emulator's vehicle, in one process.

The plant is the one ``offboard sim`` flies (``sim_bridge.vehicle.Vehicle`` from a vehicle file: physics, wind,
mass error, PX4-like inner loops, the late and noisy estimator), driven without sockets: the vehicle's clock is
stepped here, each state sample the controller answers is its estimator's (stamped with the time it describes),
the command goes through the service's own step (``offboard.service.step.law_setpoint``: tilt and thrust
saturation, thrust normalization, anti-windup report) and reaches the vehicle as the MAVLink setpoint the
service sends (SET_ATTITUDE_TARGET or SET_ACTUATOR_CONTROL_TARGET; SET_POSITION_TARGET_LOCAL_NED for
``px4-position``, whose vehicle-side position controller then flies it), ``controller_latency_s`` after the
sample's delivery, as the emulator's lockstep clock applies it. :func:`flight_controller` builds any of them by name.

The flight: the vehicle starts at the reference's start (plus ``start_offset_m``) — hovering there in Hold when
the start is above the ground, else on the ground, armed once its estimate is valid — streams a hover setpoint
for ``PRESTREAM_S`` and switches to OFFBOARD. Then, as ``offboard.service.mission`` flies it: in the air the law
restarts and holds the vehicle where it is for the service's ``settle_s``; on the ground the service's take-off
(spool-up, thrust ramp, lift-off, the climb and ``settle_s``; with ``mission.takeoff: reference`` the spool-up
alone, the law then flying the reference from the ground). The reference is then joined from where the
vehicle is (``offboard.service.mission.join_into``: at its start, or after a take-off where it first reaches the
take-off's height) and followed for its duration plus ``hold_s``, the window measured. The controller's clock
is the vehicle's. A flight ends early
when it fails: ``diverged`` (the physics became non-finite), ``crashed`` (ground contact in flight, disarmed, or
the vehicle left OFFBOARD), ``error beyond bound`` (position error above ``max_error_m``), ``controller`` (no
usable command for ``failsafe_after_s`` in a row). With the same inputs (the vehicle file holds the seeds) a
flight is repeated exactly.

Example
-------
>>> from offboard.baselines import make_controller
>>> result = fly(make_controller("se3", cfg, reference), reference)   # doctest: +SKIP
>>> result.metrics()["rms_m"]                                          # doctest: +SKIP
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from offboard.baselines.factory import make_controller
from offboard.baselines.px4_position import Px4PositionGains
from offboard.configtools import REPO_ROOT
from offboard.control.names import CONTROLLERS, TRACKING_CONTROLLERS
from offboard.evaluation import compiled_flight
from offboard.frames import thrust_axis_ned
from offboard.references import hover
from offboard.references.base import Reference
from offboard.references.core import ReferenceBase
from offboard.service.config import (
    DEFAULT_SERVICE_CONFIG,
    OUTPUTS,
    PX4_POSITION,
    ServiceConfig,
    load_service_config,
    published_param_names,
)
from offboard.service.ground import (
    GROUND_PARAMS,
    LiftOffDetector,
    climb_reference,
    entry_time_s,
    ground_settings_for,
    lift_off_integral_force_n,
    ramp_done,
    takeoff_height_up_m,
    takeoff_thrust,
)
from offboard.service.mission import START_WITHIN_M, join_into
from offboard.service.phases import Phase
from offboard.service.position_target import PositionTargetStreamer
from offboard.service.state import RateGate, StateSample, make_sample
from offboard.service.step import (
    Controller,
    ground_position_target,
    ground_setpoint,
    law_setpoint,
    prestream_setpoint,
    setpoint_message,
)
from sim_bridge.config import SimConfig, load_sim_config
from sim_bridge.px4 import Mode
from sim_bridge.vehicle import PhysicsDivergedError, Vehicle

DEFAULT_SIM_CONFIG = REPO_ROOT / "configs" / "vehicles" / "default.yaml"
PRESTREAM_S = 0.2  # hover setpoints streamed before OFFBOARD (PX4 wants a live setpoint stream first)
MIN_AIRBORNE_START_M = 0.05  # a reference starting lower than this starts the vehicle on the ground
GROUND_CLEARANCE_M = 0.3  # the reference above this and the vehicle on the ground: crashed
ARM_TIMEOUT_S = 10.0

FAILURES = ("diverged", "crashed", "error beyond bound", "controller", "not engaged")


@dataclass(frozen=True)
class FlightMetrics:
    """What one flight measured (paper frame: north, east, up; SI units).

    The errors are the reference minus the vehicle's *true* position at each control step from the engagement to
    the end of the hold (or the failure).

    Attributes
    ----------
    ok : bool
        The flight ran to its end without failing.
    failure : str
        ``""`` when ok, else one of ``FAILURES`` followed by ``": "`` and what happened.
    rms_m : ndarray (3,)
        RMS position error per axis, m.
    max_abs_m : ndarray (3,)
        Largest absolute position error per axis, m.
    max_error_m : float
        Largest error norm, m.
    max_tilt_deg : float
        Largest tilt of the true thrust axis from vertical, degrees.
    saturated_s : float
        Vehicle time during which the setpoint was tilt- or thrust-saturated, s.
    flown_s : float
        Vehicle time from the engagement to the end (or the failure), s.
    control_steps : int
        Commands computed.
    controller_errors : int
        Steps at which the controller gave no usable command (the vehicle got a level hover setpoint).
    """

    ok: bool
    failure: str
    rms_m: np.ndarray
    max_abs_m: np.ndarray
    max_error_m: float
    max_tilt_deg: float
    saturated_s: float
    flown_s: float
    control_steps: int
    controller_errors: int

    @property
    def rms_norm_m(self) -> float:
        """RMS of the error norm, m."""
        return float(math.sqrt(float(np.sum(self.rms_m ** 2))))

    def metrics(self) -> dict[str, Any]:
        """Flat metrics (the campaign table's columns ``ok``, ``failure``, ``rms_*``, ``max_*``, ``saturated_s``,
        plus per-axis maxima and counters)."""
        return {
            "ok": self.ok, "failure": self.failure,
            "rms_north_m": float(self.rms_m[0]), "rms_east_m": float(self.rms_m[1]), "rms_up_m": float(self.rms_m[2]),
            "rms_m": self.rms_norm_m, "max_error_m": float(self.max_error_m),
            "max_north_m": float(self.max_abs_m[0]), "max_east_m": float(self.max_abs_m[1]),
            "max_up_m": float(self.max_abs_m[2]), "max_tilt_deg": float(self.max_tilt_deg),
            "saturated_s": float(self.saturated_s), "flown_s": float(self.flown_s),
            "control_steps": int(self.control_steps), "controller_errors": int(self.controller_errors),
        }


class _Errors:
    """Running sum of squares and maxima of the position error, and the tilt maximum."""

    def __init__(self) -> None:
        self.sum_sq = np.zeros(3)
        self.max_abs = np.zeros(3)
        self.max_norm = 0.0
        self.max_tilt_rad = 0.0
        self.n = 0

    def add(self, error_m: np.ndarray, tilt_rad: float) -> float:
        self.sum_sq += error_m * error_m
        np.maximum(self.max_abs, np.abs(error_m), out=self.max_abs)
        norm = float(math.sqrt(float(error_m @ error_m)))
        self.max_norm = max(self.max_norm, norm)
        self.max_tilt_rad = max(self.max_tilt_rad, tilt_rad)
        self.n += 1
        return norm


def _tilt_rad(q_ned_frd: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, -float(thrust_axis_ned(q_ned_frd)[2]))))


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def flight_sim_config(reference: Reference, sim_config: str | Path = DEFAULT_SIM_CONFIG,
                      sim_overrides: Mapping[str, Any] | None = None,
                      start_offset_m: np.ndarray | None = None) -> SimConfig:
    """The vehicle of a flight: ``sim_config`` with ``sim_overrides``, started at the reference's start.

    The start (paper frame) is the reference's position at ``t0_s`` plus ``start_offset_m``; above
    ``MIN_AIRBORNE_START_M`` the vehicle starts airborne (armed, hovering in Hold) there, else on the ground below
    it. Its heading is the reference's yaw at ``t0_s``.
    """
    first = reference.sample(reference.t0_s)
    start = np.asarray(first.position_m, dtype=float) + (np.zeros(3) if start_offset_m is None
                                                           else np.asarray(start_offset_m, dtype=float))
    yaw = float((float(first.yaw_rad) + math.pi) % (2.0 * math.pi) - math.pi)
    start_over: dict[str, Any] = {"plant": {"initial_position_ned_m": [float(start[0]), float(start[1]), 0.0],
                                            "initial_yaw_rad": yaw}}
    if start[2] > MIN_AIRBORNE_START_M:
        start_over["vehicle"] = {"start": "airborne", "start_altitude_m": float(start[2]), "start_mode": "hold"}
    else:
        start_over["vehicle"] = {"start": "ground"}
    return load_sim_config(sim_config, overrides=_merge(dict(sim_overrides or {}), start_over))


def service_config_for(vehicle: Vehicle, output: str, control_rate_hz: float,
                       service_config: ServiceConfig | None = None) -> ServiceConfig:
    """The service settings a flight normalizes and saturates with: ``service_config`` (default: the shipped
    ``configs/service.yaml``) at ``control_rate_hz`` and ``output``, with the vehicle's own constants where the
    service reads them from the vehicle (MPC_THR_HOVER; SIM_THR_MAX_N and SIM_TAU_MAX_* for torques)."""
    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {', '.join(OUTPUTS)}, got {output!r}")
    if not (math.isfinite(control_rate_hz) and control_rate_hz > 0.0):
        raise ValueError(f"control_rate_hz must be > 0, got {control_rate_hz}")
    cfg = service_config if service_config is not None else load_service_config(DEFAULT_SERVICE_CONFIG)
    p = vehicle.params
    published = {n: p[n] for n in published_param_names(output, cfg.vehicle.thrust_model)}
    return cfg.with_overrides(output=output, max_rate_hz=float(control_rate_hz),
                              vehicle=cfg.vehicle.with_published(published, output))


def _message(sp: Any, t_s: float, cfg: ServiceConfig) -> mav.MAVLink_message:
    """The MAVLink setpoint the service sends for ``sp`` (``offboard.service.step.setpoint_message``)."""
    return setpoint_message(sp, t_s, cfg.target_system, cfg.target_component)


def flight_controller(name: str, cfg: Any, reference: Reference, gains: Any = None) -> Controller:
    """A controller by name for :func:`fly`: ``offboard.baselines.make_controller``'s, or ``px4-position`` (the
    reference streamed to the vehicle's own position controller as SET_POSITION_TARGET_LOCAL_NED).

    ``px4-position``'s gains are a :class:`~offboard.baselines.px4_position.Px4PositionGains`: :func:`fly` makes
    them the vehicle's MPC_* parameters (without gains the vehicle file's, PX4's defaults unless it sets them).

    Raises
    ------
    ValueError
        An unknown name, gains of the wrong kind or outside PX4's ranges for ``px4-position``, or what
        ``make_controller`` refuses.
    """
    if name == PX4_POSITION:
        if gains is None:
            return PositionTargetStreamer(reference)
        if not isinstance(gains, Px4PositionGains):
            raise ValueError(f"{PX4_POSITION} takes Px4PositionGains (MPC_* parameters), got {type(gains).__name__}")
        gains.check()
        return PositionTargetStreamer(reference, gains.as_dict())
    if name not in TRACKING_CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}: choose one of {', '.join(CONTROLLERS)}")
    return make_controller(name, cfg, reference, gains)


def controller_sim_overrides(controller: Controller, sim_overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """``sim_overrides`` with what ``controller`` sets on the vehicle: a ``PositionTargetStreamer``'s
    ``vehicle_params`` (``px4-position``'s MPC_* gains) over the vehicle file's ``vehicle.params``."""
    over = dict(sim_overrides or {})
    if isinstance(controller, PositionTargetStreamer) and controller.vehicle_params:
        over = _merge(over, {"vehicle": {"params": dict(controller.vehicle_params)}})
    return over


class _Uplink:
    """Setpoints on their way to the vehicle: each takes effect at its due vehicle time."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self._queue: list[tuple[float, int, mav.MAVLink_message]] = []
        self._seq = itertools.count()

    def send(self, msg: mav.MAVLink_message, due_s: float) -> None:
        heapq.heappush(self._queue, (due_s, next(self._seq), msg))

    def pending(self) -> list[tuple[float, int, mav.MAVLink_message]]:
        """The setpoints not yet delivered: (due time, order sent, message)."""
        return list(self._queue)

    def deliver_due(self) -> None:
        now = self.vehicle.time_s
        while self._queue and self._queue[0][0] <= now + 1e-9:
            _, _, msg = heapq.heappop(self._queue)
            self.vehicle.handle(msg, now)


def _sample_of(vehicle: Vehicle, t_s: float) -> StateSample:
    est = vehicle.estimate
    return make_sample(t_s, 0.0, est.position_ned_m, est.velocity_ned_m_s, est.q_ned_frd, est.omega_frd_rad_s,
                       "odometry")


def _beyond_bound(max_norm_m: float, max_error_m: float, t_ref_s: float) -> str:
    """The failure of a flight whose error norm went beyond ``max_error_m``."""
    return f"error beyond bound: {max_norm_m:.2f} m > {max_error_m:g} m at t = {t_ref_s:.2f} s"


def _result(ok: bool, failure: str, errors: _Errors, saturated_s: float, flown_s: float, steps: int,
            controller_errors: int) -> FlightMetrics:
    n = max(errors.n, 1)
    rms = np.sqrt(errors.sum_sq / n) if errors.n else np.full(3, math.nan)
    return FlightMetrics(ok, failure, rms, errors.max_abs.copy(), errors.max_norm, math.degrees(errors.max_tilt_rad),
                        saturated_s, flown_s, steps, controller_errors)


def _out_of_offboard(vehicle: Vehicle, during: str, t_s: float) -> str:
    """``""`` while the vehicle is armed in OFFBOARD; else the flight's failure: disarmed or the mode it left for,
    ``during`` a phase (``" during the take-off"``; ``""`` in the flight), at ``t_s``, with the vehicle's own
    reason (its STATUSTEXT and the rule behind an automatic disarm or failsafe) when it gave one."""
    if vehicle.armed and vehicle.mode is Mode.OFFBOARD:
        return ""
    what = "disarmed" if not vehicle.armed else f"left OFFBOARD for {vehicle.mode.name}"
    said = vehicle.commander.disarm_reason if not vehicle.armed else vehicle.commander.failsafe_reason
    return f"crashed: {what}{during} at t = {t_s:.2f} s" + (f", by the vehicle: {said}" if said else "")


class _CommandFailsafe:
    """The service's ``safety.failsafe_after_s``: a flight fails once the controller has given no usable command
    for that long in a row."""

    def __init__(self, after_s: float) -> None:
        self.after_s = after_s
        self._since_s: float | None = None

    def update(self, now_s: float, command: Any, law_error: str | None) -> str:
        """After a step at ``now_s`` (vehicle s): ``""``, or the failure."""
        if command is not None:
            self._since_s = None
            return ""
        self._since_s = now_s if self._since_s is None else self._since_s
        if now_s - self._since_s >= self.after_s:
            return f"controller: no usable command for {now_s - self._since_s:.2f} s ({law_error})"
        return ""


def _run_phase(vehicle: Vehicle, cfg: ServiceConfig, during: str, step: Any,
               on_sample: Callable[[float, float, StateSample], Any]) -> Any:
    """One phase of the service's flight before the reference (the take-off, the settling hover, the spool-up) on
    the vehicle in OFFBOARD: ``on_sample(now_s, t_s, sample)`` at every state sample the service's rate cap
    admits, until it returns something other than None (the phase's result), or the failure when the vehicle
    leaves OFFBOARD, disarms (:func:`_out_of_offboard`, ``during`` the phase) or crashes."""
    gate = RateGate(cfg.max_rate_hz)
    while True:
        now = vehicle.time_s
        left = _out_of_offboard(vehicle, during, now)
        if left:
            return left
        if vehicle.state_sample_ready and gate.admit(vehicle.estimator.sample_time_s):
            t = vehicle.estimator.sample_time_s
            done = on_sample(now, t, _sample_of(vehicle, t))
            if done is not None:
                return done
        if vehicle.crashed:
            return f"crashed: {vehicle.crashed}"
        step()


def _law_step(step_cfg: ServiceConfig, cfg: ServiceConfig, s: StateSample, controller: Controller, uplink: _Uplink,
              now_s: float, latency_s: float, failsafe: _CommandFailsafe) -> str | None:
    """The law's setpoint for ``s`` (saturated by ``step_cfg``) on its way to the vehicle; None, or the failure of
    the command failsafe."""
    out = law_setpoint(step_cfg, s, controller, True)
    uplink.send(_message(out.setpoint, s.t_s, cfg), now_s + latency_s)
    return failsafe.update(now_s, out.command, out.law_error) or None


def _take_off(controller: Controller, reference: Reference, vehicle: Vehicle, cfg: ServiceConfig, uplink: _Uplink,
              latency_s: float, step: Any) -> tuple[float, float] | str:
    """The service's take-off from the ground (``offboard.service.ground``, as ``offboard.service.mission`` flies
    it), on the vehicle in OFFBOARD: the spool-up and the thrust ramp (the law not running; with ``px4-position`` a
    position target above, the vehicle's own take-off handling), lift-off, the law's climb to the take-off height
    from where it lifted off (its integral started from the lift-off thrust) and ``cfg.settle_s`` there, in the
    vehicle's time. Returns ``(ground_up_m, climbed_to_up_m)``, or the failure."""
    params = {name: float(vehicle.params[name]) for name in GROUND_PARAMS if name in vehicle.params}
    g = ground_settings_for(cfg, params)
    climb_cfg = cfg.with_overrides(max_tilt_rad=min(cfg.max_tilt_rad, g.tilt_max_rad))
    detector = LiftOffDetector()
    failsafe = _CommandFailsafe(cfg.failsafe_after_s)
    ramp_start = ground_up = target_up = math.nan
    climb: ReferenceBase | None = None

    def on_sample(now: float, t: float, s: StateSample) -> tuple[float, float] | str | None:
        nonlocal ramp_start, ground_up, target_up, climb
        up, climb_rate = float(s.position_m[2]), float(s.velocity_m_s[2])
        if climb is not None:
            if t >= climb.tf_s + cfg.settle_s:
                if up < ground_up + GROUND_CLEARANCE_M:
                    return f"crashed: still on the ground at the end of the take-off climb (t = {t:.2f} s)"
                return ground_up, target_up
            return _law_step(climb_cfg, cfg, s, controller, uplink, now, latency_s, failsafe)
        if math.isnan(ramp_start):
            ramp_start, ground_up = t, up
            target_up = takeoff_height_up_m(reference, ground_up, g.takeoff_altitude_m, True)
        sent = takeoff_thrust(g, t - ramp_start)
        target = (ground_position_target(Phase.GROUND, s, ground_up, g.takeoff_altitude_m, g.land_speed_m_s)
                  if cfg.controller == PX4_POSITION else None)
        uplink.send(_message(ground_setpoint(cfg, s, sent, target), t, cfg), now + latency_s)
        lifted = detector.update(t, up - ground_up, climb_rate)
        if (lifted and t - ramp_start > g.spoolup_s) or ramp_done(g, t - ramp_start):
            a = detector.climb.acceleration_m_s2() if lifted else 0.0
            thrust_n = sent * cfg.vehicle.max_thrust_n if cfg.output == "torque" else cfg.vehicle.thrust_n(sent)
            force = lift_off_integral_force_n(thrust_n, cfg.vehicle.mass_kg, a)
            climb = climb_reference(t, s.position_m, s.velocity_m_s, a, target_up, g.takeoff_speed_m_s,
                                    float(reference.start_yaw_rad))
            controller.set_integral_force(np.array([0.0, 0.0, force]))
            controller.set_reference(climb)
        return None

    return _run_phase(vehicle, cfg, " during the take-off", step, on_sample)


def _settle_in_air(controller: Controller, vehicle: Vehicle, cfg: ServiceConfig, uplink: _Uplink, latency_s: float,
                   yaw_rad: float, step: Any) -> str:
    """The service's engagement of a vehicle in the air (``offboard.service.mission``): the law restarted at
    OFFBOARD, holding where the vehicle is for ``cfg.settle_s`` of the vehicle's time. Returns ``""``, or the
    failure."""
    controller.restart()
    failsafe = _CommandFailsafe(cfg.failsafe_after_s)
    end_s = math.nan

    def on_sample(now: float, t: float, s: StateSample) -> str | None:
        nonlocal end_s
        if math.isnan(end_s):
            end_s = t + cfg.settle_s
            controller.set_reference(hover(s.position_m, yaw_rad))
        if t >= end_s:
            return ""
        return _law_step(cfg, cfg, s, controller, uplink, now, latency_s, failsafe)

    return _run_phase(vehicle, cfg, " during the settling hover", step, on_sample)


def _spool_up(vehicle: Vehicle, cfg: ServiceConfig, uplink: _Uplink, latency_s: float, step: Any) -> str:
    """``mission.takeoff: reference``'s spool-up (``offboard.service.mission``): level at zero thrust on the ground
    in OFFBOARD for COM_SPOOLUP_TIME. Returns ``""``, or the failure."""
    params = {name: float(vehicle.params[name]) for name in GROUND_PARAMS if name in vehicle.params}
    spoolup_s = ground_settings_for(cfg, params).spoolup_s
    end_s = math.nan

    def on_sample(now: float, t: float, s: StateSample) -> str | None:
        nonlocal end_s
        if math.isnan(end_s):
            end_s = t + spoolup_s
        if t >= end_s:
            return ""
        uplink.send(_message(ground_setpoint(cfg, s, 0.0), t, cfg), now + latency_s)
        return None

    return _run_phase(vehicle, cfg, " during the spool-up", step, on_sample)


def fly(controller: Controller, reference: Reference, *, sim_config: str | Path = DEFAULT_SIM_CONFIG,
        sim_overrides: Mapping[str, Any] | None = None, output: str = "attitude", control_rate_hz: float = 100.0,
        hold_s: float = 5.0, start_offset_m: np.ndarray | None = None, max_error_m: float = 5.0,
        controller_latency_s: float | None = None, service_config: ServiceConfig | None = None,
        fast: bool = True) -> FlightMetrics:
    """Fly ``controller`` along ``reference`` on the emulator's vehicle, offline (see the module docstring).

    Parameters
    ----------
    controller
        Anything with the law's interface (:func:`flight_controller`, ``offboard.baselines.make_controller``:
        ``offboard.control.types.TrackingController``, its ``mass_kg`` the mass its thrust is computed for, which
        normalizes the thrust as the service does); it is given ``reference``. A ``PositionTargetStreamer``
        (``px4-position``) streams position targets from the prestream on, its ``vehicle_params`` (MPC_* gains)
        are the vehicle's parameters, and its flight's ``saturated_s`` is 0 (the vehicle's controller saturates
        unseen).
    reference : Reference
        ``offboard.references.base`` protocol, paper frame.
    sim_config : path
        The vehicle file (default ``configs/vehicles/default.yaml``: noise, estimator delay, wind, mass error).
    sim_overrides : mapping, optional
        Nested changes to it (``sim_bridge.config.load_sim_config``'s ``overrides``; a campaign's scenario).
    output : str
        ``attitude`` (SET_ATTITUDE_TARGET) or ``torque`` (SET_ACTUATOR_CONTROL_TARGET).
    control_rate_hz : float
        Commands per second at most, one per state sample (the service's ``loop.max_rate_hz``; 100 Hz).
    hold_s : float
        Time flown at the reference's end point after ``tf_s``, s.
    start_offset_m : ndarray (3,), optional
        Start relative to the reference's start (paper frame), m.
    max_error_m : float
        Position error norm beyond which the flight has failed, m.
    controller_latency_s : float, optional
        From a sample's delivery to its setpoint's effect, s (default: the vehicle file's ``clock`` value).
    service_config : ServiceConfig, optional
        Saturation and normalization settings (default ``configs/service.yaml``).
    fast : bool
        Fly the engaged phase as one compiled loop when the flight allows it (``nab``, ``nab-frozen``, ``se3`` or
        ``se3-integral`` on the paper's plant with torque output: ``offboard.evaluation.compiled_flight``), the
        same flight as the Python loop; False: always the Python loop.

    Returns
    -------
    FlightMetrics

    Raises
    ------
    ValueError
        Bad arguments (an unknown output, a non-positive rate, hold or bound).
    TypeError
        A controller without ``mass_kg``.
    """
    if not (math.isfinite(hold_s) and hold_s >= 0.0):
        raise ValueError(f"hold_s must be >= 0, got {hold_s}")
    if not (math.isfinite(max_error_m) and max_error_m > 0.0):
        raise ValueError(f"max_error_m must be > 0, got {max_error_m}")
    sim = flight_sim_config(reference, sim_config, controller_sim_overrides(controller, sim_overrides), start_offset_m)
    vehicle = Vehicle(sim)
    cfg = service_config_for(vehicle, output, control_rate_hz, service_config)
    if isinstance(controller, PositionTargetStreamer):  # position targets from the prestream on
        cfg = cfg.with_overrides(controller=PX4_POSITION)
    else:  # thrust normalized by the controller's own mass, as the service does
        mass_kg = getattr(controller, "mass_kg", None)
        if not isinstance(mass_kg, (int, float)):
            raise TypeError(f"{type(controller).__name__} has no mass_kg: the mass its thrust is computed for "
                            "(offboard.control.types.TrackingController), which normalizes the thrust it sends")
        cfg = cfg.normalizing_for(float(mass_kg))
    latency = sim.clock.controller_latency_s if controller_latency_s is None else float(controller_latency_s)
    uplink = _Uplink(vehicle)
    period = 1.0 / cfg.max_rate_hz
    errors = _Errors()
    t0, tf = float(reference.t0_s), float(reference.tf_s)
    airborne = sim.vehicle.airborne

    def step() -> None:
        uplink.deliver_due()
        vehicle.step()

    # -- before OFFBOARD: a valid estimate, armed, a live setpoint stream
    try:
        while not vehicle.armed:
            if vehicle.time_s > ARM_TIMEOUT_S:
                return _result(False, "not engaged: the vehicle did not arm", errors, 0.0, 0.0, 0, 0)
            if vehicle.position_valid:
                vehicle.arm()
            step()
        stream_end = vehicle.time_s + PRESTREAM_S
        while vehicle.time_s < stream_end - 1e-9:
            if vehicle.state_sample_ready:
                s = _sample_of(vehicle, vehicle.estimator.sample_time_s)
                uplink.send(_message(prestream_setpoint(cfg, s, airborne), vehicle.time_s, cfg),
                            vehicle.time_s + latency)
            step()
    except PhysicsDivergedError as exc:
        return _result(False, f"diverged: {exc}", errors, 0.0, 0.0, 0, 0)
    if vehicle.set_mode(Mode.OFFBOARD) != mav.MAV_RESULT_ACCEPTED or vehicle.mode is not Mode.OFFBOARD:
        return _result(False, f"not engaged: OFFBOARD refused in {vehicle.mode.name}", errors, 0.0, 0.0, 0, 0)

    # -- a vehicle in the air: the law holds it for cfg.settle_s, then joins the reference at its start; a vehicle on
    # the ground: the service's ground phases (offboard.service.ground), then the reference joined in the air where
    # it first reaches the take-off's height. Either way the flight's clock is then the vehicle's
    flown = reference
    if airborne:
        try:
            settled = _settle_in_air(controller, vehicle, cfg, uplink, latency, float(reference.start_yaw_rad), step)
        except PhysicsDivergedError as exc:
            return _result(False, f"diverged: {exc}", errors, 0.0, 0.0, 0, 0)
        if settled:
            return _result(False, settled, errors, 0.0, 0.0, 0, 0)
        flown = join_into(reference, float(reference.t0_s), _sample_of(vehicle, vehicle.estimator.sample_time_s),
                          START_WITHIN_M)
        t0, tf = float(flown.t0_s), float(flown.tf_s)
    elif cfg.takeoff == "reference":
        try:
            spooled = _spool_up(vehicle, cfg, uplink, latency, step)
        except PhysicsDivergedError as exc:
            return _result(False, f"diverged: {exc}", errors, 0.0, 0.0, 0, 0)
        if spooled:
            return _result(False, spooled, errors, 0.0, 0.0, 0, 0)
        flown = join_into(reference, float(reference.t0_s), _sample_of(vehicle, vehicle.estimator.sample_time_s),
                          START_WITHIN_M)
        t0, tf = float(flown.t0_s), float(flown.tf_s)
    else:
        try:
            took_off = _take_off(controller, reference, vehicle, cfg, uplink, latency, step)
        except PhysicsDivergedError as exc:
            return _result(False, f"diverged: {exc}", errors, 0.0, 0.0, 0, 0)
        if isinstance(took_off, str):
            return _result(False, took_off, errors, 0.0, 0.0, 0, 0)
        ground_up_m, climbed_to_up_m = took_off
        entry = float(reference.t0_s)
        if float(reference.start_m[2]) <= ground_up_m + GROUND_CLEARANCE_M:
            entry = entry_time_s(reference, climbed_to_up_m)  # the part below the climb was the take-off's
        flown = join_into(reference, entry, _sample_of(vehicle, vehicle.estimator.sample_time_s), START_WITHIN_M)
        t0, tf = float(flown.t0_s), float(flown.tf_s)
        airborne = True

    # -- the flight (on the joined reference, in the vehicle's time, after a take-off)
    controller.set_reference(flown)
    engaged_s = t0 if flown is not reference else vehicle.time_s
    end_s = engaged_s + (tf - t0) + hold_s
    if fast and compiled_flight.applies(controller, vehicle, cfg):
        compiled = compiled_flight.fly_engaged(controller, flown, vehicle, cfg, uplink.pending(),
                                               engaged_s=engaged_s, end_s=end_s, latency_s=latency,
                                               max_error_m=max_error_m)
        if compiled is None:  # something the compiled loop does not fly: the whole flight in Python
            return fly(controller, reference, sim_config=sim_config, sim_overrides=sim_overrides, output=output,
                       control_rate_hz=control_rate_hz, hold_s=hold_s, start_offset_m=start_offset_m,
                       max_error_m=max_error_m, controller_latency_s=controller_latency_s,
                       service_config=service_config, fast=False)
        code, o = compiled
        errors.sum_sq, errors.max_abs, errors.max_norm = o["sum_sq"], o["max_abs"], o["max_norm"]
        errors.max_tilt_rad, errors.n = o["max_tilt_rad"], o["n"]
        failure = (_beyond_bound(errors.max_norm, max_error_m, o["t_ref"])
                   if code == compiled_flight.BEYOND_BOUND else "")
        return _result(not failure, failure, errors, o["saturated_s"], o["flown_s"], o["steps"],
                       o["controller_errors"])
    gate = RateGate(cfg.max_rate_hz)  # the service's cap on the samples' vehicle timestamps
    saturated_s = 0.0
    steps = 0
    controller_errors = 0
    failsafe = _CommandFailsafe(cfg.failsafe_after_s)
    left_ground = airborne
    failure = ""
    try:
        while vehicle.time_s < end_s - 1e-9:
            now = vehicle.time_s
            if vehicle.state_sample_ready and gate.admit(vehicle.estimator.sample_time_s):
                t_ref = t0 + (vehicle.estimator.sample_time_s - engaged_s)
                out = law_setpoint(cfg, _sample_of(vehicle, t_ref), controller, True)
                uplink.send(_message(out.setpoint, t_ref, cfg), now + latency)
                steps += 1
                if out.saturated:
                    saturated_s += period
                controller_errors += out.command is None
                failure = failsafe.update(now, out.command, out.law_error)
                if failure:
                    break
                truth = vehicle.truth
                ref = flown.sample(t0 + (now - engaged_s))
                p = truth.position_ned_m
                error = np.array([ref.position_m[0] - p[0], ref.position_m[1] - p[1], ref.position_m[2] + p[2]])
                if errors.add(error, _tilt_rad(truth.q_ned_frd)) > max_error_m:
                    failure = _beyond_bound(errors.max_norm, max_error_m, t_ref)
                    break
                on_ground = vehicle.plant.on_ground()
                left_ground = left_ground or not on_ground
                if left_ground and on_ground and float(ref.position_m[2]) > GROUND_CLEARANCE_M:
                    failure = f"crashed: on the ground at t = {t_ref:.2f} s"
                    break
                failure = _out_of_offboard(vehicle, "", t_ref)
                if failure:
                    break
            step()
    except PhysicsDivergedError as exc:
        failure = f"diverged: {exc}"
    flown = vehicle.time_s - engaged_s
    return _result(not failure, failure, errors, saturated_s, flown, steps, controller_errors)
