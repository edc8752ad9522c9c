"""PX4-like inner loops: quaternion attitude P → body-rate PID → torque, and a position/velocity controller.

Structure as in PX4's multicopter controllers (``mc_att_control``, ``mc_rate_control``, ``mc_pos_control``),
simplified: the attitude error is the full quaternion error (PX4 additionally prioritizes tilt over yaw),
the rate loop outputs an angular acceleration that the vehicle's *nominal* inertia turns into a torque
(so the gains do not depend on the airframe), and the position controller is P on position, PI on
velocity, then PX4's thrust-vector-to-attitude step (``frames.attitude_from_thrust_direction``).
All classes are pure state machines over numpy arrays; ``dt_s`` is explicit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard import frames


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
    q_err = frames.quat_multiply(frames.quat_conjugate(q_ned_frd), q_sp_ned_frd)
    if q_err[0] < 0.0:
        q_err = -q_err
    rate = 2.0 * gains.p * q_err[1:4]
    if rate_ff_frd is not None:
        rate = rate + rate_ff_frd
    return np.clip(rate, -gains.max_rate_rad_s, gains.max_rate_rad_s)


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
        err = rate_sp_frd - rate_frd
        rate_dot = np.zeros(3) if self._prev_rate is None else (rate_frd - self._prev_rate) / dt_s
        self._prev_rate = rate_frd.copy()
        acc = self.p * err + self.i * self.integral - self.d * rate_dot
        torque = self.inertia @ acc + np.cross(rate_frd, self.inertia @ rate_frd)
        saturated = np.abs(torque) >= self.max_torque
        grow = ~saturated | (np.sign(err) != np.sign(self.integral))
        self.integral = np.where(grow, np.clip(self.integral + err * dt_s, -self.integral_limit,
                                               self.integral_limit), self.integral)
        return np.clip(torque, -self.max_torque, self.max_torque)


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
