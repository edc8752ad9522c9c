"""The straight-line move of the auto modes (Hold with a reposition, Return): position, velocity and acceleration
setpoints from where the move starts to its target.

PX4's ``FlightTaskAuto`` feeds its position controller with a jerk-limited trajectory (``PositionSmoothing``)
towards the navigator's target. The emulator's move is simpler: the straight line from the start to the target,
flown with a **trapezoidal** speed profile (constant acceleration to the cruise speed, cruise, constant deceleration
to a stop at the target; a triangle when the line is too short to reach the cruise speed). Along the line the speed
is at most the cruise speed horizontally (MPC_XY_CRUISE or the command's, at most MPC_XY_VEL_MAX) and
MPC_Z_V_AUTO_UP / MPC_Z_V_AUTO_DN vertically, the acceleration at most MPC_ACC_HOR horizontally and
MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX vertically. A move started while the vehicle moves starts at its speed along
the line (no faster than the profile allows, and no faster than it can stop before the target).

What the emulator keeps of PX4's trajectory:

* the time stretch: when the vehicle lags behind the setpoint horizontally, the profile's time runs slower, by
  ``1 − min(lag / MPC_XY_ERR_MAX, 1)`` (PX4's ``PositionSmoothing::_generateTrajectory``; not when the vehicle is
  ahead of the setpoint);
* on the ground (landed) the move starts again from where the vehicle stands (PX4's ``FlightTaskAuto::reActivate``
  while landed), so it cannot run ahead during the spool-up and the takeoff ramp;
* the heading: the move's yaw if given, else PX4's default MPC_YAW_MODE 0 (face the target while farther than the
  acceptance radius, then keep the heading), turned at most MPC_YAWRAUTO_MAX (``FlightTaskAuto::_limitYawRate``),
  the turn rate as yaw-rate feed-forward.

Pure: the owner passes time steps and the vehicle's position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

_EPS = 1e-9


@dataclass(frozen=True)
class MoveLimits:
    """Speeds (m/s), accelerations (m/s²), the lag that stops the profile (m), the auto yaw rate (rad/s) and the
    radius inside which a move without a yaw stops turning towards its target (m)."""

    cruise_m_s: float
    up_m_s: float
    down_m_s: float
    acc_hor_m_s2: float
    acc_up_m_s2: float
    acc_down_m_s2: float
    xy_err_max_m: float
    yaw_rate_max_rad_s: float
    heading_radius_m: float


class MoveSample(NamedTuple):
    """The setpoint of one step (NED, SI)."""

    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    acceleration_ned_m_s2: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float


class Trapezoid(NamedTuple):
    """A speed profile over a distance: accelerate ``a`` from ``v0`` to ``v_peak`` (``t_acc`` s), cruise
    (``t_cruise`` s), decelerate ``a`` to 0 (``t_dec`` s)."""

    distance_m: float
    v0_m_s: float
    v_peak_m_s: float
    a_m_s2: float
    t_acc_s: float
    t_cruise_s: float
    t_dec_s: float

    @property
    def duration_s(self) -> float:
        return self.t_acc_s + self.t_cruise_s + self.t_dec_s


def trapezoid(distance_m: float, v0_m_s: float, v_max_m_s: float, a_m_s2: float) -> Trapezoid:
    """The fastest trapezoidal profile over ``distance_m`` starting at ``v0_m_s`` (clipped to what can still stop
    in the distance and to ``v_max_m_s``), at most ``v_max_m_s``, accelerating and braking at ``a_m_s2``."""
    d = max(float(distance_m), 0.0)
    a = max(float(a_m_s2), _EPS)
    v_max = max(float(v_max_m_s), _EPS)
    v0 = min(max(float(v0_m_s), 0.0), v_max, math.sqrt(2.0 * a * d))
    if d <= _EPS:
        return Trapezoid(d, 0.0, 0.0, a, 0.0, 0.0, 0.0)
    d_acc = (v_max**2 - v0**2) / (2.0 * a)
    d_dec = v_max**2 / (2.0 * a)
    if d_acc + d_dec <= d:
        v_peak = v_max
        t_cruise = (d - d_acc - d_dec) / v_max
    else:  # a triangle: the peak where accelerating from v0 meets braking to 0
        v_peak = math.sqrt((2.0 * a * d + v0**2) / 2.0)
        t_cruise = 0.0
    return Trapezoid(d, v0, v_peak, a, (v_peak - v0) / a, t_cruise, v_peak / a)


def trapezoid_at(p: Trapezoid, t_s: float) -> tuple[float, float, float]:
    """(distance m, speed m/s, acceleration m/s²) along the profile at time ``t_s`` (clamped to its ends)."""
    t = max(float(t_s), 0.0)
    if t >= p.duration_s:
        return p.distance_m, 0.0, 0.0
    a, v0, vp = p.a_m_s2, p.v0_m_s, p.v_peak_m_s
    if t < p.t_acc_s:
        return v0 * t + 0.5 * a * t * t, v0 + a * t, a
    s_acc = (vp * vp - v0 * v0) / (2.0 * a)
    t -= p.t_acc_s
    if t < p.t_cruise_s:
        return s_acc + vp * t, vp, 0.0
    s_cruise = s_acc + vp * p.t_cruise_s
    t -= p.t_cruise_s
    if t < p.t_dec_s:
        return s_cruise + vp * t - 0.5 * a * t * t, vp - a * t, -a
    return p.distance_m, 0.0, 0.0


def line_limits(direction: np.ndarray, limits: MoveLimits) -> tuple[float, float]:
    """(speed m/s, acceleration m/s²) along the unit ``direction`` (NED) that keep its horizontal and vertical
    parts within ``limits``."""
    u_xy = math.hypot(float(direction[0]), float(direction[1]))
    u_z = float(direction[2])
    speed = limits.cruise_m_s / u_xy if u_xy > _EPS else math.inf
    acc = limits.acc_hor_m_s2 / u_xy if u_xy > _EPS else math.inf
    if abs(u_z) > _EPS:
        up = u_z < 0.0
        speed = min(speed, (limits.up_m_s if up else limits.down_m_s) / abs(u_z))
        acc = min(acc, (limits.acc_up_m_s2 if up else limits.acc_down_m_s2) / abs(u_z))
    return (speed if math.isfinite(speed) else 0.0), (acc if math.isfinite(acc) else 1.0)


def _wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


class LineMove:
    """A move from ``start_ned_m`` to ``target_ned_m`` (see the module docstring).

    ``yaw_rad`` is the heading to fly (NaN: face the target, PX4's MPC_YAW_MODE 0), ``start_yaw_rad`` the yaw
    setpoint it turns from, ``start_velocity_ned_m_s`` the velocity the move starts with (its part along the line
    is kept).
    """

    def __init__(self, start_ned_m: np.ndarray, target_ned_m: np.ndarray, limits: MoveLimits, yaw_rad: float,
                 start_yaw_rad: float, start_velocity_ned_m_s: np.ndarray | None = None) -> None:
        self.target_ned_m = np.array(target_ned_m, dtype=float)
        self.limits = limits
        self.yaw_target_rad = float(yaw_rad)
        self.yaw_sp_rad = float(start_yaw_rad)
        self._heading_rad = float(start_yaw_rad)  # the heading a move without a yaw keeps inside the radius
        v = np.zeros(3) if start_velocity_ned_m_s is None else np.asarray(start_velocity_ned_m_s, dtype=float)
        self._begin(np.asarray(start_ned_m, dtype=float), v)

    def _begin(self, start_ned_m: np.ndarray, velocity_ned_m_s: np.ndarray) -> None:
        self.start_ned_m = start_ned_m.copy()
        delta = self.target_ned_m - self.start_ned_m
        length = float(np.linalg.norm(delta))
        self.direction = delta / length if length > _EPS else np.zeros(3)
        v_max, a = line_limits(self.direction, self.limits)
        v0 = float(velocity_ned_m_s @ self.direction)
        self.profile = trapezoid(length, v0, v_max, a)
        self.tau_s = 0.0

    @property
    def finished(self) -> bool:
        """The profile has reached the target (the setpoint stays there)."""
        return self.tau_s >= self.profile.duration_s

    def restart(self, position_ned_m: np.ndarray) -> None:
        """Start again from ``position_ned_m`` at rest (PX4 resets its trajectory to the vehicle while landed)."""
        self._begin(np.asarray(position_ned_m, dtype=float), np.zeros(3))

    def sample(self) -> MoveSample:
        """The setpoint at the profile's current time (the yaw as last advanced)."""
        return self._at(0.0)

    def _at(self, yaw_rate_rad_s: float) -> MoveSample:
        if self.finished:
            return MoveSample(self.target_ned_m.copy(), np.zeros(3), np.zeros(3), self.yaw_sp_rad, yaw_rate_rad_s)
        s, v, a = trapezoid_at(self.profile, self.tau_s)
        u = self.direction
        return MoveSample(self.start_ned_m + s * u, v * u, a * u, self.yaw_sp_rad, yaw_rate_rad_s)

    def advance(self, dt_s: float, position_ned_m: np.ndarray) -> MoveSample:
        """Move the profile on by ``dt_s`` (stretched while the vehicle at ``position_ned_m`` lags behind) and turn the
        yaw setpoint; returns the new setpoint."""
        now = self.sample()
        lag_xy = now.position_ned_m[:2] - position_ned_m[:2]
        stretch = 1.0
        err_max = self.limits.xy_err_max_m
        if err_max > 0.0 and float(lag_xy @ now.velocity_ned_m_s[:2]) >= 0.0:
            stretch = 1.0 - min(math.hypot(float(lag_xy[0]), float(lag_xy[1])) / err_max, 1.0)
        self.tau_s = min(self.tau_s + dt_s * stretch, self.profile.duration_s)
        return self._at(self._turn(dt_s, position_ned_m))

    def _turn(self, dt_s: float, position_ned_m: np.ndarray) -> float:
        """Turn the yaw setpoint towards the move's heading at most MPC_YAWRAUTO_MAX; returns the turn rate (rad/s)."""
        desired = self.yaw_target_rad
        if not math.isfinite(desired):
            to_target = self.target_ned_m[:2] - position_ned_m[:2]
            if math.hypot(float(to_target[0]), float(to_target[1])) > self.limits.heading_radius_m:
                self._heading_rad = math.atan2(float(to_target[1]), float(to_target[0]))
            desired = self._heading_rad
        step_max = self.limits.yaw_rate_max_rad_s * dt_s
        step = min(max(_wrap_pi(desired - self.yaw_sp_rad), -step_max), step_max)
        self.yaw_sp_rad = _wrap_pi(self.yaw_sp_rad + step)
        return step / dt_s if dt_s > 0.0 else 0.0
