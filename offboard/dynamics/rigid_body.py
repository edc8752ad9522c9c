"""A 6-DoF multicopter rigid body in NED / FRD with quaternions, motor lag, drag and wind.

State ``x`` (17,)::

    x = (p_ned (3), v_ned (3), q_ned_frd (4), omega_frd (3), thrust_n (1), torque_frd_nm (3))
         m            m/s       (w, x, y, z)     rad/s         N              N·m

``thrust_n`` and ``torque_frd_nm`` are the *realized* actuator outputs; they follow the commanded
values through a first-order lag of time constant ``motor_time_constant_s`` (a lumped motor/ESC
model). Thrust acts along ``-z_frd``.

Forces (NED): gravity ``m g e3``, thrust ``-T R e3``, and aerodynamic drag on the air-relative velocity
in body axes, ``F_frd = -(c_lin ∘ v_rel + c_quad ∘ |v_rel| ∘ v_rel)`` per axis, with
``v_rel = Rᵀ (v_ned - wind_ned)``. Moments (FRD): ``J ω̇ = τ - ω × J ω - c_ang ∘ ω``.

The input (commanded thrust, commanded torque, wind) is held over an integration step; integrate with
``rk4_step(derivative_held_input, t, x, h, (params, thrust_cmd_n, torque_cmd_nm, wind_ned))``
and renormalize the quaternion afterwards (``normalize_state``). ``rk4_step_held_input`` is the same step
compiled in one function (a loop over ``rk4.py``'s stages, as ``rk4_step`` orders them), bit for bit, for loops
that call it once per step (the emulator): one call from Python instead of four plus the combination.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from offboard._jit import njit
from offboard.dynamics.rk4 import RK4_STAGES, rk4_combine, rk4_stage_state
from offboard.frames import rotation_from_quat
from offboard.mat3 import mtv, solve3

STATE_SIZE = 17
STATE_NAMES = (
    "n",
    "e",
    "d",
    "vn",
    "ve",
    "vd",
    "qw",
    "qx",
    "qy",
    "qz",
    "p",
    "q",
    "r",
    "thrust",
    "tau_x",
    "tau_y",
    "tau_z",
)


class RigidBodyParams(NamedTuple):
    """Physical parameters of the rigid body (all SI).

    Attributes
    ----------
    mass_kg : float
    inertia_kg_m2 : ndarray (3, 3)
        Body inertia about the centre of mass, FRD axes.
    gravity_m_s2 : float
        Acts along +down.
    drag_linear_n_s_m : ndarray (3,)
        Linear drag coefficients per body axis (N per m/s).
    drag_quadratic_n_s2_m2 : ndarray (3,)
        Quadratic drag coefficients per body axis (N per (m/s)²).
    drag_angular_nm_s : ndarray (3,)
        Rotational damping per body axis (N·m per rad/s).
    motor_time_constant_s : float
        First-order lag of thrust and torques; 0 means no lag (outputs equal commands).
    """

    mass_kg: float
    inertia_kg_m2: np.ndarray
    gravity_m_s2: float
    drag_linear_n_s_m: np.ndarray
    drag_quadratic_n_s2_m2: np.ndarray
    drag_angular_nm_s: np.ndarray
    motor_time_constant_s: float


def default_params() -> RigidBodyParams:
    """A 1.5 kg quadrotor of about 0.5 m span (inertia like PX4's x500 SITL model)."""
    return RigidBodyParams(
        mass_kg=1.5,
        inertia_kg_m2=np.diag([0.029, 0.029, 0.055]),
        gravity_m_s2=9.81,
        drag_linear_n_s_m=np.array([0.10, 0.10, 0.20]),
        drag_quadratic_n_s2_m2=np.array([0.05, 0.05, 0.10]),
        drag_angular_nm_s=np.array([0.003, 0.003, 0.003]),
        motor_time_constant_s=0.02,
    )


def initial_state(
    position_ned_m: np.ndarray | None = None, q_ned_frd: np.ndarray | None = None
) -> np.ndarray:
    """A state at rest at ``position_ned_m`` (default 0), attitude ``q_ned_frd`` (default level, north)."""
    x = np.zeros(STATE_SIZE)
    if position_ned_m is not None:
        x[0:3] = position_ned_m
    x[6:10] = (1.0, 0.0, 0.0, 0.0) if q_ned_frd is None else q_ned_frd
    return x


@njit(cache=True)
def derivative(
    x: np.ndarray,
    thrust_cmd_n: float,
    torque_cmd_nm: np.ndarray,
    wind_ned_m_s: np.ndarray,
    p: RigidBodyParams,
) -> np.ndarray:
    """``ẋ`` (17,) for commanded thrust (N), commanded body torque (3,) (N·m) and wind (3,) NED (m/s)."""
    # Written with scalars (the products and sums of mtv, mv and cross, in their order) to avoid a dozen small
    # array allocations per call: the emulator evaluates it five times per 4 ms step.
    lag = p.motor_time_constant_s > 0.0
    if lag:
        thrust = x[13]
        t0, t1, t2 = x[14], x[15], x[16]
    else:
        thrust = thrust_cmd_n
        t0, t1, t2 = torque_cmd_nm[0], torque_cmd_nm[1], torque_cmd_nm[2]
    R = rotation_from_quat(x[6:10])
    d0 = x[3] - wind_ned_m_s[0]
    d1 = x[4] - wind_ned_m_s[1]
    d2 = x[5] - wind_ned_m_s[2]
    cl = p.drag_linear_n_s_m
    cq = p.drag_quadratic_n_s2_m2
    r0 = 0.0 + R[0, 0] * d0 + R[1, 0] * d1 + R[2, 0] * d2  # v_rel_frd = Rᵀ (v - wind)
    r1 = 0.0 + R[0, 1] * d0 + R[1, 1] * d1 + R[2, 1] * d2
    r2 = 0.0 + R[0, 2] * d0 + R[1, 2] * d1 + R[2, 2] * d2
    f0 = -(cl[0] * r0 + cq[0] * abs(r0) * r0)
    f1 = -(cl[1] * r1 + cq[1] * abs(r1) * r1)
    f2 = -(cl[2] * r2 + cq[2] * abs(r2) * r2)
    f2 -= thrust
    xd = np.empty(STATE_SIZE)
    xd[0] = x[3]
    xd[1] = x[4]
    xd[2] = x[5]
    m = p.mass_kg
    xd[3] = (0.0 + R[0, 0] * f0 + R[0, 1] * f1 + R[0, 2] * f2) / m
    xd[4] = (0.0 + R[1, 0] * f0 + R[1, 1] * f1 + R[1, 2] * f2) / m
    xd[5] = (0.0 + R[2, 0] * f0 + R[2, 1] * f1 + R[2, 2] * f2) / m
    xd[5] += p.gravity_m_s2
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    w0, w1, w2 = x[10], x[11], x[12]
    xd[6] = 0.5 * (-q1 * w0 - q2 * w1 - q3 * w2)
    xd[7] = 0.5 * (q0 * w0 + q2 * w2 - q3 * w1)
    xd[8] = 0.5 * (q0 * w1 - q1 * w2 + q3 * w0)
    xd[9] = 0.5 * (q0 * w2 + q1 * w1 - q2 * w0)
    J = p.inertia_kg_m2
    j0 = 0.0 + J[0, 0] * w0 + J[0, 1] * w1 + J[0, 2] * w2
    j1 = 0.0 + J[1, 0] * w0 + J[1, 1] * w1 + J[1, 2] * w2
    j2 = 0.0 + J[2, 0] * w0 + J[2, 1] * w1 + J[2, 2] * w2
    ca = p.drag_angular_nm_s
    m_frd = np.empty(3)
    m_frd[0] = t0 - (w1 * j2 - w2 * j1) - ca[0] * w0
    m_frd[1] = t1 - (w2 * j0 - w0 * j2) - ca[1] * w1
    m_frd[2] = t2 - (w0 * j1 - w1 * j0) - ca[2] * w2
    xd[10:13] = solve3(J, m_frd)
    if lag:
        tau = p.motor_time_constant_s
        xd[13] = (thrust_cmd_n - thrust) / tau
        xd[14] = (torque_cmd_nm[0] - t0) / tau
        xd[15] = (torque_cmd_nm[1] - t1) / tau
        xd[16] = (torque_cmd_nm[2] - t2) / tau
    else:
        xd[13] = 0.0
        xd[14:17] = 0.0
    return xd


@njit(cache=True)
def derivative_held_input(t: float, x: np.ndarray, params: tuple) -> np.ndarray:
    """``f(t, x, (p, thrust_cmd_n, torque_cmd_nm, wind_ned_m_s))`` for ``rk4_step``."""
    p, thrust_cmd_n, torque_cmd_nm, wind_ned_m_s = params
    return derivative(x, thrust_cmd_n, torque_cmd_nm, wind_ned_m_s, p)


@njit(cache=True)
def normalize_state(
    x: np.ndarray, thrust_cmd_n: float, torque_cmd_nm: np.ndarray, p: RigidBodyParams
) -> np.ndarray:
    """Renormalize the quaternion (``w >= 0``); without motor lag, realized outputs = commands."""
    out = x.copy()
    q = out[6:10]
    n = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    s = 1.0 / n if q[0] >= 0.0 else -1.0 / n
    out[6:10] = q * s
    if p.motor_time_constant_s <= 0.0:
        out[13] = thrust_cmd_n
        out[14:17] = torque_cmd_nm
    return out


@njit(cache=True)
def specific_force_frd(x: np.ndarray, xdot: np.ndarray, gravity_m_s2: float) -> np.ndarray:
    """What an accelerometer measures (m/s², FRD): ``Rᵀ (a_ned - g e3)``."""
    a = xdot[3:6].copy()
    a[2] -= gravity_m_s2
    return mtv(rotation_from_quat(x[6:10]), a)


@njit(cache=True)
def rk4_step_held_input(
    x: np.ndarray,
    h_s: float,
    thrust_cmd_n: float,
    torque_cmd_nm: np.ndarray,
    wind_ned_m_s: np.ndarray,
    p: RigidBodyParams,
) -> np.ndarray:
    """One RK4 step of ``h_s`` seconds with the input held, then ``normalize_state``.

    The same arithmetic as ``normalize_state(rk4_step(derivative_held_input, t, x, h_s, (p, thrust_cmd_n,
    torque_cmd_nm, wind_ned_m_s)), ...)`` (the derivative does not depend on ``t``), in one compiled call.
    """
    k = np.empty((RK4_STAGES, x.size))
    for s in range(RK4_STAGES):
        k[s] = derivative(rk4_stage_state(x, h_s, k[s - 1], s), thrust_cmd_n, torque_cmd_nm, wind_ned_m_s, p)
    return normalize_state(rk4_combine(x, h_s, k[0], k[1], k[2], k[3]), thrust_cmd_n, torque_cmd_nm, p)
