"""PX4-like inner loops: quaternion attitude P → body-rate PID → torque, and a position/velocity controller.

Structure as in PX4's multicopter controllers (``mc_att_control``, ``mc_rate_control``, ``mc_pos_control``),
simplified: the attitude error is the full quaternion error (PX4 additionally prioritizes tilt over yaw),
the rate loop outputs an angular acceleration that the vehicle's *nominal* inertia turns into a torque
(so the gains do not depend on the airframe), and the position controller is P on position, PI on
velocity, then PX4's thrust-vector-to-attitude step (``frames.attitude_from_thrust_direction``).
All classes are pure state machines over numpy arrays; ``dt_s`` is explicit. The attitude and rate loops run
every simulated step (250 Hz), so their arithmetic is compiled (``_attitude_rate``, ``_rate_pid``): one call
each instead of a dozen small numpy calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard import frames
from offboard._jit import njit
from offboard.mat3 import cross, mv


@dataclass
class AttitudeGains:
    """Attitude P gains (1/s) and rate limits (rad/s) per FRD axis (roll, pitch, yaw)."""

    p: np.ndarray
    max_rate_rad_s: np.ndarray


def attitude_rate_setpoint(q_ned_frd: np.ndarray, q_sp_ned_frd: np.ndarray, gains: AttitudeGains,
                           rate_ff_frd: np.ndarray | None = None) -> np.ndarray:
    """Body-rate setpoint (rad/s, FRD) driving ``q_ned_frd`` to ``q_sp_ned_frd``.

    ``q_err = q⁻¹ ⊗ q_sp`` (shortest way, ``w >= 0``); ``ω_sp = 2 K q_err.xyz (+ feed-forward)``, clipped.
    """
    ff = _NO_FEED_FORWARD if rate_ff_frd is None else np.asarray(rate_ff_frd, dtype=float)
    return _attitude_rate(np.asarray(q_ned_frd, dtype=float), np.asarray(q_sp_ned_frd, dtype=float),
                          gains.p, gains.max_rate_rad_s, ff, rate_ff_frd is not None)


_NO_FEED_FORWARD = np.zeros(3)


@njit(cache=True)
def _clip(v: float, lo: float, hi: float) -> float:
    """``np.clip`` of a scalar (NaN stays NaN)."""
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@njit(cache=True)
def _sign(v: float) -> float:
    """``np.sign`` of a scalar (NaN stays NaN)."""
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return v


@njit(cache=True)
def _attitude_rate(q: np.ndarray, q_sp: np.ndarray, p: np.ndarray, max_rate: np.ndarray, ff: np.ndarray,
                   use_ff: bool) -> np.ndarray:
    q_err = frames.quat_multiply(frames.quat_conjugate(q), q_sp)
    if q_err[0] < 0.0:
        q_err = -q_err
    out = np.empty(3)
    for k in range(3):
        r = 2.0 * p[k] * q_err[k + 1]
        if use_ff:
            r = r + ff[k]
        out[k] = _clip(r, -max_rate[k], max_rate[k])
    return out


@njit(cache=True)
def _rate_pid(rate_sp: np.ndarray, rate: np.ndarray, prev_rate: np.ndarray, has_prev: bool, integral: np.ndarray,
              inertia: np.ndarray, max_torque: np.ndarray, p: float, i: float, d: float, integral_limit: float,
              dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(torque, new integral)`` of :meth:`RateController.update`."""
    err = np.empty(3)
    acc = np.empty(3)
    for k in range(3):
        err[k] = rate_sp[k] - rate[k]
        rate_dot = (rate[k] - prev_rate[k]) / dt_s if has_prev else 0.0
        acc[k] = p * err[k] + i * integral[k] - d * rate_dot
    torque = mv(inertia, acc) + cross(rate, mv(inertia, rate))
    new_integral = np.empty(3)
    for k in range(3):
        saturated = abs(torque[k]) >= max_torque[k]
        if not saturated or _sign(err[k]) != _sign(integral[k]):
            new_integral[k] = _clip(integral[k] + err[k] * dt_s, -integral_limit, integral_limit)
        else:
            new_integral[k] = integral[k]
        torque[k] = _clip(torque[k], -max_torque[k], max_torque[k])
    return torque, new_integral


class RateController:
    """Body-rate PID producing a body torque (N·m): ``τ = J (P e + I ∫e - D ω̇) + ω × J ω``.

    The integrator is clamped to ``integral_limit`` (rad) and frozen while the output saturates.
    """

    def __init__(self, inertia_kg_m2: np.ndarray, max_torque_nm: np.ndarray, p: float, i: float, d: float,
                 integral_limit_rad: float = 0.3) -> None:
        self.inertia = np.asarray(inertia_kg_m2, float)
        self.max_torque = np.asarray(max_torque_nm, float)
        self.p, self.i, self.d = p, i, d
        self.integral_limit = integral_limit_rad
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(3)
        self._prev_rate: np.ndarray | None = None

    def update(self, rate_sp_frd: np.ndarray, rate_frd: np.ndarray, dt_s: float) -> np.ndarray:
        rate = np.array(rate_frd, dtype=float)
        prev = self._prev_rate
        torque, self.integral = _rate_pid(
            np.asarray(rate_sp_frd, dtype=float), rate, rate if prev is None else prev, prev is not None,
            self.integral, self.inertia, self.max_torque, float(self.p), float(self.i), float(self.d),
            float(self.integral_limit), float(dt_s))
        self._prev_rate = rate
        return torque


@dataclass
class PositionGains:
    """PX4's MPC_* gains and limits (SI; tilt in rad; thrust normalized 0..1)."""

    xy_p: float
    z_p: float
    xy_vel_p: float
    xy_vel_i: float
    z_vel_p: float
    z_vel_i: float
    xy_vel_max: float
    z_vel_max_up: float
    z_vel_max_dn: float
    tilt_max_rad: float
    thr_min: float
    thr_max: float
    hover_thrust: float


@dataclass
class PositionSetpoint:
    """A NED setpoint; NaN in a component means "not controlled" (as PX4's trajectory_setpoint)."""

    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    acceleration_ned_m_s2: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float = 0.0


class PositionController:
    """P position → PI velocity → normalized thrust vector → attitude setpoint and collective thrust."""

    def __init__(self, gains: PositionGains, gravity_m_s2: float = 9.81) -> None:
        self.gains = gains
        self.g = gravity_m_s2
        self.reset()

    def reset(self) -> None:
        self.vel_integral = np.zeros(3)

    def update(self, sp: PositionSetpoint, position_ned_m: np.ndarray, velocity_ned_m_s: np.ndarray,
               dt_s: float) -> tuple[np.ndarray, float]:
        """Returns ``(q_sp_ned_frd, thrust_normalized)``."""
        g = self.gains
        vel_sp = np.where(np.isfinite(sp.velocity_ned_m_s), sp.velocity_ned_m_s, 0.0)
        has_pos = np.isfinite(sp.position_ned_m)
        kp = np.array([g.xy_p, g.xy_p, g.z_p])
        vel_sp = vel_sp + np.where(has_pos, kp * (np.nan_to_num(sp.position_ned_m) - position_ned_m), 0.0)
        vxy = math.hypot(vel_sp[0], vel_sp[1])
        if vxy > g.xy_vel_max:
            vel_sp[:2] *= g.xy_vel_max / vxy
        vel_sp[2] = min(max(vel_sp[2], -g.z_vel_max_up), g.z_vel_max_dn)
        err = vel_sp - velocity_ned_m_s
        kv = np.array([g.xy_vel_p, g.xy_vel_p, g.z_vel_p])
        ki = np.array([g.xy_vel_i, g.xy_vel_i, g.z_vel_i])
        acc = kv * err + ki * self.vel_integral
        acc = acc + np.where(np.isfinite(sp.acceleration_ned_m_s2), sp.acceleration_ned_m_s2, 0.0)
        # PX4: thrust = (acc - g e3) * hover / g, then tilt and magnitude limits with vertical priority.
        thr = np.array([acc[0], acc[1], acc[2] - self.g]) * (g.hover_thrust / self.g)
        thr_z = min(max(thr[2], -g.thr_max), -g.thr_min)
        max_xy = min(abs(thr_z) * math.tan(g.tilt_max_rad), math.sqrt(max(g.thr_max**2 - thr_z**2, 0.0)))
        txy = math.hypot(thr[0], thr[1])
        saturated_xy = txy > max_xy
        if saturated_xy:
            thr[:2] *= max_xy / txy
        saturated_z = thr[2] != thr_z
        thr[2] = thr_z
        grow = np.array([not saturated_xy, not saturated_xy, not saturated_z]) | (
            np.sign(err) != np.sign(self.vel_integral))
        self.vel_integral = np.where(grow, self.vel_integral + err * dt_s, self.vel_integral)
        q_sp = frames.attitude_from_thrust_direction(thr, sp.yaw_rad)
        return q_sp, float(np.linalg.norm(thr))
