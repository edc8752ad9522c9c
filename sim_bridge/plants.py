"""The emulator's plants: the paper's Lagrangian model and the 6-DoF rigid body, behind one small interface.

Both integrate with the project's ``rk4_step`` at a fixed step, take the same input (collective thrust
in N along ``-z_frd`` and a body torque in N·m on FRD axes, both clipped to the vehicle's limits) and
report their true state in NED/FRD (:class:`TrueState`). Everything here is pure: no clocks, no sockets;
randomness comes from seeded ``numpy.random.Generator`` objects owned by the plant.

Ground: with ``ground_contact`` the rigid body stands on its landing gear (``offboard.dynamics.ground``: four
feet with spring-damper contact and Coulomb friction on the plane below the start position), so that it rests,
tilts, slides and tips over as a vehicle on its gear does; :meth:`RigidBodyPlant.tilt_on_ground_rad` tells how
far it leans while it touches the ground (the vehicle calls a tilt past ``plant.ground.crash_tilt_deg`` a crash).
The paper's plant has no geometry: its ground is the plane ``up = 0``, where a body that reaches it stops
(velocities and rates zeroed, roll and pitch levelled, yaw kept).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from offboard._jit import njit
from offboard.dynamics import ground, paper_plant, rigid_body
from offboard.dynamics.rk4 import RK4_STAGES, rk4_combine, rk4_stage_state
from sim_bridge import wire

DEFAULT_GEAR_HALF_SPAN_M = 0.15  # the x500-like default: feet 0.3 m apart, 0.1 m below the centre of mass
DEFAULT_GEAR_HEIGHT_M = 0.10
NEAR_GROUND_M = 0.01  # a foot this close to the ground (plus a step's fall) is stepped with the contact's derivative
ON_GROUND_M = 1e-4  # a foot at most this far above the ground touches it (on_ground)

# Each plant step is one compiled call (clip, RK4 over ``offboard.dynamics.rk4``'s stages in their order,
# ground, the derivative at the new state): calling the compiled derivative from Python four times costs
# ~4 µs of argument dispatch per call (the parameter NamedTuple) on top of the arithmetic.


@njit(cache=True)
def _clip_torque(torque_frd_nm: np.ndarray, max_torque_nm: np.ndarray) -> np.ndarray:
    """``np.clip(torque, -max, max)`` (NaN stays NaN)."""
    out = np.empty(3)
    for i in range(3):
        v = torque_frd_nm[i]
        if v < -max_torque_nm[i]:
            v = -max_torque_nm[i]
        elif v > max_torque_nm[i]:
            v = max_torque_nm[i]
        out[i] = v
    return out


def _pack_rigid_body(p: rigid_body.RigidBodyParams) -> np.ndarray:
    """The parameters in one float array: a NamedTuple argument costs microseconds of dispatch per call."""
    return np.concatenate(([p.mass_kg], np.asarray(p.inertia_kg_m2, float).ravel(), [p.gravity_m_s2],
                           p.drag_linear_n_s_m, p.drag_quadratic_n_s2_m2, p.drag_angular_nm_s,
                           [p.motor_time_constant_s])).astype(float)


@njit(cache=True)
def _unpack_rigid_body(a: np.ndarray) -> rigid_body.RigidBodyParams:
    return rigid_body.RigidBodyParams(a[0], a[1:10].copy().reshape((3, 3)), a[10], a[11:14].copy(), a[14:17].copy(),
                                      a[17:20].copy(), a[20])


def pack_paper_params(p: paper_plant.PaperPlantParams) -> np.ndarray:
    return np.concatenate(([p.mass_kg, p.gravity_m_s2], np.asarray(p.sigma_kg_m2, float).ravel(),
                           [p.uncertainty_xyz_gain, p.uncertainty_eta_gain, p.coriolis])).astype(float)


@njit(cache=True)
def _unpack_paper(a: np.ndarray) -> paper_plant.PaperPlantParams:
    return paper_plant.PaperPlantParams(a[0], a[1], a[2:11].copy().reshape((3, 3)), a[11], a[12], int(a[13]))


@njit(cache=True)
def _rigid_body_step(
    x: np.ndarray, h_s: float, substeps: int, thrust_n: float, torque_frd_nm: np.ndarray, max_torque_nm: np.ndarray,
    constant_wind_ned_m_s: np.ndarray, gust_ned_m_s: np.ndarray, gust_draw: np.ndarray, gust_a: float,
    gust_b: float, gusty: bool, packed_params: np.ndarray, gear: np.ndarray, anchors: np.ndarray,
    xdot_out: np.ndarray, torque_out: np.ndarray, specific_force_out: np.ndarray,
) -> np.ndarray:
    """``x_next`` of :meth:`RigidBodyPlant.step` (thrust already clipped): the gust advanced once
    (``gust = a gust + b draw`` when ``gusty``, in place), then ``substeps`` RK4 steps of ``h_s / substeps`` in the
    wind ``constant + gust``, on the landing gear ``gear`` (``offboard.dynamics.ground``'s packed parameters; an
    empty array: no ground) when a foot may reach the ground within the step, its feet's friction ``anchors``
    (updated in place); written in place: ``xdot_out`` (at
    ``x_next``), ``torque_out`` (the clipped torque) and ``specific_force_out`` (m/s², FRD, at ``x_next``).
    Out-arguments instead of returned arrays: each array handed back to Python costs about as much as a derivative
    evaluation."""
    if gusty:
        for i in range(3):
            gust_ned_m_s[i] = gust_a * gust_ned_m_s[i] + gust_b * gust_draw[i]
    wind_ned_m_s = np.empty(3)
    for i in range(3):
        wind_ned_m_s[i] = constant_wind_ned_m_s[i] + gust_ned_m_s[i]
    p = _unpack_rigid_body(packed_params)
    torque = _clip_torque(torque_frd_nm, max_torque_nm)
    h = h_s / substeps
    has_ground = gear.shape[0] > 0
    near = False
    for _ in range(substeps):
        # a foot within reach of the ground this step: the contact's derivative (the same where nothing touches)
        near = has_ground and ground.deepest_foot_m(x, gear) + abs(x[5]) * h + NEAR_GROUND_M > 0.0
        if near:
            x = ground.rk4_step_on_gear(x, h, thrust_n, torque, wind_ned_m_s, p, gear, anchors)
        else:
            x = rigid_body.rk4_step_held_input(x, h, thrust_n, torque, wind_ned_m_s, p)
            if has_ground:
                anchors[:] = math.nan  # every foot in the air
    if near:
        xdot = ground.derivative_on_gear(x, thrust_n, torque, wind_ned_m_s, p, gear, anchors)
    else:
        xdot = rigid_body.derivative(x, thrust_n, torque, wind_ned_m_s, p)
    f = rigid_body.specific_force_frd(x, xdot, p.gravity_m_s2)
    xdot_out[:] = xdot
    torque_out[:] = torque
    specific_force_out[:] = f
    return x


@njit(cache=True)
def paper_step(
    x: np.ndarray, h_s: float, thrust_n: float, torque_frd_nm: np.ndarray, max_torque_nm: np.ndarray,
    packed_params: np.ndarray, ground_contact: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x_next, xdot at x_next, clipped body torque)`` of :meth:`PaperPlant.step` (thrust already clipped)."""
    p = _unpack_paper(packed_params)
    tau_frd = _clip_torque(torque_frd_nm, max_torque_nm)
    tau = wire.generalized_from_body_torque(x[6:9].copy(), tau_frd)
    k = np.empty((RK4_STAGES, x.size))
    for s in range(RK4_STAGES):
        k[s] = paper_plant.plant_derivative(rk4_stage_state(x, h_s, k[s - 1], s), thrust_n, tau, p)
    x = rk4_combine(x, h_s, k[0], k[1], k[2], k[3])
    if ground_contact and x[2] <= 0.0:
        x[2] = 0.0
        x[3:6] = 0.0
        x[7:9] = 0.0
        x[9:12] = 0.0
    return x, paper_plant.plant_derivative(x, thrust_n, tau, p), tau_frd


class NormalDraws:
    """Standard normal draws ``width`` at a time from a seeded generator, fetched in blocks of ``block`` rows
    (one numpy call per block instead of per draw; the same numbers, in the same order, as one call per draw)."""

    def __init__(self, rng: np.random.Generator, width: int, block: int = 256) -> None:
        self._rng = rng
        self._width = width
        self._block = block
        self._rows = np.empty((0, width))
        self._i = 0

    def next(self) -> np.ndarray:
        if self._i >= len(self._rows):
            self._rows = self._rng.standard_normal((self._block, self._width))
            self._i = 0
        row = self._rows[self._i]
        self._i += 1
        return row


@dataclass(frozen=True)
class VehicleLimits:
    """Actuator limits, also the normalization of SET_ACTUATOR_CONTROL_TARGET (see docs/emulator.md)."""

    max_thrust_n: float
    max_torque_nm: np.ndarray  # (3,) roll, pitch, yaw on FRD axes

    def clip(self, thrust_n: float, torque_frd_nm: np.ndarray) -> tuple[float, np.ndarray]:
        """Clip thrust to ``[0, max_thrust_n]`` and each torque to ``±max_torque_nm``."""
        thrust = min(max(float(thrust_n), 0.0), self.max_thrust_n)
        return thrust, np.clip(
            np.asarray(torque_frd_nm, dtype=float), -self.max_torque_nm, self.max_torque_nm
        )


@dataclass(frozen=True)
class NominalModel:
    """What the emulator's controllers are told about the vehicle (may differ from the plant)."""

    mass_kg: float
    inertia_kg_m2: np.ndarray  # (3, 3)
    gravity_m_s2: float


@dataclass
class TrueState:
    """The plant's true state in NED/FRD (SI units)."""

    time_s: float
    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    q_ned_frd: np.ndarray
    omega_frd_rad_s: np.ndarray
    specific_force_frd_m_s2: np.ndarray
    thrust_n: float
    torque_frd_nm: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Plant(Protocol):
    """What the vehicle needs from a plant."""

    limits: VehicleLimits
    nominal: NominalModel
    time_s: float

    def step(self, h_s: float, thrust_n: float, torque_frd_nm: np.ndarray) -> None: ...

    def true_state(self) -> TrueState: ...

    def on_ground(self) -> bool: ...

    def tilt_on_ground_rad(self) -> float: ...


class PaperPlant:
    """The paper's Lagrangian model (``offboard.dynamics.paper_plant``) in the paper frame, published in
    NED/FRD.

    The body torque is mapped to the generalized torque on ``η`` with ``wire.generalized_from_body_torque`` and
    the published state with the emulator's wire conventions (``sim_bridge.wire``: ``quat_from_paper_angles``,
    ``body_rates_from_paper_rates``, ``paper_to_ned``), written apart from the controller's ``offboard.frames``;
    a client converting back with ``offboard.frames`` recovers the plant's state to rounding.
    """

    def __init__(
        self,
        params: paper_plant.PaperPlantParams,
        limits: VehicleLimits,
        nominal: NominalModel,
        initial_state: np.ndarray | None = None,
        ground_contact: bool = True,
    ) -> None:
        self.params = params
        self.limits = limits
        self.nominal = nominal
        self.ground_contact = ground_contact
        self.x = np.zeros(paper_plant.STATE_SIZE) if initial_state is None else np.array(initial_state, float)
        self.time_s = 0.0
        self._thrust_n = 0.0
        self._tau_frd = np.zeros(3)
        self._last_xdot = paper_plant.plant_derivative(self.x, 0.0, np.zeros(3), params)
        self._packed_for: paper_plant.PaperPlantParams | None = None
        self._packed = np.zeros(0)

    def step(self, h_s: float, thrust_n: float, torque_frd_nm: np.ndarray) -> None:
        """Integrate one RK4 step of ``h_s`` seconds with thrust (N) and body torque (N·m) held."""
        thrust = min(max(float(thrust_n), 0.0), self.limits.max_thrust_n)
        if self._packed_for is not self.params:
            self._packed, self._packed_for = pack_paper_params(self.params), self.params
        self.x, self._last_xdot, tau_frd = paper_step(
            self.x, h_s, thrust, np.asarray(torque_frd_nm, dtype=float), self.limits.max_torque_nm, self._packed,
            self.ground_contact,
        )
        self.time_s += h_s
        self._thrust_n, self._tau_frd = thrust, tau_frd

    def step_generalized(self, h_s: float, thrust_n: float, tau_generalized_nm: np.ndarray) -> None:
        """Like :meth:`step` but with the generalized torque on ``η`` given directly (offline comparisons)."""
        tau_frd = wire.body_torque_from_generalized(
            self.x[6:9].copy(), np.asarray(tau_generalized_nm, float)
        )
        self.step(h_s, thrust_n, tau_frd)

    def on_ground(self) -> bool:
        return self.ground_contact and self.x[2] <= 1e-9

    def tilt_on_ground_rad(self) -> float:
        """0: the paper's ground levels the body (it has no gear to tilt on)."""
        return 0.0

    def true_state(self) -> TrueState:
        eta, eta_dot = self.x[6:9].copy(), self.x[9:12].copy()
        q = wire.quat_from_paper_angles(eta)
        a_ned = np.zeros(3) if self.on_ground() else wire.paper_to_ned(self._last_xdot[3:6].copy())
        a_ned[2] -= self.params.gravity_m_s2
        f_frd = wire.rotation_from_quat(q).T @ a_ned
        return TrueState(
            time_s=self.time_s,
            position_ned_m=wire.paper_to_ned(self.x[0:3].copy()),
            velocity_ned_m_s=wire.paper_to_ned(self.x[3:6].copy()),
            q_ned_frd=q,
            omega_frd_rad_s=wire.body_rates_from_paper_rates(eta, eta_dot),
            specific_force_frd_m_s2=f_frd,
            thrust_n=self._thrust_n,
            torque_frd_nm=self._tau_frd.copy(),
        )


@dataclass(frozen=True)
class WindModel:
    """Constant wind plus first-order Gauss-Markov gusts per NED axis (seeded)."""

    constant_ned_m_s: np.ndarray
    gust_std_m_s: float = 0.0
    gust_time_constant_s: float = 2.0
    seed: int = 0


class RigidBodyPlant:
    """The 6-DoF rigid body (``offboard.dynamics.rigid_body``) with wind gusts and ground contact."""

    def __init__(
        self,
        params: rigid_body.RigidBodyParams,
        limits: VehicleLimits,
        nominal: NominalModel,
        wind: WindModel,
        initial_state: np.ndarray | None = None,
        ground_contact: bool = True,
        physics_dt_s: float | None = None,
        clip_torque: bool = True,
        gear: ground.GearParams | None = None,
    ) -> None:
        self.params = params
        self.limits = limits
        self.nominal = nominal
        self.wind = wind
        self.physics_dt_s = physics_dt_s  # None: one RK4 step per call
        # The torque limit applies to a commanded torque; behind a mixer the motors limit it (no clip here).
        self._torque_limit = limits.max_torque_nm if clip_torque else np.full(3, np.inf)
        self.ground_contact = ground_contact
        if ground_contact and gear is None:
            gear = ground.gear_params(params.mass_kg, params.gravity_m_s2, DEFAULT_GEAR_HALF_SPAN_M,
                                      DEFAULT_GEAR_HEIGHT_M)
        self.gear = gear if ground_contact else None
        self._gear = ground.pack_gear(gear) if self.gear is not None else np.zeros(0)
        self._anchors = ground.free_anchors()  # the feet's friction anchors (the contact's state)
        self.x = rigid_body.initial_state() if initial_state is None else np.array(initial_state, float)
        self.time_s = 0.0
        self._rng = np.random.default_rng(wind.seed)
        self._gust_draws = NormalDraws(self._rng, 3)
        self._gust = np.zeros(3)
        self._constant_wind = np.asarray(self.wind.constant_ned_m_s, float)
        self._step_constants: tuple[float, float, float, int] = (math.nan, 0.0, 0.0, 1)  # h_s, a, b, substeps
        self._thrust_cmd = 0.0
        self._torque_cmd = np.zeros(3)
        self._last_xdot = rigid_body.derivative(self.x, 0.0, np.zeros(3), self.wind_ned_m_s(), params)
        self._packed_for: rigid_body.RigidBodyParams | None = None
        self._packed = np.zeros(0)
        self._f_frd = np.zeros(3)
        self._f_of: np.ndarray | None = None  # the state _f_frd belongs to

    def wind_ned_m_s(self) -> np.ndarray:
        """Current wind (constant + gust), NED, m/s."""
        return np.asarray(self.wind.constant_ned_m_s, float) + self._gust

    def step(self, h_s: float, thrust_n: float, torque_frd_nm: np.ndarray) -> None:
        """Integrate ``h_s`` seconds with commanded thrust (N) and body torque (N·m) held: RK4 steps of
        ``physics_dt_s`` (one step of ``h_s`` when None), the wind's gust advanced once (first-order Gauss-Markov:
        ``gust = a gust + sqrt(1 - a²) σ n`` with ``a = exp(-h_s / τ)`` and ``n`` a standard normal draw)."""
        thrust = min(max(float(thrust_n), 0.0), self.limits.max_thrust_n)
        step_s, a, b, n = self._step_constants
        if step_s != h_s:  # the gust's coefficients and the substeps of this step length, computed once
            a = b = 0.0
            if self.wind.gust_std_m_s > 0.0:
                a = math.exp(-h_s / self.wind.gust_time_constant_s)
                b = math.sqrt(1.0 - a * a) * self.wind.gust_std_m_s
            n = 1 if self.physics_dt_s is None else max(1, round(h_s / self.physics_dt_s))
            self._step_constants = (h_s, a, b, n)
        gusty = self.wind.gust_std_m_s > 0.0
        draw = self._gust_draws.next() if gusty else self._gust
        if self._packed_for is not self.params:
            self._packed, self._packed_for = _pack_rigid_body(self.params), self.params
        self.x = _rigid_body_step(
            self.x, h_s, n, thrust, np.asarray(torque_frd_nm, dtype=float), self._torque_limit, self._constant_wind,
            self._gust, draw, a, b, gusty, self._packed, self._gear, self._anchors, self._last_xdot, self._torque_cmd,
            self._f_frd,
        )
        self._f_of = self.x
        self.time_s += h_s
        self._thrust_cmd = thrust

    def on_ground(self) -> bool:
        """A foot touches the ground (the truth, not what the land detector concludes)."""
        return self.gear is not None and ground.deepest_foot_m(self.x, self._gear) > -ON_GROUND_M

    def tilt_on_ground_rad(self) -> float:
        """The body's tilt (rad, thrust axis from vertical) while a foot touches the ground; 0 in the air."""
        if not self.on_ground():
            return 0.0
        qx, qy = float(self.x[7]), float(self.x[8])
        return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))

    def true_state(self) -> TrueState:
        if self._f_of is self.x:
            f = self._f_frd.copy()
        else:  # the state was set from outside since the last step
            f = rigid_body.specific_force_frd(self.x, self._last_xdot, self.params.gravity_m_s2)
        x = self.x.copy()  # one copy; the fields are disjoint views of it
        return TrueState(
            time_s=self.time_s,
            position_ned_m=x[0:3],
            velocity_ned_m_s=x[3:6],
            q_ned_frd=x[6:10],
            omega_frd_rad_s=x[10:13],
            specific_force_frd_m_s2=f,
            thrust_n=float(x[13]),
            torque_frd_nm=x[14:17],
        )


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the seeded white noise on what the vehicle publishes (its estimate)."""

    position_m: float = 0.0
    velocity_m_s: float = 0.0
    attitude_rad: float = 0.0
    gyro_rad_s: float = 0.0
    accel_m_s2: float = 0.0
    seed: int = 0


class NoisySensors:
    """Turns a :class:`TrueState` into the published estimate by adding seeded noise (none if all 0)."""

    def __init__(self, noise: SensorNoise) -> None:
        self.noise = noise
        self._rng = np.random.default_rng(noise.seed)
        self._draws = NormalDraws(self._rng, 15)
        self.stds = np.array([noise.position_m, noise.velocity_m_s, noise.attitude_rad, noise.gyro_rad_s,
                              noise.accel_m_s2], dtype=float)  # position, velocity, attitude, gyro, accelerometer
        self.active = bool(np.max(self.stds) > 0.0)  # any noise at all

    def next_draws(self) -> np.ndarray:
        """The next 15 standard normals, the draws the next :meth:`measure` would take (``add_sensor_noise``'s r)."""
        return self._draws.next()

    def measure(self, s: TrueState) -> TrueState:
        if not self.active:
            return s
        r = self._draws.next()
        out = add_sensor_noise(s.position_ned_m, s.velocity_ned_m_s, s.q_ned_frd, s.omega_frd_rad_s,
                         s.specific_force_frd_m_s2, r, self.stds)
        return TrueState(s.time_s, out[0:3], out[3:6], out[6:10], out[10:13], out[13:16], s.thrust_n,
                         s.torque_frd_nm)


@njit(cache=True)
def add_sensor_noise(position: np.ndarray, velocity: np.ndarray, q: np.ndarray, omega: np.ndarray, force: np.ndarray,
               r: np.ndarray, stds: np.ndarray) -> np.ndarray:
    """The noisy copies, in one array (16,): position, velocity, attitude quaternion, body rates, specific force.

    ``r`` (15 standard normals) scaled by ``stds`` (position, velocity, attitude, gyro, accelerometer); the attitude
    turned by the small rotation ``(1, σ r/2)`` normalized (``w >= 0``). One array handed back to Python instead
    of five (each costs about a microsecond of boxing)."""
    p = position + stds[0] * r[0:3]
    v = velocity + stds[1] * r[3:6]
    if stds[2] > 0.0:
        dq = np.empty(4)
        dq[0] = 1.0
        dq[1:4] = 0.5 * stds[2] * r[6:9]
        dq = dq / math.sqrt(dq[0] ** 2 + dq[1] ** 2 + dq[2] ** 2 + dq[3] ** 2)
        q = wire.quat_multiply(q, dq)
        if q[0] < 0.0:
            q = -q
    w = omega + stds[3] * r[9:12]
    f = force + stds[4] * r[12:15]
    out = np.empty(16)
    out[0:3] = p
    out[3:6] = v
    out[6:10] = q
    out[10:13] = w
    out[13:16] = f
    return out
