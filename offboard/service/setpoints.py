"""Setpoints from the controller's command, pure: normalization, saturation, and the MAVLink fields.

``attitude`` output: SET_ATTITUDE_TARGET with ``q_ned_frd`` whose thrust axis (−z_FRD) points along the desired
force, thrust normalized by the vehicle's thrust model. A desired force the vehicle must not fly is saturated as
PX4's position controller saturates its thrust vector (:func:`saturate_tilt`): the vertical component is kept
(raised to a minimum when it is smaller), only the horizontal part is shortened to ``tan(max_tilt)`` times the
vertical one, the attitude is built from the saturated force and ψ_d
(``offboard.frames.attitude_from_thrust_direction``) and the thrust sent is the saturated force's magnitude,
clipped to the configured limits after that. ``torque``
output: collective thrust and body torques (τ_FRD = T_η^{-T} τ, already computed by the controller) normalized by
the vehicle's limits, for SET_ACTUATOR_CONTROL_TARGET (group 0: roll, pitch, yaw, thrust — legacy PX4 and the
emulator).

Both setpoints say which directions did not get what the law asked for, so that the law can stop integrating
there: ``force_axes_saturated`` in the paper frame's order (north, east, up) and, for torques,
``torque_axes_saturated`` in the law's angle order (ψ, θ, φ).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

from offboard.frames import (
    attitude_from_thrust_direction,
    ned_to_paper,
    quat_from_paper_angles,
    thrust_axis_ned,
)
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
_NOT_SATURATED = (False, False, False)
_ALL_SATURATED = (True, True, True)


class AttitudeTarget(NamedTuple):
    """Fields of SET_ATTITUDE_TARGET: ``q_ned_frd`` (4,), thrust 0..1, body rates (rad/s) and the type mask
    (immutable; a named tuple because one is built per control step).

    ``tilt_saturated``: the desired force was changed to respect the tilt limit or the minimum vertical force;
    ``thrust_saturated``: the normalized thrust was clipped to ``thrust_min``/``thrust_max``.
    ``force_axes_saturated``: per paper-frame axis (north, east, up), the force the vehicle is asked for differs
    from the law's desired force (tilt saturation: north/east, or up when the vertical force was raised; a thrust
    clip scales the whole force along the thrust axis: every non-zero axis).
    """

    q_ned_frd: np.ndarray
    thrust: float
    body_rates_frd_rad_s: np.ndarray
    type_mask: int
    tilt_saturated: bool
    thrust_saturated: bool
    force_axes_saturated: tuple[bool, bool, bool] = _NOT_SATURATED


class ActuatorControls(NamedTuple):
    """Normalized controls: ``torque`` (3,) in [-1, 1] about FRD axes, ``thrust`` in [0, 1].

    ``force_axes_saturated`` (north, east, up): all three when the thrust was clipped (the collective force along
    the body's thrust axis is limited, whatever its direction). ``torque_axes_saturated`` in the law's angle order
    (ψ, θ, φ): the clipped FRD torque axes mapped z → ψ, y → θ, x → φ. That map is exact at level attitude and
    approximate otherwise (``τ = T_ηᵀ τ_FRD`` couples the axes when tilted).
    """

    torque: np.ndarray
    thrust: float
    torque_saturated: bool
    thrust_saturated: bool
    force_axes_saturated: tuple[bool, bool, bool] = _NOT_SATURATED
    torque_axes_saturated: tuple[bool, bool, bool] = _NOT_SATURATED


def tilt_of(q_ned_frd: np.ndarray) -> float:
    """Angle (rad) between the thrust axis and straight up."""
    return math.acos(max(-1.0, min(1.0, _thrust_axis_up(q_ned_frd))))


def _thrust_axis_up(q_ned_frd: np.ndarray) -> float:
    """The upward component of the thrust axis of ``q_ned_frd`` (normalized here): the cosine of its tilt.

    ``-thrust_axis_ned(q)[2]``, the (3, 3) element of the rotation matrix, in scalar arithmetic (no arrays)."""
    w, x, y, z = q_ned_frd.tolist()
    n = math.sqrt(w * w + x * x + y * y + z * z)
    x, y = x / n, y / n
    return 1.0 - 2.0 * (x * x + y * y)


def min_vertical_force_n(cfg: ServiceConfig) -> float:
    """The smallest upward force (N) a saturated setpoint asks for: ``min_vertical_force_frac · m · g``."""
    return cfg.min_vertical_force_frac * cfg.vehicle.mass_kg * GRAVITY_M_S2


def saturate_tilt(force_ned_n: np.ndarray, max_tilt_rad: float, min_up_n: float) -> tuple[np.ndarray, bool, bool]:
    """A force (NED, N) the vehicle may fly: tilt at most ``max_tilt_rad``, upward part at least ``min_up_n``.

    As PX4's multicopter position controller limits its thrust vector: the vertical component is kept (raised to
    ``min_up_n`` > 0 when it is smaller, e.g. for a demand pointing down), and only the horizontal part is
    shortened, keeping its direction, to ``tan(max_tilt_rad)`` times the vertical one. The magnitude is not
    preserved: a saturated force is shorter than the demand, so its thrust neither lifts nor sinks the vehicle
    more than the law asked for vertically.

    Returns ``(force_ned_n, horizontal_shortened, vertical_raised)``; the input is returned unchanged (same
    object) when neither applies.
    """
    north, east, down = force_ned_n.tolist()
    north_n, east_n, up_n, shortened, raised = _saturate_tilt_components(north, east, -down, max_tilt_rad, min_up_n)
    if not (raised or shortened):
        return force_ned_n, False, False
    return np.array([north_n, east_n, -up_n]), shortened, raised


def _saturate_tilt_components(north: float, east: float, up: float, max_tilt_rad: float,
                              min_up_n: float) -> tuple[float, float, float, bool, bool]:
    """:func:`saturate_tilt` on the force's components (N): ``(north, east, up, shortened, raised)``."""
    raised = up < min_up_n
    if raised:
        up = min_up_n
    horizontal = math.hypot(north, east)
    h_max = up * math.tan(max_tilt_rad)
    shortened = horizontal > h_max
    if shortened:
        scale = h_max / horizontal
        north, east = north * scale, east * scale
    return north, east, up, shortened, raised


def _axes_differ(achieved_paper_n: np.ndarray, desired_paper_n: np.ndarray) -> tuple[bool, bool, bool]:
    """Per axis: the achieved force differs from the desired one by more than rounding."""
    tol = 1e-9 * max(1.0, float(np.linalg.norm(desired_paper_n)))
    d = np.abs(achieved_paper_n - desired_paper_n)
    return bool(d[0] > tol), bool(d[1] > tol), bool(d[2] > tol)


def thrust_at_current_tilt_n(force_ned_n: np.ndarray, q_current_ned_frd: np.ndarray, max_tilt_rad: float) -> float:
    """The thrust (N) along the vehicle's *current* thrust axis whose vertical part is the demand's.

    The attitude loop lags its setpoint: a vehicle still less tilted than commanded, given the magnitude of the
    tilted force, climbs (and one tilted more sinks). PX4's rule is that the vertical force comes first, so the
    thrust is ``F_up / cos(current tilt)``, the tilt taken at most ``max_tilt_rad`` (a vehicle tilted further,
    e.g. recovering, gets no more than that). At the commanded tilt it equals ``‖F‖``.
    """
    return _thrust_for_up_n(-float(force_ned_n[2]), q_current_ned_frd, max_tilt_rad)


def _thrust_for_up_n(up_n: float, q_current_ned_frd: np.ndarray, max_tilt_rad: float) -> float:
    """:func:`thrust_at_current_tilt_n` of a force whose upward component is ``up_n`` (N)."""
    cos_tilt = max(_thrust_axis_up(q_current_ned_frd), math.cos(max_tilt_rad))
    return max(up_n, 0.0) / cos_tilt


def attitude_setpoint(cmd: CommandLike, cfg: ServiceConfig,
                      q_current_ned_frd: np.ndarray | None = None) -> AttitudeTarget:
    """SET_ATTITUDE_TARGET fields from a controller command (paper frame → NED/FRD through offboard.frames).

    A desired force within the limits (tilt at most ``cfg.max_tilt_rad``, upward part at least
    :func:`min_vertical_force_n`) is sent as the law built it: ``cmd.q_ned_frd`` and ``cmd.thrust_n``. Otherwise
    it is saturated by :func:`saturate_tilt`; the attitude is built from the saturated force and ψ_d, and the thrust
    is the saturated force's magnitude. Either thrust is normalized by the vehicle's thrust model, then clipped to
    ``[cfg.thrust_min, cfg.thrust_max]``. With ``cfg.thrust_at_current_tilt`` and the vehicle's attitude
    ``q_current_ned_frd``, the thrust is the one that gives the (saturated) force's vertical part at the
    vehicle's current tilt (:func:`thrust_at_current_tilt_n`) instead of its magnitude.

    With ``cfg.feedforward_rates`` the body rates are the law's feed-forward ``T(η_d) η̇_d``
    (``cmd.body_rates_desired_frd_rad_s``) and the type mask lets the autopilot use them; without it, or when
    the tilt was saturated (the rates belong to the unsaturated attitude) or the rates are not finite, the
    rates are zero and ignored.
    """
    # Scalar arithmetic on the force's components (no arrays) unless the demand is saturated.
    q = np.asarray(cmd.q_ned_frd, dtype=float)
    desired_paper = np.asarray(cmd.force_desired_n, dtype=float)
    max_tilt = cfg.max_tilt_rad
    north, east, up, shortened, raised = _saturate_tilt_components(*desired_paper.tolist(), max_tilt,
                                                                   min_vertical_force_n(cfg))
    tilt_sat = shortened or raised or math.acos(max(-1.0, min(1.0, _thrust_axis_up(q)))) > max_tilt + 1e-9
    thrust_n = float(cmd.thrust_n)
    if tilt_sat:
        force_ned = np.array([north, east, -up])
        q = attitude_from_thrust_direction(force_ned, float(cmd.eta_desired_rad[0]))
        thrust_n = float(np.linalg.norm(force_ned))
    if cfg.thrust_at_current_tilt and q_current_ned_frd is not None:
        thrust_n = _thrust_for_up_n(up, q_current_ned_frd, max_tilt)
    vehicle = cfg.vehicle
    raw = vehicle.normalized_thrust(thrust_n)
    thrust = min(cfg.thrust_max, max(cfg.thrust_min, raw))
    thrust_sat = thrust != raw
    if tilt_sat or thrust_sat:
        sent_n = thrust / vehicle.normalized_thrust(1.0)  # the thrust model is linear in newtons
        achieved_paper = ned_to_paper(thrust_axis_ned(q) * sent_n)
        axes = _axes_differ(achieved_paper, desired_paper)
    else:
        axes = _NOT_SATURATED
    rates, mask = _ZERO_RATES, IGNORE_BODY_RATES
    if cfg.feedforward_rates and not tilt_sat:
        ff = np.asarray(cmd.body_rates_desired_frd_rad_s, dtype=float)
        if _finite_sum(ff):
            rates, mask = ff, 0
    return AttitudeTarget(q, thrust, rates, mask, tilt_sat, thrust_sat, axes)


def torque_setpoint(cmd: CommandLike, cfg: ServiceConfig) -> ActuatorControls:
    """Normalized thrust and FRD body torques from a controller command."""
    limits = cfg.vehicle.max_torque_nm
    raw_tau = np.asarray(cmd.tau_body_frd_nm, dtype=float) / limits
    tau = np.clip(raw_tau, -1.0, 1.0)
    raw_thrust = float(cmd.thrust_n) / cfg.vehicle.max_thrust_n
    thrust = min(cfg.thrust_max, max(cfg.thrust_min, raw_thrust))
    clipped = tau != raw_tau  # FRD x, y, z
    thrust_sat = thrust != raw_thrust
    return ActuatorControls(tau, thrust, bool(np.any(clipped)), thrust_sat,
                          _ALL_SATURATED if thrust_sat else _NOT_SATURATED,
                          (bool(clipped[2]), bool(clipped[1]), bool(clipped[0])))


def level_hover_attitude(yaw_rad: float, cfg: ServiceConfig) -> AttitudeTarget:
    """The failsafe setpoint: level at ``yaw_rad``, hover thrust of the vehicle model."""
    q = quat_from_paper_angles(np.array([yaw_rad, 0.0, 0.0]))
    return AttitudeTarget(q, _hover_thrust(cfg), np.zeros(3), IGNORE_BODY_RATES, False, False)


def current_attitude_hover(q_ned_frd: np.ndarray, cfg: ServiceConfig) -> AttitudeTarget:
    """What to stream to a vehicle that is already flying before it is ours: its attitude, hover thrust.

    ``q_ned_frd`` is the vehicle's current attitude (normalized here); the thrust is the hover thrust of the
    vehicle model (weight ``m · g`` through the thrust model, clipped to the thrust limits), body rates are
    zero and ignored. Unlike the zero-thrust idle setpoint, the autopilot can switch to it in flight.
    """
    q = np.asarray(q_ned_frd, dtype=float)
    n = float(np.linalg.norm(q))
    if not (math.isfinite(n) and n > 0.5):
        raise ValueError(f"current attitude is not a unit quaternion: {q.tolist()}")
    return AttitudeTarget(q / n, _hover_thrust(cfg), np.zeros(3), IGNORE_BODY_RATES, False, False)


def _hover_thrust(cfg: ServiceConfig) -> float:
    raw = cfg.vehicle.normalized_thrust(cfg.vehicle.mass_kg * GRAVITY_M_S2)
    return min(cfg.thrust_max, max(cfg.thrust_min, raw))


def level_hover_torque(cfg: ServiceConfig) -> ActuatorControls:
    """Torque-mode failsafe: zero body torques, hover thrust (the vehicle's inner damping does the rest)."""
    thrust = min(cfg.thrust_max, max(cfg.thrust_min, cfg.vehicle.mass_kg * GRAVITY_M_S2 / cfg.vehicle.max_thrust_n))
    return ActuatorControls(np.zeros(3), thrust, False, False)


def level_attitude(yaw_rad: float, thrust: float) -> AttitudeTarget:
    """Level at ``yaw_rad`` with the normalized ``thrust`` (the ground phases: the take-off ramp, zero after
    touchdown)."""
    q = quat_from_paper_angles(np.array([yaw_rad, 0.0, 0.0]))
    return AttitudeTarget(q, float(thrust), np.zeros(3), IGNORE_BODY_RATES, False, False)


def idle_attitude(yaw_rad: float) -> AttitudeTarget:
    """Streamed before OFFBOARD is engaged to a vehicle on the ground (proof of life for PX4): level, zero thrust."""
    return level_attitude(yaw_rad, 0.0)


def idle_torque() -> ActuatorControls:
    """Torque-mode pre-offboard setpoint: nothing."""
    return ActuatorControls(np.zeros(3), 0.0, False, False)


def _finite_sum(a: np.ndarray) -> bool:
    total = 0.0
    for x in a.tolist():  # floats: iterating the array itself would build a NumPy scalar per element
        total += x
    return math.isfinite(total)  # NaN when any term is NaN or ±Inf


def command_is_finite(cmd: CommandLike) -> bool:
    """True when every output the service uses is finite."""
    return (math.isfinite(float(cmd.thrust_n)) and _finite_sum(cmd.q_ned_frd) and _finite_sum(cmd.tau_body_frd_nm)
            and _finite_sum(cmd.force_desired_n))
