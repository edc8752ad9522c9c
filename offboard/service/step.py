"""The control step, free of asyncio and sockets: state sample + phase → law → setpoint.

:func:`control_step` decides what one state sample turns into: before the vehicle is ours, a proof-of-life
setpoint (idle on the ground, the vehicle's own attitude at hover thrust in the air); while the law flies it, the
law's command saturated and normalized (``offboard.service.setpoints``), with the saturation reported back to the
law (anti-windup); on the ground in OFFBOARD (the take-off's spool-up and thrust ramp, after touchdown), a level
setpoint at the ground phase's thrust; while the vehicle flies itself, a level hover setpoint.
:class:`TrackingErrors` accumulates the RMS tracking error of the flight.

With ``cfg.controller == "px4-position"`` every setpoint is a position target
(``offboard.service.position_target``): the reference's sample while the service flies, the vehicle's own position
(zero velocity, its heading) before OFFBOARD and while the vehicle flies itself. :func:`setpoint_message` is the
MAVLink message of any setpoint (what the service sends and the offline flight hands to the vehicle).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard.control.types import Command, TrackingController
from offboard.frames import euler_zyx_from_quat
from offboard.service.config import PX4_POSITION, ServiceConfig
from offboard.service.phases import GROUND_PHASES, HOVER_PHASES, LAW_PHASES, Phase
from offboard.service.position_target import (
    PositionTargetSetpoint,
    PositionTargetStreamer,
    descend_here,
    hold_here,
    hold_target,
)
from offboard.service.setpoints import (
    ActuatorControls,
    AttitudeTarget,
    attitude_setpoint,
    command_is_finite,
    current_attitude_hover,
    idle_attitude,
    idle_torque,
    level_attitude,
    level_hover_attitude,
    level_hover_torque,
    torque_setpoint,
)
from offboard.service.state import StateSample

Setpoint = AttitudeTarget | ActuatorControls | PositionTargetSetpoint


Controller = TrackingController  # what the service needs of a controller (the law's interface)


class StepOutput(NamedTuple):
    """What one step produced: the setpoint to send, the law's command (None when the law did not run or
    failed), whether the output was saturated, and the law's error (None when there was none). Immutable."""

    setpoint: Setpoint
    command: Command | None
    saturated: bool
    law_error: str | None


def streams_position(cfg: ServiceConfig) -> bool:
    """The service streams position targets (``px4-position``) rather than a law's attitude or torques."""
    return cfg.controller == PX4_POSITION


def hover_setpoint(cfg: ServiceConfig, s: StateSample | None) -> Setpoint:
    """Level at the vehicle's heading, hover thrust of the vehicle model (the failsafe setpoint); with
    ``px4-position``, a hold of the last sample's position (the vehicle's own controller holds it)."""
    if streams_position(cfg) and s is not None and s.valid:
        return hold_here(s.position_ned_m, s.q_ned_frd)
    if cfg.output == "torque":
        return level_hover_torque(cfg)
    yaw = float(euler_zyx_from_quat(s.q_ned_frd)[2]) if s is not None and s.valid else 0.0
    return level_hover_attitude(yaw, cfg)


def ground_setpoint(cfg: ServiceConfig, s: StateSample, thrust: float,
                    position_target: PositionTargetSetpoint | None = None) -> Setpoint:
    """On the ground in OFFBOARD (the take-off's spool-up and ramp, after touchdown): level at the vehicle's
    heading with the normalized ``thrust`` (zero torques for torque output); with ``px4-position``,
    ``position_target`` (where the vehicle is without one): the vehicle's own take-off handling and land
    detector act on it."""
    if streams_position(cfg):
        return position_target if position_target is not None else hold_here(s.position_ned_m, s.q_ned_frd)
    t = min(cfg.thrust_max, max(0.0, float(thrust)))
    if cfg.output == "torque":
        return ActuatorControls(np.zeros(3), t, False, False)
    yaw = float(euler_zyx_from_quat(s.q_ned_frd)[2]) if s.valid else 0.0
    return level_attitude(yaw, t)


def ground_position_target(phase: Phase, s: StateSample, ground_up_m: float, takeoff_altitude_m: float,
                           land_speed_m_s: float) -> PositionTargetSetpoint:
    """``px4-position`` on the ground: in GROUND the take-off point above where the vehicle stands (the vehicle's
    own take-off handling spools up and ramps towards it), in LANDED a descent where it is (its land detector lands
    it)."""
    if phase is Phase.GROUND:
        above = s.position_ned_m.copy()
        above[2] = -(ground_up_m + takeoff_altitude_m)
        return hold_target(above, float(euler_zyx_from_quat(s.q_ned_frd)[2]))
    return descend_here(s.position_ned_m, s.q_ned_frd, land_speed_m_s)


def prestream_setpoint(cfg: ServiceConfig, s: StateSample, airborne: bool) -> Setpoint:
    """Proof of life before OFFBOARD: on the ground idle (zero thrust); in the air the vehicle's current
    attitude at hover thrust, so that the switch never hands a flying vehicle a zero-thrust setpoint. With
    ``px4-position``: where the vehicle is, on the ground or in the air."""
    if streams_position(cfg):
        return hold_here(s.position_ned_m, s.q_ned_frd)
    if cfg.output == "torque":
        return level_hover_torque(cfg) if airborne else idle_torque()
    if airborne:
        return current_attitude_hover(s.q_ned_frd, cfg)
    return idle_attitude(float(euler_zyx_from_quat(s.q_ned_frd)[2]))


def law_setpoint(cfg: ServiceConfig, s: StateSample, controller: Controller, learning: bool) -> StepOutput:
    """Run the law on ``s`` and turn its command into a setpoint; a failure gives the hover setpoint.

    The saturation of the setpoint is reported to the controller (``set_output_saturation``): the interval
    until the next step integrates nothing along the saturated axes and the networks do not learn.
    """
    controller.freeze_learning = not learning
    try:
        cmd = controller.update(s.t_s, s.paper_state)  # packed (12,): no VehicleState to build and unpack
    except ValueError as exc:  # degenerate force demand, non-finite state or output
        return StepOutput(hover_setpoint(cfg, s), None, False, str(exc))
    if isinstance(controller, PositionTargetStreamer):
        assert controller.target is not None
        return StepOutput(controller.target, cmd, False, None)  # saturation is the vehicle's, not seen here
    if not command_is_finite(cmd):
        return StepOutput(hover_setpoint(cfg, s), None, False, "non-finite command")
    sp: Setpoint
    if cfg.output == "attitude":
        sp = attitude_setpoint(cmd, cfg, s.q_ned_frd)
        saturated = sp.tilt_saturated or sp.thrust_saturated
        torque_axes = None
    else:
        sp = torque_setpoint(cmd, cfg)
        saturated = sp.torque_saturated or sp.thrust_saturated
        torque_axes = sp.torque_axes_saturated if sp.torque_saturated else None
    force_axes = sp.force_axes_saturated if any(sp.force_axes_saturated) else None
    if force_axes is not None or torque_axes is not None:
        controller.set_output_saturation(force_axes=force_axes, torque_axes=torque_axes)
    return StepOutput(sp, cmd, saturated, None)


def attitude_target_fields(sp: AttitudeTarget, t_s: float, target_system: int, target_component: int
                           ) -> tuple[int, int, int, int, list[float], float, float, float, float]:
    """SET_ATTITUDE_TARGET's fields for ``sp`` at vehicle time ``t_s``, in the message constructor's order
    (``time_boot_ms``, target system and component, type mask, ``q``, body roll, pitch and yaw rates, thrust)."""
    r = np.asarray(sp.body_rates_frd_rad_s, dtype=float).tolist()  # floats, one call per array
    return (int(round(t_s * 1e3)) & 0xFFFFFFFF, target_system, target_component, sp.type_mask,
            np.asarray(sp.q_ned_frd, dtype=float).tolist(), r[0], r[1], r[2], float(sp.thrust))


def setpoint_message(sp: Setpoint, t_s: float, target_system: int, target_component: int) -> mavlink2.MAVLink_message:
    """The MAVLink message of ``sp`` for vehicle ``target_system``/``target_component`` at vehicle time ``t_s``:
    SET_ATTITUDE_TARGET, SET_ACTUATOR_CONTROL_TARGET (group 0) or SET_POSITION_TARGET_LOCAL_NED
    (``MAV_FRAME_LOCAL_NED``)."""
    if isinstance(sp, AttitudeTarget):
        return mavlink2.MAVLink_set_attitude_target_message(
            *attitude_target_fields(sp, t_s, target_system, target_component))
    if isinstance(sp, PositionTargetSetpoint):
        p, v, a = sp.position_ned_m, sp.velocity_ned_m_s, sp.acceleration_ned_m_s2
        return mavlink2.MAVLink_set_position_target_local_ned_message(
            int(round(t_s * 1e3)) & 0xFFFFFFFF, target_system, target_component, mavlink2.MAV_FRAME_LOCAL_NED,
            sp.type_mask, float(p[0]), float(p[1]), float(p[2]), float(v[0]), float(v[1]), float(v[2]),
            float(a[0]), float(a[1]), float(a[2]), float(sp.yaw_rad), float(sp.yaw_rate_rad_s))
    tau = sp.torque
    return mavlink2.MAVLink_set_actuator_control_target_message(
        int(round(t_s * 1e6)), 0, target_system, target_component,
        [float(tau[0]), float(tau[1]), float(tau[2]), float(sp.thrust), 0.0, 0.0, 0.0, 0.0])


def control_step(phase: Phase, cfg: ServiceConfig, s: StateSample, controller: Controller | None, *,
                 airborne: bool, learning: bool, ground_thrust: float = 0.0,
                 ground_target: PositionTargetSetpoint | None = None) -> StepOutput:
    """The setpoint for ``s`` in ``phase`` (see the module docstring); ``ground_thrust`` is the normalized thrust of
    the ground phases (the take-off ramp; zero after touchdown), ``ground_target`` their position target with
    ``px4-position``."""
    if phase in LAW_PHASES and controller is not None:
        return law_setpoint(cfg, s, controller, learning)
    if phase in GROUND_PHASES:
        # On the ground: level, the phase's thrust; the law does not run (its integrals and networks hold).
        return StepOutput(ground_setpoint(cfg, s, ground_thrust, ground_target), None, False, None)
    if phase in HOVER_PHASES:
        # The vehicle flies itself (Hold, Land): the law is paused (no error integrates); the stream goes on
        # (proof of life for a later re-engagement, and the lockstep clock), level at hover thrust.
        return StepOutput(hover_setpoint(cfg, s), None, False, None)
    return StepOutput(prestream_setpoint(cfg, s, airborne), None, False, None)


def warm_up(cfg: ServiceConfig, controller: Controller) -> None:
    """Run every compiled path of the step once (state conversion, the law, saturated and unsaturated
    setpoints of both outputs, hover and prestream setpoints, the fused step of the hot case), so that no kernel
    compiles in flight: a first compilation mid-flight stalls the control loop for up to seconds on a cold cache."""
    from dataclasses import replace

    from offboard.references import hover
    from offboard.service.hot_path import AttitudeHotPath
    from offboard.service.hot_path import warm_up as hot_path_warm_up
    from offboard.service.state import make_sample

    rest = make_sample(0.0, 0.0, np.array([0.0, 0.0, -1.0]), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
                       np.zeros(3), "odometry")
    controller.set_reference(hover(np.array([0.0, 0.0, 1.0])))
    cmd = controller.update(0.0, rest.paper_state)
    # a far reference: a tilt-saturated force demand
    controller.set_reference(hover(np.array([100.0, 50.0, 1.0])))
    far = controller.update(0.01, rest.paper_state)
    controller.set_output_saturation(force_axes=(True, True, False))
    controller.update(0.02, rest.paper_state)
    commands = [c for c in (cmd, far) if command_is_finite(c)]  # px4-position's commands carry no thrust
    for controller_name in {cfg.controller, "nab"}:
        for output in ("attitude", "torque"):
            c = replace(cfg, output=output, controller=controller_name)
            for command in commands:
                setpoint_message(attitude_setpoint(command, c, rest.q_ned_frd), 0.0, 1, 1)
                setpoint_message(torque_setpoint(command, c), 0.0, 1, 1)
            setpoint_message(hover_setpoint(c, rest), 0.0, 1, 1)
            setpoint_message(ground_setpoint(c, rest, 0.3), 0.0, 1, 1)
            prestream_setpoint(c, rest, airborne=True)
            prestream_setpoint(c, rest, airborne=False)
            law_setpoint(c, rest, controller, True)
    if AttitudeHotPath.applies(replace(cfg, output="attitude"), controller):
        hot_path_warm_up(cfg, controller)  # the fused step of the hot case (offboard.service.hot_path)


class TrackingErrors:
    """Sum of squares, count and maximum of the position error over the trajectory (constant memory)."""

    def __init__(self) -> None:
        self.sum_sq = [0.0, 0.0, 0.0]
        self.count = 0
        self.max_norm_m = 0.0

    def add(self, error_m: np.ndarray) -> None:
        ex, ey, ez = float(error_m[0]), float(error_m[1]), float(error_m[2])
        sq = self.sum_sq
        sq[0] += ex * ex
        sq[1] += ey * ey
        sq[2] += ez * ez
        self.count += 1
        norm = math.sqrt(ex * ex + ey * ey + ez * ez)
        if norm > self.max_norm_m:
            self.max_norm_m = norm

    def summary(self) -> dict[str, float | int]:
        """``rms_x_m``, ``rms_y_m``, ``rms_z_m``, ``rms_norm_m``, ``max_error_m``, ``trajectory_samples``."""
        if not self.count:
            return {}
        n = self.count
        rx, ry, rz = (math.sqrt(v / n) for v in self.sum_sq)
        return dict(rms_x_m=rx, rms_y_m=ry, rms_z_m=rz, rms_norm_m=math.sqrt(sum(self.sum_sq) / n),
                    max_error_m=self.max_norm_m, trajectory_samples=n)
