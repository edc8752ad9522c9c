"""Setpoints from the controller's command, pure: normalization, saturation, and the MAVLink fields.

``attitude`` output: SET_ATTITUDE_TARGET with ``q_ned_frd`` whose thrust axis (−z_FRD) points along the desired
force (built by ``offboard.frames.attitude_from_thrust_direction`` from the force and ψ_d when the tilt must be
saturated), thrust normalized by the vehicle's thrust model. ``torque`` output: collective thrust and body
torques (τ_FRD = T_η^{-T} τ, already computed by the controller) normalized by the vehicle's limits, for
SET_ACTUATOR_CONTROL_TARGET (group 0: roll, pitch, yaw, thrust — legacy PX4 and the emulator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from offboard.frames import attitude_from_thrust_direction, paper_to_ned, quat_from_paper_angles, thrust_axis_ned
from offboard.service.config import GRAVITY_M_S2, ServiceConfig


class CommandLike(Protocol):
    """What the service reads of ``offboard.control``'s Command (paper frame; N, N·m, rad)."""

    thrust_n: float
    q_ned_frd: np.ndarray
    force_desired_n: np.ndarray
    eta_desired_rad: np.ndarray
    tau_body_frd_nm: np.ndarray
    body_rates_desired_frd_rad_s: np.ndarray

# SET_ATTITUDE_TARGET type_mask bits: ignore roll, pitch, yaw body rates.
IGNORE_BODY_RATES = 0b0000_0111
_ZERO_RATES = np.zeros(3)
_ZERO_RATES.setflags(write=False)


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """Fields of SET_ATTITUDE_TARGET: ``q_ned_frd`` (4,), thrust 0..1, body rates (rad/s) and the type mask."""

    q_ned_frd: np.ndarray
    thrust: float
    body_rates_frd_rad_s: np.ndarray
    type_mask: int
    tilt_saturated: bool
    thrust_saturated: bool


@dataclass(frozen=True, slots=True)
class TorqueSetpoint:
    """Normalized controls: ``torque`` (3,) in [-1, 1] about FRD axes, ``thrust`` in [0, 1]."""

    torque: np.ndarray
    thrust: float
    torque_saturated: bool
    thrust_saturated: bool


def tilt_of(q_ned_frd: np.ndarray) -> float:
    """Angle (rad) between the thrust axis and straight up."""
    axis = thrust_axis_ned(q_ned_frd)
    return math.acos(max(-1.0, min(1.0, -float(axis[2]))))


def saturate_tilt(force_ned_n: np.ndarray, max_tilt_rad: float) -> tuple[np.ndarray, bool]:
    """Scale the horizontal part of a force so its tilt from up is at most ``max_tilt_rad``.

    A force that does not point up at all is replaced by the max-tilt force with the same heading and the
    same magnitude's vertical share (the vehicle never gets a downward thrust axis).
    """
    up = -float(force_ned_n[2])
    horizontal = math.hypot(float(force_ned_n[0]), float(force_ned_n[1]))
    if up > 0.0 and horizontal <= up * math.tan(max_tilt_rad):
        return force_ned_n, False
    norm = float(np.linalg.norm(force_ned_n))
    if horizontal < 1e-12:
        return np.array([0.0, 0.0, -max(norm, 1e-6)]), True
    up_new = norm * math.cos(max_tilt_rad)
    h_new = norm * math.sin(max_tilt_rad)
    return np.array([force_ned_n[0] / horizontal * h_new, force_ned_n[1] / horizontal * h_new, -up_new]), True


def attitude_setpoint(cmd: CommandLike, cfg: ServiceConfig) -> AttitudeSetpoint:
    """SET_ATTITUDE_TARGET fields from a controller command (paper frame → NED/FRD through offboard.frames).

    With ``cfg.feedforward_rates`` the body rates are the law's feed-forward ``T(η_d) η̇_d``
    (``cmd.body_rates_desired_frd_rad_s``) and the type mask lets the autopilot use them; without it, or when
    the tilt was saturated (the rates belong to the unsaturated attitude) or the rates are not finite, the
    rates are zero and ignored.
    """
    q = np.asarray(cmd.q_ned_frd, dtype=float)
    tilt_sat = False
    if tilt_of(q) > cfg.max_tilt_rad:
        force_ned = paper_to_ned(np.asarray(cmd.force_desired_n, dtype=float))
        force_ned, tilt_sat = saturate_tilt(force_ned, cfg.max_tilt_rad)
        q = attitude_from_thrust_direction(force_ned, float(cmd.eta_desired_rad[0]))
    raw = cfg.vehicle.normalized_thrust(float(cmd.thrust_n))
    thrust = min(cfg.thrust_max, max(cfg.thrust_min, raw))
    rates, mask = _ZERO_RATES, IGNORE_BODY_RATES
    if cfg.feedforward_rates and not tilt_sat:
        ff = np.asarray(cmd.body_rates_desired_frd_rad_s, dtype=float)
        if _finite_sum(ff):
            rates, mask = ff, 0
    return AttitudeSetpoint(q, thrust, rates, mask, tilt_sat, thrust != raw)


def torque_setpoint(cmd: CommandLike, cfg: ServiceConfig) -> TorqueSetpoint:
    """Normalized thrust and FRD body torques from a controller command."""
    limits = cfg.vehicle.max_torque_nm
    raw_tau = np.asarray(cmd.tau_body_frd_nm, dtype=float) / limits
    tau = np.clip(raw_tau, -1.0, 1.0)
    raw_thrust = float(cmd.thrust_n) / cfg.vehicle.max_thrust_n
    thrust = min(cfg.thrust_max, max(cfg.thrust_min, raw_thrust))
    return TorqueSetpoint(tau, thrust, bool(np.any(tau != raw_tau)), thrust != raw_thrust)


def level_hover_attitude(yaw_rad: float, cfg: ServiceConfig) -> AttitudeSetpoint:
    """The failsafe setpoint: level at ``yaw_rad``, hover thrust of the vehicle model."""
    q = quat_from_paper_angles(np.array([yaw_rad, 0.0, 0.0]))
    thrust = min(cfg.thrust_max, max(cfg.thrust_min, cfg.vehicle.normalized_thrust(
        cfg.vehicle.mass_kg * GRAVITY_M_S2)))
    return AttitudeSetpoint(q, thrust, np.zeros(3), IGNORE_BODY_RATES, False, False)


def level_hover_torque(cfg: ServiceConfig) -> TorqueSetpoint:
    """Torque-mode failsafe: zero body torques, hover thrust (the vehicle's inner damping does the rest)."""
    thrust = min(cfg.thrust_max, max(cfg.thrust_min, cfg.vehicle.mass_kg * GRAVITY_M_S2 / cfg.vehicle.max_thrust_n))
    return TorqueSetpoint(np.zeros(3), thrust, False, False)


def idle_attitude(yaw_rad: float) -> AttitudeSetpoint:
    """Streamed before OFFBOARD is engaged (proof of life for PX4): level, zero thrust."""
    q = quat_from_paper_angles(np.array([yaw_rad, 0.0, 0.0]))
    return AttitudeSetpoint(q, 0.0, np.zeros(3), IGNORE_BODY_RATES, False, False)


def idle_torque() -> TorqueSetpoint:
    """Torque-mode pre-offboard setpoint: nothing."""
    return TorqueSetpoint(np.zeros(3), 0.0, False, False)


def _finite_sum(a: np.ndarray) -> bool:
    total = 0.0
    for x in a:
        total += x
    return math.isfinite(total)  # NaN when any term is NaN or ±Inf


def command_is_finite(cmd: CommandLike) -> bool:
    """True when every output the service uses is finite."""
    return (math.isfinite(float(cmd.thrust_n)) and _finite_sum(cmd.q_ned_frd) and _finite_sum(cmd.tau_body_frd_nm)
            and _finite_sum(cmd.force_desired_n))
