"""Landing-gear contact with a flat ground: the body rests, tilts and tips on its feet.

The gear is ``FEET`` contact points fixed in the body (FRD, m from the centre of mass), ``feet_frd_m`` (4, 3): a
quadrotor's four feet, below its centre of mass (positive z). The ground is the plane ``down = plane_down_m``
(NED). A foot below the plane pushes on the body with a spring-damper normal force and a Coulomb friction
force:

* normal (up): ``N = max(0, k δ + c δ̇)`` with ``δ`` the foot's depth below the plane and ``δ̇`` its downward
  speed (no adhesion: the ground only pushes);
* friction (horizontal, against the foot's horizontal velocity ``u``): ``−μ N u / sqrt(|u|² + u_s²)``, Coulomb
  friction regularized below the slip speed ``u_s``: a foot under a horizontal push smaller than ``μ N`` creeps
  at about ``u_s · push / (μ N)`` instead of sticking (a few mm/s for a steady push near the limit).

The wrench of every foot in contact is added to the rigid body's derivative (``offboard.dynamics.rigid_body``):
the force on the translation, its moment about the centre of mass on the rotation. A vehicle whose feet are off the
ground flies exactly the rigid body's derivative (nothing is added), so a flight in the air is unchanged to the
bit. Tilting the body lifts the feet on one side: it pivots on the others, and past the point where its centre of
mass is outside their line it falls over, as a real vehicle on its gear does.

:func:`gear_params` builds the parameters from a vehicle's mass and gear geometry, with a stiffness that gives a
static compression of a few millimetres and the damping ratio asked for; :func:`pack_gear` packs them into one
float array for the compiled step. Pure functions, compiled with Numba.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from offboard._jit import njit
from offboard.dynamics import rigid_body
from offboard.dynamics.rk4 import RK4_STAGES, rk4_combine, rk4_stage_state
from offboard.frames import rotation_from_quat
from offboard.mat3 import solve3

FEET = 4
STATIC_COMPRESSION_M = 0.003  # the default stiffness's compression under the vehicle's weight on level ground
SLIP_SPEED_M_S = 0.01  # friction regularization: below this horizontal foot speed friction grows linearly
# Packed layout: 4 feet x (x, y, z), then plane_down_m, stiffness, damping, friction coefficient, slip speed.
_P_PLANE, _P_K, _P_C, _P_MU, _P_SLIP = 3 * FEET, 3 * FEET + 1, 3 * FEET + 2, 3 * FEET + 3, 3 * FEET + 4
PACKED_SIZE = 3 * FEET + 5


class GearParams(NamedTuple):
    """The landing gear and the ground (SI units).

    Attributes
    ----------
    feet_frd_m : ndarray (4, 3)
        Foot positions in the body, FRD, m from the centre of mass (z > 0: below it).
    plane_down_m : float
        The ground plane's down coordinate (NED), m.
    stiffness_n_m : float
        Normal stiffness of one foot, N/m.
    damping_n_s_m : float
        Normal damping of one foot, N·s/m.
    friction : float
        Coulomb friction coefficient μ between a foot and the ground.
    slip_speed_m_s : float
        Foot speed below which friction is proportional to speed (regularization), m/s.
    """

    feet_frd_m: np.ndarray
    plane_down_m: float
    stiffness_n_m: float
    damping_n_s_m: float
    friction: float
    slip_speed_m_s: float


def gear_params(mass_kg: float, gravity_m_s2: float, half_span_m: float, height_m: float, *,
                damping_ratio: float = 0.7, friction: float = 0.6,
                static_compression_m: float = STATIC_COMPRESSION_M,
                slip_speed_m_s: float = SLIP_SPEED_M_S) -> GearParams:
    """Four feet at ``(±half_span_m, ±half_span_m, height_m)`` (FRD) below a body of ``mass_kg``, on the plane
    ``down = height_m - static_compression_m``: a level vehicle at rest with its centre of mass at ``down = 0`` is
    in equilibrium there, its weight on the four feet compressed by ``static_compression_m``.

    The damping gives the vertical bounce on the feet the ``damping_ratio`` asked for.
    """
    if not (half_span_m > 0.0 and height_m > static_compression_m and mass_kg > 0.0 and gravity_m_s2 > 0.0):
        raise ValueError("the gear needs a positive half span, mass and gravity, and a height above its compression")
    if not (static_compression_m > 0.0 and damping_ratio >= 0.0 and friction >= 0.0 and slip_speed_m_s > 0.0):
        raise ValueError("the gear needs a positive compression and slip speed, and non-negative damping and friction")
    k_total = mass_kg * gravity_m_s2 / static_compression_m
    c_total = 2.0 * damping_ratio * math.sqrt(k_total * mass_kg)
    feet = np.array([[s_x * half_span_m, s_y * half_span_m, height_m] for s_x in (1.0, -1.0) for s_y in (1.0, -1.0)])
    return GearParams(feet, float(height_m - static_compression_m), k_total / FEET, c_total / FEET, float(friction),
                      float(slip_speed_m_s))


def pack_gear(g: GearParams) -> np.ndarray:
    """The parameters in one float array (:data:`PACKED_SIZE`), the compiled step's argument."""
    return np.concatenate((np.asarray(g.feet_frd_m, float).reshape(-1),
                           [g.plane_down_m, g.stiffness_n_m, g.damping_n_s_m, g.friction, g.slip_speed_m_s]))


@njit(cache=True)
def deepest_foot_m(x: np.ndarray, gear: np.ndarray) -> float:
    """How far the lowest foot is below the ground plane, m (negative: every foot is above it) for the rigid
    body's state ``x`` and the packed gear ``gear``."""
    R = rotation_from_quat(x[6:10])
    deepest = -math.inf
    for i in range(FEET):
        b0, b1, b2 = gear[3 * i], gear[3 * i + 1], gear[3 * i + 2]
        depth = x[2] + R[2, 0] * b0 + R[2, 1] * b1 + R[2, 2] * b2 - gear[_P_PLANE]
        if depth > deepest:
            deepest = depth
    return deepest


@njit(cache=True)
def contact_wrench(x: np.ndarray, gear: np.ndarray, force_ned: np.ndarray, torque_frd: np.ndarray) -> int:
    """The ground's force (NED, N) and its moment about the centre of mass (FRD, N·m) on the rigid body in state
    ``x``, written into ``force_ned`` and ``torque_frd``; returns how many feet touch the ground (0: both zero)."""
    force_ned[:] = 0.0
    torque_frd[:] = 0.0
    R = rotation_from_quat(x[6:10])
    w0, w1, w2 = x[10], x[11], x[12]
    k, c, mu, slip = gear[_P_K], gear[_P_C], gear[_P_MU], gear[_P_SLIP]
    touching = 0
    for i in range(FEET):
        b0, b1, b2 = gear[3 * i], gear[3 * i + 1], gear[3 * i + 2]
        depth = x[2] + R[2, 0] * b0 + R[2, 1] * b1 + R[2, 2] * b2 - gear[_P_PLANE]
        if depth <= 0.0:
            continue
        # the foot's velocity: v + R (ω × b)
        c0 = w1 * b2 - w2 * b1
        c1 = w2 * b0 - w0 * b2
        c2 = w0 * b1 - w1 * b0
        u0 = x[3] + R[0, 0] * c0 + R[0, 1] * c1 + R[0, 2] * c2
        u1 = x[4] + R[1, 0] * c0 + R[1, 1] * c1 + R[1, 2] * c2
        u2 = x[5] + R[2, 0] * c0 + R[2, 1] * c1 + R[2, 2] * c2
        normal = k * depth + c * u2
        if normal <= 0.0:
            continue
        touching += 1
        scale = -mu * normal / math.sqrt(u0 * u0 + u1 * u1 + slip * slip)
        f0, f1, f2 = scale * u0, scale * u1, -normal  # NED: the normal force points up
        force_ned[0] += f0
        force_ned[1] += f1
        force_ned[2] += f2
        # its moment about the centre of mass, in the body: b × (Rᵀ f)
        g0 = R[0, 0] * f0 + R[1, 0] * f1 + R[2, 0] * f2
        g1 = R[0, 1] * f0 + R[1, 1] * f1 + R[2, 1] * f2
        g2 = R[0, 2] * f0 + R[1, 2] * f1 + R[2, 2] * f2
        torque_frd[0] += b1 * g2 - b2 * g1
        torque_frd[1] += b2 * g0 - b0 * g2
        torque_frd[2] += b0 * g1 - b1 * g0
    return touching


@njit(cache=True)
def derivative_on_gear(x: np.ndarray, thrust_cmd_n: float, torque_cmd_nm: np.ndarray, wind_ned_m_s: np.ndarray,
                       p: rigid_body.RigidBodyParams, gear: np.ndarray) -> np.ndarray:
    """``rigid_body.derivative`` with the ground's wrench on the body (the same when no foot touches)."""
    xd = rigid_body.derivative(x, thrust_cmd_n, torque_cmd_nm, wind_ned_m_s, p)
    force = np.empty(3)
    torque = np.empty(3)
    if contact_wrench(x, gear, force, torque) == 0:
        return xd
    m = p.mass_kg
    xd[3] += force[0] / m
    xd[4] += force[1] / m
    xd[5] += force[2] / m
    xd[10:13] += solve3(p.inertia_kg_m2, torque)
    return xd


@njit(cache=True)
def rk4_step_on_gear(x: np.ndarray, h_s: float, thrust_cmd_n: float, torque_cmd_nm: np.ndarray,
                     wind_ned_m_s: np.ndarray, p: rigid_body.RigidBodyParams, gear: np.ndarray) -> np.ndarray:
    """``rigid_body.rk4_step_held_input`` on :func:`derivative_on_gear`: one RK4 step with the ground's wrench."""
    k = np.empty((RK4_STAGES, x.size))
    for s in range(RK4_STAGES):
        k[s] = derivative_on_gear(rk4_stage_state(x, h_s, k[s - 1], s), thrust_cmd_n, torque_cmd_nm, wind_ned_m_s,
                                  p, gear)
    return rigid_body.normalize_state(rk4_combine(x, h_s, k[0], k[1], k[2], k[3]), thrust_cmd_n, torque_cmd_nm, p)
