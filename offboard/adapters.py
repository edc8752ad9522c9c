"""State in, command out: the law's ``VehicleState`` and ``Command`` in the frames simulators and autopilots use.

Two conventions, both right-handed (see ``offboard.frames``):

NED / FRD
    PX4, MAVLink ODOMETRY and ATTITUDE_QUATERNION: position and velocity in (north, east, down) m and m/s,
    attitude ``q_ned_frd`` (w, x, y, z) of the body (forward, right, down) relative to NED, body rates
    (p, q, r) rad/s about the FRD axes.
ENU / FLU
    ROS REP 103 and most Python simulators: position and velocity in (east, north, up), attitude ``q_enu_flu``
    of the body (forward, left, up) relative to ENU, body rates about the FLU axes.

The law works in the paper frame: position and velocity in (north, east, up), a **left-handed** frame, angles
η = (ψ, θ, φ) in the Z-X-Y reading of ``offboard.frames`` (``R_ned_frd = Rz(ψ) Rx(φ) Ry(θ)``) and angle rates η̇
(not body rates). ``state_from_ned_frd`` and ``state_from_enu_flu`` build that state; the ``*_setpoint_*``
functions take the law's ``Command`` back to a thrust (N, along the body's thrust axis: −z of FRD, +z of FLU)
with either body torques (N·m) or an attitude quaternion and feed-forward body rates (rad/s).

Every function is pure (numpy in, numpy out). The angles are singular at |φ| = 90° (cos φ = 0): a state there is
refused with a ``ValueError``, as are non-finite values and quaternions far from unit norm.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from offboard._jit import njit
from offboard.control.types import Command, VehicleState
from offboard.frames import (
    body_rates_from_paper_rates,
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    ned_to_paper,
    paper_angles_from_quat,
    paper_rates_from_body_rates,
    paper_to_ned,
    q_enu_flu_from_q_ned_frd,
    q_ned_frd_from_q_enu_flu,
    quat_from_paper_angles,
    rotation_from_quat,
)
from offboard.mat3 import mv

MIN_COS_PHI = 1e-3  # |cos φ| at or below this is the Z-X-Y singularity: η̇ is undefined there
_MAX_QUAT_NORM_ERROR = 0.5


class NedFrdState(NamedTuple):
    """A vehicle state as PX4 gives it (MAVLink ODOMETRY with a local NED pose and an FRD twist).

    Attributes
    ----------
    position_ned_m : ndarray (3,)
        (north, east, down), m.
    velocity_ned_m_s : ndarray (3,)
        (north, east, down), m/s.
    q_ned_frd : ndarray (4,)
        Attitude (w, x, y, z) of FRD relative to NED: ``v_ned = R(q) v_frd``.
    omega_frd_rad_s : ndarray (3,)
        Body rates (p, q, r) about forward, right, down, rad/s.
    """

    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    q_ned_frd: np.ndarray
    omega_frd_rad_s: np.ndarray


class EnuFluState(NamedTuple):
    """A vehicle state in ROS REP 103's frames.

    Attributes
    ----------
    position_enu_m : ndarray (3,)
        (east, north, up), m.
    velocity_enu_m_s : ndarray (3,)
        (east, north, up), m/s.
    q_enu_flu : ndarray (4,)
        Attitude (w, x, y, z) of FLU relative to ENU: ``v_enu = R(q) v_flu``.
    omega_flu_rad_s : ndarray (3,)
        Body rates about forward, left, up, rad/s.
    """

    position_enu_m: np.ndarray
    velocity_enu_m_s: np.ndarray
    q_enu_flu: np.ndarray
    omega_flu_rad_s: np.ndarray


class TorqueSetpoint(NamedTuple):
    """Thrust and body torques, for a simulator (or a mixer) that takes forces.

    Attributes
    ----------
    thrust_n : float
        Total thrust along the body's thrust axis (−z of FRD, +z of FLU), N, ≥ 0.
    torque_nm : ndarray (3,)
        Body torque about the body axes of the adapter's convention (FRD or FLU), N·m.
    """

    thrust_n: float
    torque_nm: np.ndarray


class AttitudeSetpoint(NamedTuple):
    """Thrust, attitude and feed-forward body rates, for a vehicle with its own attitude loop.

    Attributes
    ----------
    thrust_n : float
        Total thrust along the body's thrust axis, N (scale it by the vehicle's hover thrust for a 0..1 command).
    q : ndarray (4,)
        Desired attitude (w, x, y, z): ``q_ned_frd`` or ``q_enu_flu`` after the adapter's convention.
    body_rates_rad_s : ndarray (3,)
        Desired body rates at the desired attitude (FRD or FLU axes), rad/s: a feed-forward for rate loops.
    """

    thrust_n: float
    q: np.ndarray
    body_rates_rad_s: np.ndarray


@njit(cache=True)
def paper_state_from_ned_frd(raw: np.ndarray, velocity_in_body: bool) -> np.ndarray:
    """NED/FRD state → paper-frame state in one compiled call (also the service's telemetry conversion).

    Parameters
    ----------
    raw : ndarray (13,)
        Position NED (m), velocity (m/s; NED, or FRD when ``velocity_in_body``), ``q_ned_frd`` (4), body rates
        FRD (rad/s).
    velocity_in_body : bool
        The velocity is on the body axes (MAVLink ODOMETRY with a body ``child_frame_id``).

    Returns
    -------
    ndarray (17,)
        ``valid`` (1.0 or 0.0), position (m), velocity (m/s) in the paper frame, η (rad), η̇ (rad/s), then the
        normalized ``q_ned_frd`` (4). Non-finite input, a quaternion norm outside (0.5, 1.5), or an attitude at the
        Z-X-Y singularity (|cos φ| ≤ ``MIN_COS_PHI``) give ``valid = 0`` and NaN elsewhere.
    """
    out = np.full(17, np.nan)
    out[0] = 0.0
    for i in range(13):
        if not math.isfinite(raw[i]):
            return out
    qn = math.sqrt(raw[6] ** 2 + raw[7] ** 2 + raw[8] ** 2 + raw[9] ** 2)
    if not 1.0 - _MAX_QUAT_NORM_ERROR < qn < 1.0 + _MAX_QUAT_NORM_ERROR:
        return out
    q = raw[6:10] / qn
    eta = paper_angles_from_quat(q)
    if abs(math.cos(eta[2])) <= MIN_COS_PHI:
        return out
    v = raw[3:6].copy()
    if velocity_in_body:
        v = mv(rotation_from_quat(q), v)
    out[0] = 1.0
    out[1:4] = ned_to_paper(raw[0:3].copy())
    out[4:7] = ned_to_paper(v)
    out[7:10] = eta
    out[10:13] = paper_rates_from_body_rates(eta, raw[10:13].copy())
    out[13:17] = q
    return out


def _vector(name: str, value: object, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have {size} elements, got {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _ned_frd_to_state(position_ned_m: np.ndarray, velocity_ned_m_s: np.ndarray, q_ned_frd: np.ndarray,
                      omega_frd_rad_s: np.ndarray, q_name: str) -> VehicleState:
    qn = float(np.linalg.norm(q_ned_frd))
    if abs(qn - 1.0) >= _MAX_QUAT_NORM_ERROR:
        raise ValueError(f"{q_name} must be a unit quaternion (w, x, y, z), got norm {qn:.3g}")
    c = paper_state_from_ned_frd(np.concatenate([position_ned_m, velocity_ned_m_s, q_ned_frd, omega_frd_rad_s]),
                                 False)
    if c[0] != 1.0:
        raise ValueError(f"{q_name} is at the Z-X-Y singularity (roll of 90 degrees, |cos phi| <= {MIN_COS_PHI:g}):"
                         " the law's angle rates are undefined there")
    return VehicleState(c[1:4].copy(), c[4:7].copy(), c[7:10].copy(), c[10:13].copy())


def state_from_ned_frd(position_ned_m: np.ndarray, velocity_ned_m_s: np.ndarray, q_ned_frd: np.ndarray,
                       omega_frd_rad_s: np.ndarray) -> VehicleState:
    """The law's state from a NED/FRD state (PX4, MAVLink ODOMETRY).

    Parameters
    ----------
    position_ned_m : array (3,)
        (north, east, down), m.
    velocity_ned_m_s : array (3,)
        (north, east, down), m/s (rotate a body-frame velocity into NED first).
    q_ned_frd : array (4,)
        Attitude (w, x, y, z) of FRD relative to NED; normalized here.
    omega_frd_rad_s : array (3,)
        Body rates (p, q, r) about FRD, rad/s.

    Returns
    -------
    VehicleState
        Position and velocity in (north, east, up), η = (ψ, θ, φ) rad, η̇ rad/s.

    Raises
    ------
    ValueError
        A wrong shape, a non-finite value, a quaternion far from unit norm, or a roll at the Z-X-Y singularity.
    """
    return _ned_frd_to_state(_vector("position_ned_m", position_ned_m, 3),
                             _vector("velocity_ned_m_s", velocity_ned_m_s, 3),
                             _vector("q_ned_frd", q_ned_frd, 4),
                             _vector("omega_frd_rad_s", omega_frd_rad_s, 3), "q_ned_frd")


def state_from_enu_flu(position_enu_m: np.ndarray, velocity_enu_m_s: np.ndarray, q_enu_flu: np.ndarray,
                       omega_flu_rad_s: np.ndarray) -> VehicleState:
    """The law's state from an ENU/FLU state (ROS REP 103, z-up simulators).

    Parameters
    ----------
    position_enu_m : array (3,)
        (east, north, up), m.
    velocity_enu_m_s : array (3,)
        (east, north, up), m/s.
    q_enu_flu : array (4,)
        Attitude (w, x, y, z) of FLU relative to ENU; normalized here.
    omega_flu_rad_s : array (3,)
        Body rates about forward, left, up, rad/s.

    Returns
    -------
    VehicleState
        Position and velocity in (north, east, up), η = (ψ, θ, φ) rad, η̇ rad/s.

    Raises
    ------
    ValueError
        As ``state_from_ned_frd``.
    """
    q = _vector("q_enu_flu", q_enu_flu, 4)
    qn = float(np.linalg.norm(q))
    if abs(qn - 1.0) >= _MAX_QUAT_NORM_ERROR:
        raise ValueError(f"q_enu_flu must be a unit quaternion (w, x, y, z), got norm {qn:.3g}")
    return _ned_frd_to_state(enu_to_ned(_vector("position_enu_m", position_enu_m, 3)),
                             enu_to_ned(_vector("velocity_enu_m_s", velocity_enu_m_s, 3)),
                             q_ned_frd_from_q_enu_flu(q / qn),
                             flu_to_frd(_vector("omega_flu_rad_s", omega_flu_rad_s, 3)), "q_enu_flu")


def ned_frd_from_state(state: VehicleState) -> NedFrdState:
    """The NED/FRD form of the law's state (the inverse of ``state_from_ned_frd``).

    Parameters
    ----------
    state : VehicleState
        Paper frame: (north, east, up) m and m/s, η rad, η̇ rad/s.

    Returns
    -------
    NedFrdState
    """
    eta = np.asarray(state.eta_rad, dtype=float)
    return NedFrdState(paper_to_ned(np.asarray(state.position_m, dtype=float)),
                       paper_to_ned(np.asarray(state.velocity_m_s, dtype=float)),
                       quat_from_paper_angles(eta),
                       body_rates_from_paper_rates(eta, np.asarray(state.eta_rate_rad_s, dtype=float)))


def enu_flu_from_state(state: VehicleState) -> EnuFluState:
    """The ENU/FLU form of the law's state (the inverse of ``state_from_enu_flu``).

    Parameters
    ----------
    state : VehicleState
        Paper frame: (north, east, up) m and m/s, η rad, η̇ rad/s.

    Returns
    -------
    EnuFluState
    """
    ned = ned_frd_from_state(state)
    return EnuFluState(ned_to_enu(ned.position_ned_m), ned_to_enu(ned.velocity_ned_m_s),
                       q_enu_flu_from_q_ned_frd(ned.q_ned_frd), frd_to_flu(ned.omega_frd_rad_s))


def torque_setpoint_frd(cmd: Command) -> TorqueSetpoint:
    """Thrust (N, along −z of FRD) and body torque on the FRD axes (N·m) of a command.

    The torque is ``cmd.tau_body_frd_nm = T(η)^{-T} τ`` (the law's generalized torque on η mapped to the body by
    virtual work, at the measured attitude).
    """
    return TorqueSetpoint(float(cmd.thrust_n), np.array(cmd.tau_body_frd_nm, dtype=float))


def torque_setpoint_flu(cmd: Command) -> TorqueSetpoint:
    """Thrust (N, along +z of FLU) and body torque on the FLU axes (N·m) of a command."""
    return TorqueSetpoint(float(cmd.thrust_n), frd_to_flu(np.array(cmd.tau_body_frd_nm, dtype=float)))


def attitude_setpoint_ned_frd(cmd: Command) -> AttitudeSetpoint:
    """Thrust (N), ``q_ned_frd`` and FRD body rates (rad/s) of a command, as SET_ATTITUDE_TARGET carries them.

    The attitude puts the thrust axis along the desired force F̂_d at heading ψ_d; the rates are
    ``T(η_d) η̇_d``, the desired angle rates as body rates at the desired attitude.
    """
    return AttitudeSetpoint(float(cmd.thrust_n), np.array(cmd.q_ned_frd, dtype=float),
                            np.array(cmd.body_rates_desired_frd_rad_s, dtype=float))


def attitude_setpoint_enu_flu(cmd: Command) -> AttitudeSetpoint:
    """Thrust (N, along +z of FLU), ``q_enu_flu`` and FLU body rates (rad/s) of a command."""
    return AttitudeSetpoint(float(cmd.thrust_n), q_enu_flu_from_q_ned_frd(np.array(cmd.q_ned_frd, dtype=float)),
                            frd_to_flu(np.array(cmd.body_rates_desired_frd_rad_s, dtype=float)))


__all__ = [
    "AttitudeSetpoint",
    "EnuFluState",
    "NedFrdState",
    "TorqueSetpoint",
    "attitude_setpoint_enu_flu",
    "attitude_setpoint_ned_frd",
    "enu_flu_from_state",
    "ned_frd_from_state",
    "paper_state_from_ned_frd",
    "state_from_enu_flu",
    "state_from_ned_frd",
    "torque_setpoint_flu",
    "torque_setpoint_frd",
]
