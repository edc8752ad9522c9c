"""Every frame and attitude conversion of the project, in one module.

Frames
------
paper
    The paper's world frame: ``zeta = (x, y, z)`` = (north, east, **up**) in metres, gravity along ``-z``.
    Angles ``eta = (psi, theta, phi)`` (yaw, pitch, roll) in radians, in this order (the paper's order).
NED / FRD
    PX4's world frame (north, east, down) and body frame (forward, right, down).
ENU / FLU
    ROS REP 103's world frame (east, north, up) and body frame (forward, left, up), used by most Python
    simulators (z up). ``q_enu_flu`` is the attitude of FLU relative to ENU (``v_enu = R(q) v_flu``).

Handedness: NED, FRD, ENU and FLU are right-handed; the paper frame (north, east, up) is **left-handed**
(north × east = down, not up). Its position and velocity are NED's with the third axis negated, or ENU's with
the first two swapped; both maps are reflections (determinant −1), so a cross product does not carry over: never
build a rotation matrix in paper coordinates, go through NED/FRD (``rotation_from_paper_angles`` is ``R_ned_frd``).

Attitude convention
-------------------
Eq. (5) of the paper, ``F_d = u (-sin θ, cos θ sin φ, cos θ cos φ)``, is exactly the thrust ``-u R e3`` of a body
with ``R = Rx(φ) Ry(θ)`` (FRD → NED), written in the paper frame (see ``shared/notes/frames.md``). The project
therefore reads the paper's angles as the Z-X-Y sequence::

    R_ned_frd(ψ, θ, φ) = Rz(ψ) · Rx(φ) · Ry(θ)

so that in the yaw-rotated frame eq. (5) holds exactly for every yaw. It is *not* PX4's Z-Y-X Euler sequence
(``Rz(ψ) Ry(θ) Rx(φ)``); the two agree to first order only. Helpers for PX4's sequence are here too
(``euler_zyx_*``), for telemetry and logs.

Quaternions are Hamilton, scalar first ``(w, x, y, z)``, and ``q_ned_frd`` is the attitude of FRD relative to NED,
i.e. ``v_ned = R(q) v_frd``, as in MAVLink's ATTITUDE_QUATERNION and SET_ATTITUDE_TARGET.

All functions are pure and work on numpy arrays; none allocates more than its result.
"""

from __future__ import annotations

import math

import numpy as np

from offboard._jit import njit
from offboard.mat3 import cross, mm, mtv, mv, solve3

# ---------------------------------------------------------------------------------------------- positions


@njit(cache=True)
def paper_to_ned(v_paper: np.ndarray) -> np.ndarray:
    """North-east-up vector(s) (..., 3) → NED (..., 3). The map is its own inverse."""
    out = v_paper.copy()
    out[..., 2] = -out[..., 2]
    return out


@njit(cache=True)
def ned_to_paper(v_ned: np.ndarray) -> np.ndarray:
    """NED vector(s) (..., 3) → north-east-up (..., 3)."""
    out = v_ned.copy()
    out[..., 2] = -out[..., 2]
    return out


@njit(cache=True)
def enu_to_ned(v_enu: np.ndarray) -> np.ndarray:
    """ENU vector(s) (..., 3) → NED (..., 3): ``(e, n, u) → (n, e, −u)``. The map is its own inverse."""
    out = np.empty_like(v_enu)
    out[..., 0] = v_enu[..., 1]
    out[..., 1] = v_enu[..., 0]
    out[..., 2] = -v_enu[..., 2]
    return out


@njit(cache=True)
def ned_to_enu(v_ned: np.ndarray) -> np.ndarray:
    """NED vector(s) (..., 3) → ENU (..., 3): ``(n, e, d) → (e, n, −d)``."""
    out = np.empty_like(v_ned)
    out[..., 0] = v_ned[..., 1]
    out[..., 1] = v_ned[..., 0]
    out[..., 2] = -v_ned[..., 2]
    return out


@njit(cache=True)
def enu_to_paper(v_enu: np.ndarray) -> np.ndarray:
    """ENU vector(s) (..., 3) → the paper's north-east-up (..., 3): ``(e, n, u) → (n, e, u)``. Its own inverse."""
    out = np.empty_like(v_enu)
    out[..., 0] = v_enu[..., 1]
    out[..., 1] = v_enu[..., 0]
    out[..., 2] = v_enu[..., 2]
    return out


@njit(cache=True)
def paper_to_enu(v_paper: np.ndarray) -> np.ndarray:
    """North-east-up vector(s) (..., 3) → ENU (..., 3): ``(n, e, u) → (e, n, u)``."""
    out = np.empty_like(v_paper)
    out[..., 0] = v_paper[..., 1]
    out[..., 1] = v_paper[..., 0]
    out[..., 2] = v_paper[..., 2]
    return out


@njit(cache=True)
def flu_to_frd(v_flu: np.ndarray) -> np.ndarray:
    """Body FLU vector(s) (..., 3) → FRD (..., 3): ``(f, l, u) → (f, −l, −u)`` (a half turn about x). Its own
    inverse; rates and torques convert the same way."""
    out = v_flu.copy()
    out[..., 1] = -out[..., 1]
    out[..., 2] = -out[..., 2]
    return out


@njit(cache=True)
def frd_to_flu(v_frd: np.ndarray) -> np.ndarray:
    """Body FRD vector(s) (..., 3) → FLU (..., 3): ``(f, r, d) → (f, −r, −d)``."""
    out = v_frd.copy()
    out[..., 1] = -out[..., 1]
    out[..., 2] = -out[..., 2]
    return out


# ---------------------------------------------------------------------------------------------- rotations


@njit(cache=True)
def rot_x(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` rad about x, (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@njit(cache=True)
def rot_y(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` rad about y, (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@njit(cache=True)
def rot_z(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` rad about z, (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@njit(cache=True)
def rotation_from_paper_angles(eta: np.ndarray) -> np.ndarray:
    """Paper angles ``(ψ, θ, φ)`` rad → ``R_ned_frd = Rz(ψ) Rx(φ) Ry(θ)``, (3, 3)."""
    return mm(rot_z(eta[0]), mm(rot_x(eta[2]), rot_y(eta[1])))


@njit(cache=True)
def paper_angles_from_rotation(R_ned_frd: np.ndarray) -> np.ndarray:
    """``R_ned_frd`` (3, 3) → paper angles ``(ψ, θ, φ)`` rad, with φ in [-π/2, π/2] (singular at |φ| = π/2)."""
    s_phi = min(1.0, max(-1.0, R_ned_frd[2, 1]))
    phi = math.asin(s_phi)
    theta = math.atan2(-R_ned_frd[2, 0], R_ned_frd[2, 2])
    psi = math.atan2(-R_ned_frd[0, 1], R_ned_frd[1, 1])
    return np.array([psi, theta, phi])


@njit(cache=True)
def quat_from_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) → unit quaternion ``(w, x, y, z)`` with ``w >= 0`` (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    q = np.empty(4)
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    if q[0] < 0.0:
        q = -q
    return q / math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)


@njit(cache=True)
def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    """Quaternion ``(w, x, y, z)`` (normalized here) → rotation matrix (3, 3)."""
    n = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


@njit(cache=True)
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of two ``(w, x, y, z)`` quaternions."""
    return np.array(
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    )


@njit(cache=True)
def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion)."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


@njit(cache=True)
def quat_from_paper_angles(eta: np.ndarray) -> np.ndarray:
    """Paper angles ``(ψ, θ, φ)`` rad → ``q_ned_frd``."""
    return quat_from_rotation(rotation_from_paper_angles(eta))


@njit(cache=True)
def paper_angles_from_quat(q_ned_frd: np.ndarray) -> np.ndarray:
    """``q_ned_frd`` → paper angles ``(ψ, θ, φ)`` rad."""
    return paper_angles_from_rotation(rotation_from_quat(q_ned_frd))


@njit(cache=True)
def q_ned_frd_from_q_enu_flu(q_enu_flu: np.ndarray) -> np.ndarray:
    """Attitude of FLU in ENU ``(w, x, y, z)`` → attitude of FRD in NED (``w >= 0``).

    ``R_ned_frd = M · R_enu_flu · D`` with ``M`` the ENU → NED map (swap x and y, negate z) and
    ``D = diag(1, −1, −1)`` the FRD → FLU map. A vehicle level and pointing east has ``q_enu_flu = (1, 0, 0, 0)``
    and a NED yaw of +90°.
    """
    R = rotation_from_quat(q_enu_flu)
    out = np.empty((3, 3))
    for j in range(3):
        sign = 1.0 if j == 0 else -1.0
        out[0, j] = sign * R[1, j]
        out[1, j] = sign * R[0, j]
        out[2, j] = -sign * R[2, j]
    return quat_from_rotation(out)


@njit(cache=True)
def q_enu_flu_from_q_ned_frd(q_ned_frd: np.ndarray) -> np.ndarray:
    """Attitude of FRD in NED → attitude of FLU in ENU (``w >= 0``); the inverse of ``q_ned_frd_from_q_enu_flu``
    (the same formula: both maps are their own inverses)."""
    return q_ned_frd_from_q_enu_flu(q_ned_frd)


@njit(cache=True)
def quat_from_euler_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """PX4/MAVLink Euler angles (Z-Y-X: yaw, then pitch, then roll), rad → ``q_ned_frd``."""
    return quat_from_rotation(mm(rot_z(yaw), mm(rot_y(pitch), rot_x(roll))))


@njit(cache=True)
def euler_zyx_from_quat(q_ned_frd: np.ndarray) -> np.ndarray:
    """``q_ned_frd`` → PX4/MAVLink Euler ``(roll, pitch, yaw)`` rad (Z-Y-X)."""
    R = rotation_from_quat(q_ned_frd)
    pitch = math.asin(min(1.0, max(-1.0, -R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


# ---------------------------------------------------------------------------------------------- rates and torques


@njit(cache=True)
def paper_rate_matrix(eta: np.ndarray) -> np.ndarray:
    """Kinematic matrix ``T`` (3, 3) of the Z-X-Y convention: ``ω_frd = T(η) η̇``, η̇ = (ψ̇, θ̇, φ̇) in rad/s.

    Derived from ``R = Rz(ψ) Rx(φ) Ry(θ)``; singular at cos φ = 0. This is the *correct* map for the
    angles the project uses; the paper's printed ``T_η`` (which uses ψ where φ belongs) lives only in the
    paper plant (``offboard.dynamics.paper_plant``).
    """
    st, ct = math.sin(eta[1]), math.cos(eta[1])
    sf, cf = math.sin(eta[2]), math.cos(eta[2])
    return np.array([[-st * cf, 0.0, ct], [sf, 1.0, 0.0], [ct * cf, 0.0, st]])


@njit(cache=True)
def body_rates_from_paper_rates(eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """Angle rates ``(ψ̇, θ̇, φ̇)`` rad/s → body rates ``ω_frd = (p, q, r)`` rad/s."""
    return mv(paper_rate_matrix(eta), eta_dot)


@njit(cache=True)
def paper_rates_from_body_rates(eta: np.ndarray, omega_frd: np.ndarray) -> np.ndarray:
    """Body rates ``(p, q, r)`` rad/s → angle rates ``(ψ̇, θ̇, φ̇)`` rad/s."""
    return solve3(paper_rate_matrix(eta), omega_frd)


@njit(cache=True)
def body_torque_from_generalized(eta: np.ndarray, tau_generalized: np.ndarray) -> np.ndarray:
    """Generalized torque on η (N·m) → body torque on FRD axes (N·m): ``τ_frd = T^{-T} τ`` (virtual work)."""
    return solve3(paper_rate_matrix(eta).T.copy(), tau_generalized)


@njit(cache=True)
def generalized_from_body_torque(eta: np.ndarray, tau_frd: np.ndarray) -> np.ndarray:
    """Body torque on FRD axes (N·m) → generalized torque on η (N·m): ``τ = Tᵀ τ_frd``."""
    return mtv(paper_rate_matrix(eta), tau_frd)


# ---------------------------------------------------------------------------------------------- thrust direction


@njit(cache=True)
def attitude_from_thrust_direction(force_ned: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Attitude ``q_ned_frd`` whose thrust axis (``-z_frd``) points along ``force_ned``, heading ``yaw_rad``.

    Body z opposite the force, body x the heading direction ``(cos ψ, sin ψ, 0)`` projected onto the plane
    normal to body z (the construction of Lee, Leok and McClamroch's geometric controller). This is not PX4's
    ``ControlMath::bodyzToAttitude``, which keeps body y horizontal instead; the two headings differ by up to
    about 19° at 45° of tilt (the emulator flies PX4's, ``sim_bridge.control``). ``force_ned`` must be non-zero.
    """
    n = math.sqrt(force_ned[0] ** 2 + force_ned[1] ** 2 + force_ned[2] ** 2)
    z_b = -force_ned / n
    x_c = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    y_b = cross(z_b, x_c)
    ny = math.sqrt(y_b[0] ** 2 + y_b[1] ** 2 + y_b[2] ** 2)
    if ny < 1e-9:  # thrust horizontal along the heading: any y_b in the horizontal plane will do
        y_b = np.array([-math.sin(yaw_rad), math.cos(yaw_rad), 0.0])
    else:
        y_b = y_b / ny
    x_b = cross(y_b, z_b)
    R = np.empty((3, 3))
    R[:, 0] = x_b
    R[:, 1] = y_b
    R[:, 2] = z_b
    return quat_from_rotation(R)


@njit(cache=True)
def thrust_axis_ned(q_ned_frd: np.ndarray) -> np.ndarray:
    """Unit thrust direction in NED (``-z_frd`` expressed in NED) of attitude ``q_ned_frd``."""
    return -rotation_from_quat(q_ned_frd)[:, 2]


def wrap_pi(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap angle(s) in rad to [-π, π)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
