"""The emulator's wire conventions: MAVLink's frames, quaternions, Euler angles and rates, written for the emulator.

The emulator does not take these from ``offboard.frames`` (the controller's module): the two sides of the link
are written separately, so that a convention error on one side shows up as a flight that goes wrong instead of
cancelling out. ``tests/sim/test_wire_conventions.py`` checks every function here against pymavlink's own
quaternion and rotation helpers (``pymavlink.quaternion``, ``pymavlink.rotmat``) and against hand-derived cases.

Conventions (MAVLink common.xml; PX4)
-------------------------------------
Frames
    World NED (north, east, down), body FRD (forward, right, down). LOCAL_POSITION_NED, ODOMETRY's pose and
    ODOMETRY's velocity (``child_frame_id = MAV_FRAME_LOCAL_NED``, as PX4 ≥ 1.14 sends EKF2's estimate) are in
    NED; angular rates (ATTITUDE, ATTITUDE_QUATERNION, ODOMETRY, SET_ATTITUDE_TARGET body rates) are body FRD
    ``(p, q, r)`` in rad/s.
Quaternions
    Hamilton, scalar first ``(w, x, y, z)``. ``q_ned_frd`` is the attitude of FRD relative to NED: it rotates the
    NED axes onto the body axes, i.e. ``v_ned = R(q) v_frd`` (the columns of ``R`` are the body axes in NED).
    SET_ATTITUDE_TARGET.q, ATTITUDE_QUATERNION.q1..q4 and ODOMETRY.q use it.
Euler angles (ATTITUDE)
    Z-Y-X: ``R = Rz(yaw) Ry(pitch) Rx(roll)``; roll > 0 right side down, pitch > 0 nose up, yaw > 0 clockwise
    seen from above (north towards east).
Thrust (SET_ATTITUDE_TARGET)
    Normalized 0..1 along ``-z_frd`` (up at level): ``thrust_axis_ned``.
The paper plant on the wire
    The paper's plant keeps position in north, east, **up** (``ned_to_paper`` / ``paper_to_ned``) and angles
    ``η = (ψ, θ, φ)`` whose thrust direction is eq. (5), ``(-sin θ, cos θ sin φ, cos θ cos φ)`` (north, east,
    up) at ψ = 0; that is the attitude ``R = Rz(ψ) Rx(φ) Ry(θ)`` (``rotation_from_paper_angles``), which the
    emulator publishes as ``q_ned_frd``, with body rates ``ω = T(η) η̇`` and generalized torques ``τ = Tᵀ τ_frd``.

All functions are pure and compiled (``offboard._jit.njit``) so that the plants' kernels can call them.
"""

from __future__ import annotations

import math

import numpy as np

from offboard._jit import njit
from offboard.mat3 import solve3

# ---------------------------------------------------------------------------------------------- vectors


@njit(cache=True)
def ned_to_paper(v_ned: np.ndarray) -> np.ndarray:
    """NED vector (3,) → the paper frame's (north, east, up) (3,)."""
    return np.array([v_ned[0], v_ned[1], -v_ned[2]])


@njit(cache=True)
def paper_to_ned(v_paper: np.ndarray) -> np.ndarray:
    """The paper frame's (north, east, up) vector (3,) → NED (3,)."""
    return np.array([v_paper[0], v_paper[1], -v_paper[2]])


def wrap_pi(angle_rad: float) -> float:
    """Angle (rad) wrapped into [-π, π)."""
    return (float(angle_rad) + math.pi) % (2.0 * math.pi) - math.pi


# ---------------------------------------------------------------------------------------------- quaternions


@njit(cache=True)
def rotation_from_quat(q_ned_frd: np.ndarray) -> np.ndarray:
    """``q_ned_frd`` ``(w, x, y, z)`` (normalized here) → ``R_ned_frd`` (3, 3), ``v_ned = R v_frd``."""
    n = math.sqrt(q_ned_frd[0] ** 2 + q_ned_frd[1] ** 2 + q_ned_frd[2] ** 2 + q_ned_frd[3] ** 2)
    w, x, y, z = q_ned_frd[0] / n, q_ned_frd[1] / n, q_ned_frd[2] / n, q_ned_frd[3] / n
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    return np.array(
        [
            [ww + xx - yy - zz, 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), ww - xx + yy - zz, 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), ww - xx - yy + zz],
        ]
    )


@njit(cache=True)
def quat_from_rotation(R_ned_frd: np.ndarray) -> np.ndarray:
    """``R_ned_frd`` (3, 3), orthonormal → unit ``q_ned_frd`` ``(w, x, y, z)`` with ``w >= 0``.

    The largest of ``4w², 4x², 4y², 4z²`` (from the trace and the diagonal) is taken first for accuracy; the
    other components follow from the off-diagonal sums and differences.
    """
    R = R_ned_frd
    t = np.array([1.0 + R[0, 0] + R[1, 1] + R[2, 2], 1.0 + R[0, 0] - R[1, 1] - R[2, 2],
                  1.0 - R[0, 0] + R[1, 1] - R[2, 2], 1.0 - R[0, 0] - R[1, 1] + R[2, 2]])
    k = int(np.argmax(t))
    s = 2.0 * math.sqrt(max(t[k], 0.0))  # 4 times the largest component
    wx, wy, wz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]  # 4w·(x, y, z)
    xy, xz, yz = R[0, 1] + R[1, 0], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1]  # 4xy, 4xz, 4yz
    if k == 0:
        q = np.array([0.25 * s, wx / s, wy / s, wz / s])
    elif k == 1:
        q = np.array([wx / s, 0.25 * s, xy / s, xz / s])
    elif k == 2:
        q = np.array([wy / s, xy / s, 0.25 * s, yz / s])
    else:
        q = np.array([wz / s, xz / s, yz / s, 0.25 * s])
    if q[0] < 0.0:
        q = -q
    return q / math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)


@njit(cache=True)
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of ``(w, x, y, z)`` quaternions: ``R(a ⊗ b) = R(a) R(b)``."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + bw * ax + ay * bz - az * by,
            aw * by + bw * ay + az * bx - ax * bz,
            aw * bz + bw * az + ax * by - ay * bx,
        ]
    )


@njit(cache=True)
def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """``(w, -x, -y, -z)``: the inverse of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


@njit(cache=True)
def thrust_axis_ned(q_ned_frd: np.ndarray) -> np.ndarray:
    """Unit direction of a positive thrust (``-z_frd``) in NED for attitude ``q_ned_frd``."""
    return -rotation_from_quat(q_ned_frd)[:, 2]


# ---------------------------------------------------------------------------------------------- Euler (ATTITUDE)


@njit(cache=True)
def quat_from_euler_zyx(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """ATTITUDE's Euler angles (Z-Y-X) → ``q_ned_frd = q_z(yaw) ⊗ q_y(pitch) ⊗ q_x(roll)`` with ``w >= 0``."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    q = np.array([
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ])
    if q[0] < 0.0:
        q = -q
    return q


@njit(cache=True)
def euler_zyx_from_quat(q_ned_frd: np.ndarray) -> np.ndarray:
    """``q_ned_frd`` (normalized here) → ATTITUDE's ``(roll, pitch, yaw)`` rad (Z-Y-X; pitch in [-π/2, π/2])."""
    n = math.sqrt(q_ned_frd[0] ** 2 + q_ned_frd[1] ** 2 + q_ned_frd[2] ** 2 + q_ned_frd[3] ** 2)
    w, x, y, z = q_ned_frd[0] / n, q_ned_frd[1] / n, q_ned_frd[2] / n, q_ned_frd[3] / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(1.0, max(-1.0, 2.0 * (w * y - x * z))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


@njit(cache=True)
def yaw_from_quat(q_ned_frd: np.ndarray) -> float:
    """Heading (rad, Z-Y-X yaw, clockwise from north) of ``q_ned_frd``."""
    return euler_zyx_from_quat(q_ned_frd)[2]


# ---------------------------------------------------------------------------------------------- the paper plant


@njit(cache=True)
def rotation_from_paper_angles(eta: np.ndarray) -> np.ndarray:
    """The paper plant's ``η = (ψ, θ, φ)`` rad → ``R_ned_frd = Rz(ψ) Rx(φ) Ry(θ)`` (3, 3).

    At ψ = 0 its thrust ``-R e3``, written in (north, east, up), is eq. (5)'s ``(-sin θ, cos θ sin φ, cos θ cos φ)``.
    """
    cs, ss = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    cf, sf = math.cos(eta[2]), math.sin(eta[2])
    # Rx(φ) Ry(θ) (columns: body x, y, z at ψ = 0), then the heading
    a = np.array([[ct, 0.0, st], [sf * st, cf, -sf * ct], [-cf * st, sf, cf * ct]])
    out = np.empty((3, 3))
    for j in range(3):
        out[0, j] = cs * a[0, j] - ss * a[1, j]
        out[1, j] = ss * a[0, j] + cs * a[1, j]
        out[2, j] = a[2, j]
    return out


@njit(cache=True)
def quat_from_paper_angles(eta: np.ndarray) -> np.ndarray:
    """The paper plant's ``η = (ψ, θ, φ)`` rad → ``q_ned_frd`` (``w >= 0``)."""
    return quat_from_rotation(rotation_from_paper_angles(eta))


@njit(cache=True)
def paper_rate_matrix(eta: np.ndarray) -> np.ndarray:
    """``T(η)`` (3, 3) with ``ω_frd = T(η) η̇``, η̇ = (ψ̇, θ̇, φ̇) rad/s, for ``R = Rz(ψ) Rx(φ) Ry(θ)``.

    ``ω_frd = Ry(θ)ᵀ Rx(φ)ᵀ e3 ψ̇ + Ry(θ)ᵀ e1 φ̇ + e2 θ̇``; singular at cos φ = 0.
    """
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    cf, sf = math.cos(eta[2]), math.sin(eta[2])
    return np.array([[-st * cf, 0.0, ct], [sf, 1.0, 0.0], [ct * cf, 0.0, st]])


@njit(cache=True)
def body_rates_from_paper_rates(eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """The paper plant's ``(ψ̇, θ̇, φ̇)`` rad/s at ``η`` → body rates ``ω_frd = (p, q, r)`` rad/s."""
    T = paper_rate_matrix(eta)
    return np.array([T[0, 0] * eta_dot[0] + T[0, 2] * eta_dot[2], T[1, 0] * eta_dot[0] + eta_dot[1],
                     T[2, 0] * eta_dot[0] + T[2, 2] * eta_dot[2]])


@njit(cache=True)
def generalized_from_body_torque(eta: np.ndarray, tau_frd_nm: np.ndarray) -> np.ndarray:
    """Body torque on FRD axes (N·m) → generalized torque on ``η`` (N·m): ``τ = Tᵀ τ_frd`` (same power)."""
    T = paper_rate_matrix(eta)
    return np.array([T[0, 0] * tau_frd_nm[0] + T[1, 0] * tau_frd_nm[1] + T[2, 0] * tau_frd_nm[2],
                     tau_frd_nm[1], T[0, 2] * tau_frd_nm[0] + T[2, 2] * tau_frd_nm[2]])


@njit(cache=True)
def body_torque_from_generalized(eta: np.ndarray, tau_generalized_nm: np.ndarray) -> np.ndarray:
    """Generalized torque on ``η`` (N·m) → body torque on FRD axes (N·m): ``τ_frd = T⁻ᵀ τ``."""
    return solve3(paper_rate_matrix(eta).T.copy(), tau_generalized_nm)
