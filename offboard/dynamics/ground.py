"""Landing-gear contact with a flat ground: the body rests, tilts and tips on its feet.

The gear is ``FEET`` contact points fixed in the body (FRD, m from the centre of mass), ``feet_frd_m`` (4, 3): a
quadrotor's four feet, below its centre of mass (positive z). The ground is the plane ``down = plane_down_m``
(NED). A foot below the plane pushes on the body with a spring-damper normal force and a Coulomb friction
force:

* normal (up): ``N = max(0, k δ + c δ̇)`` with ``δ`` the foot's depth below the plane and ``δ̇`` its downward
  speed (no adhesion: the ground only pushes);
* friction (horizontal): a foot that touches sticks to an anchor point on the ground through a tangential
  spring-damper (the normal stiffness and damping), whose force is limited to ``μ N`` (Coulomb): beyond it the foot
  slides, its anchor dragged along so that the force stays ``μ N`` against the slide. A push below ``μ N`` holds
  the vehicle where it stands (static friction, a sub-millimetre give), a larger one makes it slide. The anchors
  are the contact's state (``anchors``, (4, 2) north, east, m; NaN: not touching), moved after each integration
  step (:func:`update_anchors`) and held through it.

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
# Packed layout: 4 feet x (x, y, z), then plane_down_m, stiffness, damping, friction coefficient.
_P_PLANE, _P_K, _P_C, _P_MU = 3 * FEET, 3 * FEET + 1, 3 * FEET + 2, 3 * FEET + 3
PACKED_SIZE = 3 * FEET + 4


class GearParams(NamedTuple):
    """The landing gear and the ground (SI units).

    Attributes
    ----------
    feet_frd_m : ndarray (4, 3)
        Foot positions in the body, FRD, m from the centre of mass (z > 0: below it).
    plane_down_m : float
        The ground plane's down coordinate (NED), m.
    stiffness_n_m : float
        Stiffness of one foot, N/m (normal, and tangential while it sticks).
    damping_n_s_m : float
        Damping of one foot, N·s/m (the same both ways).
    friction : float
        Coulomb friction coefficient μ between a foot and the ground.
    """

    feet_frd_m: np.ndarray
    plane_down_m: float
    stiffness_n_m: float
    damping_n_s_m: float
    friction: float


def gear_params(mass_kg: float, gravity_m_s2: float, half_span_m: float, height_m: float, *,
                damping_ratio: float = 0.7, friction: float = 0.6,
                static_compression_m: float = STATIC_COMPRESSION_M) -> GearParams:
    """Four feet at ``(±half_span_m, ±half_span_m, height_m)`` (FRD) below a body of ``mass_kg``, on the plane
    ``down = height_m - static_compression_m``: a level vehicle at rest with its centre of mass at ``down = 0`` is
    in equilibrium there, its weight on the four feet compressed by ``static_compression_m``.

    The damping gives the vertical bounce on the feet the ``damping_ratio`` asked for.
    """
    if not (half_span_m > 0.0 and height_m > static_compression_m and mass_kg > 0.0 and gravity_m_s2 > 0.0):
        raise ValueError("the gear needs a positive half span, mass and gravity, and a height above its compression")
    if not (static_compression_m > 0.0 and damping_ratio >= 0.0 and friction >= 0.0):
        raise ValueError("the gear needs a positive compression, and non-negative damping and friction")
    k_total = mass_kg * gravity_m_s2 / static_compression_m
    c_total = 2.0 * damping_ratio * math.sqrt(k_total * mass_kg)
    feet = np.array([[s_x * half_span_m, s_y * half_span_m, height_m] for s_x in (1.0, -1.0) for s_y in (1.0, -1.0)])
    return GearParams(feet, float(height_m - static_compression_m), k_total / FEET, c_total / FEET, float(friction))


def pack_gear(g: GearParams) -> np.ndarray:
    """The parameters in one float array (:data:`PACKED_SIZE`), the compiled step's argument."""
    return np.concatenate((np.asarray(g.feet_frd_m, float).reshape(-1),
                           [g.plane_down_m, g.stiffness_n_m, g.damping_n_s_m, g.friction]))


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
def _foot(x: np.ndarray, R: np.ndarray, gear: np.ndarray, i: int) -> tuple[float, float, float, float, float, float]:
    """Foot ``i``'s world position (north, east, depth below the plane) and velocity (NED), m and m/s."""
    b0, b1, b2 = gear[3 * i], gear[3 * i + 1], gear[3 * i + 2]
    n = x[0] + R[0, 0] * b0 + R[0, 1] * b1 + R[0, 2] * b2
    e = x[1] + R[1, 0] * b0 + R[1, 1] * b1 + R[1, 2] * b2
    depth = x[2] + R[2, 0] * b0 + R[2, 1] * b1 + R[2, 2] * b2 - gear[_P_PLANE]
    w0, w1, w2 = x[10], x[11], x[12]
    c0 = w1 * b2 - w2 * b1  # ω × b, then R (ω × b) + v
    c1 = w2 * b0 - w0 * b2
    c2 = w0 * b1 - w1 * b0
    u0 = x[3] + R[0, 0] * c0 + R[0, 1] * c1 + R[0, 2] * c2
    u1 = x[4] + R[1, 0] * c0 + R[1, 1] * c1 + R[1, 2] * c2
    u2 = x[5] + R[2, 0] * c0 + R[2, 1] * c1 + R[2, 2] * c2
    return n, e, depth, u0, u1, u2


@njit(cache=True)
def _foot_forces(x: np.ndarray, R: np.ndarray, gear: np.ndarray, anchors: np.ndarray,
                 i: int) -> tuple[float, float, float, float, float]:
    """Foot ``i``'s normal force (N, up; 0 off the ground), its friction force (north, east, N) and where its
    anchor would be for that force (north, east, m)."""
    n, e, depth, u0, u1, u2 = _foot(x, R, gear, i)
    k, c, mu = gear[_P_K], gear[_P_C], gear[_P_MU]
    normal = k * depth + c * u2 if depth > 0.0 else 0.0
    if normal <= 0.0:
        return 0.0, 0.0, 0.0, n, e
    a0, a1 = anchors[i, 0], anchors[i, 1]
    if not (math.isfinite(a0) and math.isfinite(a1)):  # touching down now: stuck where it touched
        a0, a1 = n, e
    f0 = -k * (n - a0) - c * u0
    f1 = -k * (e - a1) - c * u1
    limit = mu * normal
    size = math.sqrt(f0 * f0 + f1 * f1)
    if size > limit:  # sliding: Coulomb's force against the spring's pull; the anchor where that force is the pull
        scale = limit / size
        f0, f1 = f0 * scale, f1 * scale
        a0, a1 = n + f0 / k, e + f1 / k
    return normal, f0, f1, a0, a1


@njit(cache=True)
def contact_wrench(x: np.ndarray, gear: np.ndarray, anchors: np.ndarray, force_ned: np.ndarray,
                   torque_frd: np.ndarray) -> int:
    """The ground's force (NED, N) and its moment about the centre of mass (FRD, N·m) on the rigid body in state
    ``x`` with the feet's friction ``anchors``, written into ``force_ned`` and ``torque_frd``; returns how many feet
    touch the ground (0: both zero)."""
    force_ned[:] = 0.0
    torque_frd[:] = 0.0
    R = rotation_from_quat(x[6:10])
    touching = 0
    for i in range(FEET):
        normal, f0, f1, _, _ = _foot_forces(x, R, gear, anchors, i)
        if normal <= 0.0:
            continue
        touching += 1
        f2 = -normal  # NED: the normal force points up
        force_ned[0] += f0
        force_ned[1] += f1
        force_ned[2] += f2
        # its moment about the centre of mass, in the body: b × (Rᵀ f)
        b0, b1, b2 = gear[3 * i], gear[3 * i + 1], gear[3 * i + 2]
        g0 = R[0, 0] * f0 + R[1, 0] * f1 + R[2, 0] * f2
        g1 = R[0, 1] * f0 + R[1, 1] * f1 + R[2, 1] * f2
        g2 = R[0, 2] * f0 + R[1, 2] * f1 + R[2, 2] * f2
        torque_frd[0] += b1 * g2 - b2 * g1
        torque_frd[1] += b2 * g0 - b0 * g2
        torque_frd[2] += b0 * g1 - b1 * g0
    return touching


@njit(cache=True)
def update_anchors(x: np.ndarray, gear: np.ndarray, anchors: np.ndarray) -> None:
    """After an integration step: each touching foot's anchor where its friction now puts it (dragged along by a
    slide), NaN for a foot off the ground."""
    R = rotation_from_quat(x[6:10])
    for i in range(FEET):
        normal, _, _, a0, a1 = _foot_forces(x, R, gear, anchors, i)
        if normal > 0.0:
            anchors[i, 0], anchors[i, 1] = a0, a1
        else:
            anchors[i, 0], anchors[i, 1] = math.nan, math.nan


def free_anchors() -> np.ndarray:
    """Anchors of four feet off the ground (NaN)."""
    return np.full((FEET, 2), np.nan)


@njit(cache=True)
def derivative_on_gear(x: np.ndarray, thrust_cmd_n: float, torque_cmd_nm: np.ndarray, wind_ned_m_s: np.ndarray,
                       p: rigid_body.RigidBodyParams, gear: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """``rigid_body.derivative`` with the ground's wrench on the body (the same when no foot touches)."""
    xd = rigid_body.derivative(x, thrust_cmd_n, torque_cmd_nm, wind_ned_m_s, p)
    force = np.empty(3)
    torque = np.empty(3)
    if contact_wrench(x, gear, anchors, force, torque) == 0:
        return xd
    m = p.mass_kg
    xd[3] += force[0] / m
    xd[4] += force[1] / m
    xd[5] += force[2] / m
    xd[10:13] += solve3(p.inertia_kg_m2, torque)
    return xd


@njit(cache=True)
def rk4_step_on_gear(x: np.ndarray, h_s: float, thrust_cmd_n: float, torque_cmd_nm: np.ndarray,
                     wind_ned_m_s: np.ndarray, p: rigid_body.RigidBodyParams, gear: np.ndarray,
                     anchors: np.ndarray) -> np.ndarray:
    """``rigid_body.rk4_step_held_input`` on :func:`derivative_on_gear`: one RK4 step with the ground's wrench (the
    anchors held), then the anchors moved (:func:`update_anchors`)."""
    k = np.empty((RK4_STAGES, x.size))
    for s in range(RK4_STAGES):
        k[s] = derivative_on_gear(rk4_stage_state(x, h_s, k[s - 1], s), thrust_cmd_n, torque_cmd_nm, wind_ned_m_s,
                                  p, gear, anchors)
    out = rigid_body.normalize_state(rk4_combine(x, h_s, k[0], k[1], k[2], k[3]), thrust_cmd_n, torque_cmd_nm, p)
    update_anchors(out, gear, anchors)
    return out
