"""PX4's multicopter loops: attitude (``AttitudeControl``) → body-rate PID (``RateControl``) → normalized torque,
and the position/velocity controller (``PositionControl``) with PX4's thrust-vector-to-attitude step.

The emulator's vehicle flies these (:class:`Px4AttitudeControl`, :class:`Px4RateControl`,
:class:`PositionController` with :func:`bodyz_to_attitude`): the attitude error with PX4's tilt priority
(MC_YAW_WEIGHT) and the yaw-rate feed-forward about the world's z axis, the rate loop's PID with PX4's gains on
normalized torques (the mixer turns them into motor commands; nothing here knows the inertia), and
``ControlMath::bodyzToAttitude``. All are written from PX4's sources' equations, in numpy and compiled helpers.

:func:`attitude_rate_setpoint` and :class:`RateController` are a simpler pair kept for offline comparisons
(``tests/core``): full-quaternion attitude P, and a rate PID that turns angular acceleration into torque with a
given inertia. The vehicle does not use them.

All classes are pure state machines over numpy arrays; ``dt_s`` is explicit. The attitude and rate loops run
every simulated step, so their arithmetic is compiled: one call each instead of a dozen small numpy calls.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from offboard._jit import njit
from offboard.mat3 import cross, mv
from sim_bridge import wire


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
    q_err = wire.quat_multiply(wire.quat_conjugate(q), q_sp)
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
        self.prev_rate_rad_s: np.ndarray | None = None

    def update(self, rate_sp_frd: np.ndarray, rate_frd: np.ndarray, dt_s: float) -> np.ndarray:
        rate = np.array(rate_frd, dtype=float)
        prev = self.prev_rate_rad_s
        torque, self.integral = _rate_pid(
            np.asarray(rate_sp_frd, dtype=float), rate, rate if prev is None else prev, prev is not None,
            self.integral, self.inertia, self.max_torque, float(self.p), float(self.i), float(self.d),
            float(self.integral_limit), float(dt_s))
        self.prev_rate_rad_s = rate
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
    """P position → PI velocity → normalized thrust vector → attitude setpoint (PX4's ``bodyzToAttitude``) and
    collective thrust."""

    def __init__(self, gains: PositionGains, gravity_m_s2: float = 9.81) -> None:
        self.gains = gains
        self.g = gravity_m_s2
        self.reset()

    def reset(self) -> None:
        self.vel_integral = np.zeros(3)
        self.acc_sp = np.zeros(3)
        self.vel_sp = np.zeros(3)  # the last step's velocity setpoint (NED, m/s)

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
        # PX4's constrain(v, -up, down): the lower bound wins when the takeoff ramp's negative upward limit
        # (a forced descent: zero thrust on the ground) is above the downward one
        vel_sp[2] = -g.z_vel_max_up if vel_sp[2] < -g.z_vel_max_up else min(vel_sp[2], g.z_vel_max_dn)
        self.vel_sp = vel_sp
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
        self.acc_sp = acc
        q_sp = bodyz_to_attitude(-thr, sp.yaw_rad)
        return q_sp, float(np.linalg.norm(thr))

    def update_hover_thrust(self, hover_thrust: float) -> None:
        """PX4's ``PositionControl::updateHoverThrust``: a new hover thrust, the vertical integrator moved so that
        the thrust of the last step does not jump (``(a - g) Th / Th' + g - a`` added to it)."""
        previous = self.gains.hover_thrust
        if hover_thrust == previous:
            return
        self.gains.hover_thrust = hover_thrust
        a_z = float(self.acc_sp[2])
        delta_acc = (a_z - self.g) * previous / hover_thrust + self.g - a_z
        if self.gains.z_vel_i > 0.0:
            self.vel_integral[2] += delta_acc / self.gains.z_vel_i


# ---------------------------------------------------------------------------------------------- PX4's loops


@njit(cache=True)
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """``a · b`` without BLAS."""
    out = 0.0
    for i in range(a.size):
        out += a[i] * b[i]
    return out


@njit(cache=True)
def _quat_between(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The shortest rotation taking unit vector ``src`` to ``dst`` (PX4 matrix's ``Quaternion(src, dst)``)."""
    cr = cross(src, dst)
    dt = src[0] * dst[0] + src[1] * dst[1] + src[2] * dst[2]
    q = np.empty(4)
    if math.sqrt(cr[0] ** 2 + cr[1] ** 2 + cr[2] ** 2) < 1e-5 and dt < 0.0:
        a = np.abs(src)
        if a[0] < a[1]:
            if a[0] < a[2]:
                cr = np.array([0.0, src[2], -src[1]])
            else:
                cr = np.array([src[1], -src[0], 0.0])
        elif a[1] < a[2]:
            cr = np.array([-src[2], 0.0, src[0]])
        else:
            cr = np.array([src[1], -src[0], 0.0])
        n = math.sqrt(cr[0] ** 2 + cr[1] ** 2 + cr[2] ** 2)
        cr = cr / n
        q[0] = 0.0
    else:
        q[0] = dt + math.sqrt(_dot(src, src) * _dot(dst, dst))
    q[1:4] = cr
    return q / math.sqrt(_dot(q, q))


@njit(cache=True)
def _canonical(q: np.ndarray) -> np.ndarray:
    """``q`` or ``-q``, whichever has ``w >= 0`` (PX4's ``canonical``)."""
    return -q if q[0] < 0.0 else q


@njit(cache=True)
def px4_attitude_rates(q: np.ndarray, q_sp: np.ndarray, gain: np.ndarray, yaw_weight: float, yawspeed_sp: float,
                       rate_limit: np.ndarray) -> np.ndarray:
    """PX4's ``AttitudeControl::update``: body-rate setpoint (rad/s, FRD) to bring ``q`` to ``q_sp``.

    The reduced attitude (the tilt that brings the thrust axis to the setpoint's) comes first; the yaw part of the
    remaining rotation is scaled by ``yaw_weight`` (MC_YAW_WEIGHT, the yaw gain compensated by ``1/yaw_weight``
    so that the yaw response keeps MC_YAW_P); ``ω_sp = 2 K q_e.xyz`` with ``q_e = q⁻¹ q_d``; the yaw-rate
    feed-forward ``yawspeed_sp`` (about the world's z axis, NaN: none) is added in body axes; each axis is clipped
    to ``rate_limit``.
    """
    R = wire.rotation_from_quat(q)
    R_sp = wire.rotation_from_quat(q_sp)
    e_z = R[:, 2].copy()
    e_z_d = R_sp[:, 2].copy()
    qd_red = _quat_between(e_z, e_z_d)
    if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
        qd_red = q_sp.copy()
    else:
        qd_red = wire.quat_multiply(qd_red, q)
    q_mix = _canonical(wire.quat_multiply(wire.quat_conjugate(qd_red), q_sp))
    w = min(max(yaw_weight, 0.0), 1.0)
    c0 = min(max(q_mix[0], -1.0), 1.0)
    c3 = min(max(q_mix[3], -1.0), 1.0)
    qd = wire.quat_multiply(qd_red, np.array([math.cos(w * math.acos(c0)), 0.0, 0.0, math.sin(w * math.asin(c3))]))
    qe = _canonical(wire.quat_multiply(wire.quat_conjugate(q), qd))
    out = np.empty(3)
    for k in range(3):
        g = gain[k]
        if k == 2 and w > 1e-4:
            g = g / w
        out[k] = 2.0 * qe[k + 1] * g
    if math.isfinite(yawspeed_sp):
        for k in range(3):
            out[k] += R[2, k] * yawspeed_sp  # the world z axis in body axes, times the yaw rate
    for k in range(3):
        out[k] = _clip(out[k], -rate_limit[k], rate_limit[k])
    return out


@dataclass
class Px4AttitudeGains:
    """MC_ROLL_P, MC_PITCH_P, MC_YAW_P (1/s), MC_YAW_WEIGHT, and MC_*RATE_MAX (rad/s)."""

    p: np.ndarray
    yaw_weight: float
    max_rate_rad_s: np.ndarray


@dataclass
class Px4RateGains:
    """PX4's MC_*RATE_P/I/D/FF per FRD axis (already multiplied by MC_*RATE_K), and MC_*_INT_LIM."""

    p: np.ndarray
    i: np.ndarray
    d: np.ndarray
    ff: np.ndarray
    integral_limit: np.ndarray


AXES = ("ROLL", "PITCH", "YAW")  # PX4's parameter names per FRD axis: MC_ROLL_P, MC_ROLLRATE_P, ...
INTEGRAL_LIMIT_PARAMS = ("MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM")
DGYRO_CUTOFF_HZ = 30.0  # PX4's IMU_DGYRO_CUTOFF: the low-pass on the rate derivative the D term acts on


def px4_attitude_gains(params: Mapping[str, float]) -> Px4AttitudeGains:
    """The attitude controller's gains from PX4's parameters (MC_*_P, MC_YAW_WEIGHT, MC_*RATE_MAX in deg/s)."""
    return Px4AttitudeGains(np.array([params[f"MC_{a}_P"] for a in AXES], dtype=float), float(params["MC_YAW_WEIGHT"]),
                            np.radians([params[f"MC_{a}RATE_MAX"] for a in AXES]))


def px4_rate_gains(params: Mapping[str, float]) -> Px4RateGains:
    """The rate controller's gains from PX4's parameters: MC_*RATE_P/I/D times MC_*RATE_K (PX4's parallel form),
    MC_*RATE_FF and the integral limits."""
    k = np.array([params[f"MC_{a}RATE_K"] for a in AXES], dtype=float)
    return Px4RateGains(k * [params[f"MC_{a}RATE_P"] for a in AXES], k * [params[f"MC_{a}RATE_I"] for a in AXES],
                        k * [params[f"MC_{a}RATE_D"] for a in AXES],
                        np.array([params[f"MC_{a}RATE_FF"] for a in AXES], dtype=float),
                        np.array([params[n] for n in INTEGRAL_LIMIT_PARAMS], dtype=float))


def px4_attitude_rate_setpoint(q_ned_frd: np.ndarray, q_sp_ned_frd: np.ndarray, gains: Px4AttitudeGains,
                               yawspeed_sp_rad_s: float = math.nan) -> np.ndarray:
    """:func:`px4_attitude_rates` with the gains of ``gains``."""
    return px4_attitude_rates(np.asarray(q_ned_frd, float), np.asarray(q_sp_ned_frd, float), gains.p,
                              float(gains.yaw_weight), float(yawspeed_sp_rad_s), gains.max_rate_rad_s)


@njit(cache=True)
def bodyz_to_attitude(body_z_ned: np.ndarray, yaw_rad: float) -> np.ndarray:
    """PX4's ``ControlMath::bodyzToAttitude``: the attitude whose body z axis is ``body_z_ned`` and whose heading is
    as close to ``yaw_rad`` as that allows. ``y_C = (-sin ψ, cos ψ, 0)``, ``x_b = y_C × z_b`` (negated when
    upside down; straight down when ``z_b`` is horizontal), ``y_b = z_b × x_b``.
    """
    z = body_z_ned.copy()
    if _dot(z, z) < 1.1920929e-07:
        z = np.array([0.0, 0.0, 1.0])
    z = z / math.sqrt(_dot(z, z))
    y_c = np.array([-math.sin(yaw_rad), math.cos(yaw_rad), 0.0])
    x = cross(y_c, z)
    if z[2] < 0.0:
        x = -x
    if abs(z[2]) < 1e-6:
        x = np.array([0.0, 0.0, 1.0])
    x = x / math.sqrt(_dot(x, x))
    y = cross(z, x)
    R = np.empty((3, 3))
    R[:, 0] = x
    R[:, 1] = y
    R[:, 2] = z
    return wire.quat_from_rotation(R)


@njit(cache=True)
def px4_rate_pid(rate_sp: np.ndarray, rate: np.ndarray, prev_rate: np.ndarray, accel_prev: np.ndarray,
                  alpha: float, has_prev: bool, integral: np.ndarray, p: np.ndarray, i: np.ndarray, d: np.ndarray,
                  ff: np.ndarray, lim: np.ndarray, sat_pos: np.ndarray, sat_neg: np.ndarray, landed: bool,
                  dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(normalized torque, new integral, new filtered rate derivative)`` of :meth:`Px4RateControl.update`."""
    accel = accel_prev.copy()
    if has_prev:
        for k in range(3):
            accel[k] += alpha * ((rate[k] - prev_rate[k]) / dt_s - accel[k])
    torque = np.empty(3)
    new_integral = integral.copy()
    for k in range(3):
        err = rate_sp[k] - rate[k]
        torque[k] = p[k] * err + integral[k] - d[k] * accel[k] + ff[k] * rate_sp[k]
        if landed:
            continue
        e = err
        if sat_pos[k]:
            e = min(e, 0.0)
        if sat_neg[k]:
            e = max(e, 0.0)
        i_factor = e / math.radians(400.0)
        i_factor = max(0.0, 1.0 - i_factor * i_factor)
        value = integral[k] + i_factor * i[k] * e * dt_s
        if math.isfinite(value):
            new_integral[k] = _clip(value, -lim[k], lim[k])
    return torque, new_integral, accel


class Px4RateControl:
    """PX4's ``RateControl``: ``τ_norm = P e + ∫ I e - D ω̇_f + FF ω_sp`` per axis, on normalized torques.

    The derivative acts on the gyro rate's derivative through a first-order low-pass (PX4's IMU_DGYRO_CUTOFF,
    30 Hz); the integral is frozen on the ground, grows only away from an axis the allocator reports saturated
    (``set_saturation``), is scaled down for large errors (PX4's i_factor, 400°/s) and clamped to the limits.
    """

    def __init__(self, gains: Px4RateGains, dgyro_cutoff_hz: float = DGYRO_CUTOFF_HZ) -> None:
        self.gains = gains
        self.dgyro_cutoff_hz = dgyro_cutoff_hz
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(3)
        self.prev_rate_rad_s: np.ndarray | None = None
        self.accel_rad_s2 = np.zeros(3)
        self.saturated_positive = np.zeros(3, dtype=bool)
        self.saturated_negative = np.zeros(3, dtype=bool)

    def set_saturation(self, unallocated: np.ndarray) -> None:
        """The allocator's unallocated torque command (normalized): > 0 means saturated upwards on that axis."""
        self.saturated_positive = unallocated > 1e-4
        self.saturated_negative = unallocated < -1e-4

    def update(self, rate_sp_frd: np.ndarray, rate_frd: np.ndarray, dt_s: float, landed: bool = False) -> np.ndarray:
        rate = np.array(rate_frd, dtype=float)
        has_prev = self.prev_rate_rad_s is not None and dt_s > 0.0
        alpha = dt_s / (dt_s + 1.0 / (2.0 * math.pi * self.dgyro_cutoff_hz)) if has_prev else 0.0
        prev = rate if self.prev_rate_rad_s is None else self.prev_rate_rad_s
        self.prev_rate_rad_s = rate
        g = self.gains
        torque, self.integral, self.accel_rad_s2 = px4_rate_pid(
            np.asarray(rate_sp_frd, dtype=float), rate, prev, self.accel_rad_s2, alpha, has_prev, self.integral, g.p,
            g.i, g.d, g.ff, g.integral_limit, self.saturated_positive, self.saturated_negative, landed, float(dt_s))
        return torque
