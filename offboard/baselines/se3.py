"""Geometric tracking on SE(3) (Lee, Leok and McClamroch, CDC 2010), with an optional bounded position integral.

The controller is written as in the paper, in NED / FRD (``e3`` points down, thrust along ``−b3``), and talks to
the rest of the project in the paper frame (north, east, up; η = (ψ, θ, φ) in ``offboard.frames``' Z-X-Y
reading): every conversion goes through ``offboard.frames``. With ``e_x = x − x_d`` and ``e_v = v − v_d``
(NED, m and m/s), the gains written per unit mass (``k_x`` in 1/s², ``k_v`` in 1/s, ``k_i`` in 1/s³)::

    F    = m (ẍ_d − g e3 − k_x e_x − k_v e_v − k_i ∫e_x dt)       desired force, NED, N
    f    = F · (−R e3)                                            thrust along the current thrust axis, N
    b3_d = −F / ‖F‖,  b1_d = projection of (cos ψ_d, sin ψ_d, 0)  desired attitude R_d = [b1_d, b2_d, b3_d]
    e_R  = ½ (R_dᵀ R − Rᵀ R_d)^∨,   e_Ω = Ω − Rᵀ R_d Ω_d
    M    = J (−k_R e_R − k_Ω e_Ω) + Ω × J Ω − J Ω̂ Rᵀ R_d Ω_d         body torque, FRD, N·m

``Ω_d`` is the angular velocity of ``R_d`` (its time derivative taken analytically from ``Ḟ``, which uses the
reference's jerk, ``ψ̇_d``, and the model acceleration ``g e3 + f (−R e3) / m`` for the unmeasured ``ė_v``);
the angular acceleration feed-forward ``Ω̇_d`` needs the snap, which references do not give, and is zero.
The attitude gains are per unit inertia (``k_R`` in 1/s², ``k_Ω`` in 1/s; Lee's ``k_R = J k_R'``).

The integral (``k_i > 0``: the ``se3-integral`` variant) integrates ``e_x`` with a zero-order hold from one
update to the next, is held component-wise within ``±integral_limit_m_s2 / k_i`` (its acceleration never
exceeds ``integral_limit_m_s2``), and holds along the axes :meth:`Se3Controller.set_output_saturation` flags
(anti-windup: the command of the last update was not applied in full there).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from offboard._jit import njit
from offboard.control.controller import DegenerateDemandError, NonFiniteError
from offboard.control.types import Command, KernelState, VehicleState
from offboard.frames import (
    attitude_from_thrust_direction,
    body_rates_from_paper_rates,
    generalized_from_body_torque,
    ned_to_paper,
    paper_angles_from_rotation,
    paper_rates_from_body_rates,
    paper_to_ned,
    rotation_from_paper_angles,
    rotation_from_quat,
)
from offboard.mat3 import cross, mm, mtv, mv
from offboard.references.base import Reference


def _vec3(name: str, value: Sequence[float] | float, allow_zero: bool = False) -> np.ndarray:
    """A (3,) float array from a scalar or three values; every entry finite and > 0 (>= 0 with ``allow_zero``)."""
    v = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(v)) or np.any(v < 0.0) or (not allow_zero and np.any(v == 0.0)):
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {v.tolist()}")
    return v


@dataclass(frozen=True)
class Se3Gains:
    """Gains of the geometric controller, per unit mass and inertia (diagonal, one value per axis).

    Attributes
    ----------
    k_x_1_s2 : ndarray (3,)
        Position gain (north, east, down), 1/s²: ``k_x / m`` of Lee et al.
    k_v_1_s : ndarray (3,)
        Velocity gain (north, east, down), 1/s.
    k_r_1_s2 : ndarray (3,)
        Attitude gain (body x, y, z), 1/s²: ``J⁻¹ k_R``.
    k_omega_1_s : ndarray (3,)
        Angular-velocity gain (body x, y, z), 1/s.
    k_i_1_s3 : ndarray (3,)
        Position-integral gain (north, east, down), 1/s³; zero = no integral (plain SE(3)).
    integral_limit_m_s2 : float
        Bound on each component of the integral's acceleration ``k_i ∫e_x``, m/s².
    """

    k_x_1_s2: np.ndarray = field(default_factory=lambda: np.array([4.0, 4.0, 6.0]))
    k_v_1_s: np.ndarray = field(default_factory=lambda: np.array([3.0, 3.0, 4.0]))
    k_r_1_s2: np.ndarray = field(default_factory=lambda: np.array([40.0, 40.0, 10.0]))
    k_omega_1_s: np.ndarray = field(default_factory=lambda: np.array([10.0, 10.0, 5.0]))
    k_i_1_s3: np.ndarray = field(default_factory=lambda: np.zeros(3))
    integral_limit_m_s2: float = 2.0

    def __post_init__(self) -> None:
        for name in ("k_x_1_s2", "k_v_1_s", "k_r_1_s2", "k_omega_1_s"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))
        object.__setattr__(self, "k_i_1_s3", _vec3("k_i_1_s3", self.k_i_1_s3, allow_zero=True))
        if not (math.isfinite(self.integral_limit_m_s2) and self.integral_limit_m_s2 > 0.0):
            raise ValueError(f"integral_limit_m_s2 must be > 0, got {self.integral_limit_m_s2}")

    @property
    def has_integral(self) -> bool:
        """True when any integral gain is non-zero."""
        return bool(np.any(self.k_i_1_s3 > 0.0))

    def as_dict(self) -> dict[str, list[float] | float]:
        """Plain values (for YAML): every gain as a list of three floats."""
        return {name: [float(v) for v in getattr(self, name)]
                for name in ("k_x_1_s2", "k_v_1_s", "k_r_1_s2", "k_omega_1_s", "k_i_1_s3")} | {
            "integral_limit_m_s2": float(self.integral_limit_m_s2)}


@dataclass(frozen=True)
class Se3Params:
    """What the geometric controller is told about the vehicle, and its gains.

    Attributes
    ----------
    mass_kg : float
        m, kg.
    gravity_m_s2 : float
        g, m/s².
    inertia_kg_m2 : ndarray (3,)
        Diagonal body inertia (FRD x, y, z), kg·m²; used by the torque output only.
    gains : Se3Gains
    min_vertical_force_n : float
        A desired force whose upward part is not above this is refused (``DegenerateDemandError``), as the law.
    """

    mass_kg: float
    gravity_m_s2: float
    inertia_kg_m2: np.ndarray
    gains: Se3Gains = field(default_factory=Se3Gains)
    min_vertical_force_n: float = 1e-6

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0.0):
            raise ValueError(f"mass_kg must be > 0, got {self.mass_kg}")
        if not (math.isfinite(self.gravity_m_s2) and self.gravity_m_s2 > 0.0):
            raise ValueError(f"gravity_m_s2 must be > 0, got {self.gravity_m_s2}")
        object.__setattr__(self, "inertia_kg_m2", _vec3("inertia_kg_m2", self.inertia_kg_m2))


@njit(cache=True)
def _vee(S: np.ndarray) -> np.ndarray:
    """The vector of the skew-symmetric part of (3, 3) ``S``: ``(½ (S − Sᵀ))^∨``."""
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


@njit(cache=True)
def _unit_and_rate(v: np.ndarray, v_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``v / ‖v‖`` and its time derivative given ``v̇``."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    u = v / n
    return u, (v_dot - u * (u[0] * v_dot[0] + u[1] * v_dot[1] + u[2] * v_dot[2])) / n


@njit(cache=True)
def desired_attitude_and_rate(force_ned_n: np.ndarray, force_rate_ned_n_s: np.ndarray, yaw_rad: float,
                              yaw_rate_rad_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lee et al.'s desired attitude for a force and a heading, and its angular velocity.

    Parameters
    ----------
    force_ned_n, force_rate_ned_n_s : ndarray (3,)
        Desired force F (NED, N), non-zero, and its time derivative Ḟ (N/s).
    yaw_rad, yaw_rate_rad_s : float
        Heading ψ_d (rad, from north towards east) and ψ̇_d (rad/s).

    Returns
    -------
    q_ned_frd : ndarray (4,)
        R_d as a quaternion (``offboard.frames.attitude_from_thrust_direction``: ``−b3_d`` along F, ``b1_d`` the
        heading projected onto the plane normal to ``b3_d``).
    R_d : ndarray (3, 3)
        The same as FRD → NED rotation matrix.
    omega_d_frd_rad_s : ndarray (3,)
        Ω_d = (R_dᵀ Ṙ_d)^∨, body axes of R_d, rad/s.
    """
    q = attitude_from_thrust_direction(force_ned_n, yaw_rad)
    R_d = rotation_from_quat(q)
    b3, b3_dot = _unit_and_rate(-force_ned_n, -force_rate_ned_n_s)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    b1c = np.array([c, s, 0.0])
    b1c_dot = yaw_rate_rad_s * np.array([-s, c, 0.0])
    C = cross(b3, b1c)
    if C[0] * C[0] + C[1] * C[1] + C[2] * C[2] < 1e-12:  # thrust horizontal along the heading: no defined rate
        return q, R_d, np.zeros(3)
    b2, b2_dot = _unit_and_rate(C, cross(b3_dot, b1c) + cross(b3, b1c_dot))
    b1_dot = cross(b2_dot, b3) + cross(b2, b3_dot)
    R_d_dot = np.empty((3, 3))
    R_d_dot[:, 0] = b1_dot
    R_d_dot[:, 1] = b2_dot
    R_d_dot[:, 2] = b3_dot
    return q, R_d, _vee(mm(R_d.T.copy(), R_d_dot))


# Layout of the kernel's output.
OUT_THRUST = 0
OUT_TORQUE_FRD = 1  # 3
OUT_Q = 4  # 4
OUT_OMEGA_D = 8  # 3
OUT_ETA_D = 11  # 3
OUT_ETA_RATE_D = 14  # 3
OUT_TAU_GENERALIZED = 17  # 3
OUT_FORCE_PAPER = 20  # 3
OUT_E1_PAPER = 23  # 3
OUT_ATTITUDE_ERROR = 26  # 3
OUT_INTEGRAL = 29  # 3, NED
OUT_EX = 32  # 3, NED
OUT_SIZE = 35
# Rows of the packed gains: k_x, k_v, k_R, k_Ω, k_i (each per axis); model: m, g, min upward force, integral limit.
STATUS_OK, STATUS_NO_UPWARD_FORCE, STATUS_NOT_FINITE = 0, 1, 2


@njit(cache=True)
def se3_step(x: np.ndarray, ref: np.ndarray, dt: float, integral: np.ndarray, e_prev: np.ndarray,
             hold: np.ndarray, gains: np.ndarray, model: np.ndarray, inertia: np.ndarray, out: np.ndarray) -> int:
    """One evaluation of the controller (the module docstring's equations), into ``out`` (``OUT_*`` layout).

    ``x`` (12,) is the paper-frame state, ``ref`` (14,) a row of ``Reference.sample_many``; ``integral`` and
    ``e_prev`` (NED) are the state before the call, ``hold`` (3,) > 0 marks the integral's held axes, ``gains``
    (5, 3), ``model`` (4,) and ``inertia`` (3,) as packed by :class:`Se3Controller`. Returns a ``STATUS_*``.
    """
    m, grav, min_up, limit = model[0], model[1], model[2], model[3]
    kx, kv, kR, kW, ki = gains[0], gains[1], gains[2], gains[3], gains[4]
    x_d = paper_to_ned(ref[0:3].copy())
    v_d = paper_to_ned(ref[3:6].copy())
    a_d = paper_to_ned(ref[6:9].copy())
    j_d = paper_to_ned(ref[9:12].copy())
    psi_d, psi_rate_d = ref[12], ref[13]
    pos, vel = paper_to_ned(x[0:3].copy()), paper_to_ned(x[3:6].copy())
    eta, eta_rate = x[6:9].copy(), x[9:12].copy()
    R = rotation_from_paper_angles(eta)
    omega = body_rates_from_paper_rates(eta, eta_rate)
    e_x, e_v = pos - x_d, vel - v_d
    acc_int = integral.copy()
    for i in range(3):
        if ki[i] > 0.0:
            if hold[i] <= 0.0:
                acc_int[i] += dt * e_prev[i]
            bound = limit / ki[i]
            acc_int[i] = min(bound, max(-bound, acc_int[i]))
    force = np.empty(3)
    for i in range(3):
        force[i] = m * (a_d[i] - kx[i] * e_x[i] - kv[i] * e_v[i] - ki[i] * acc_int[i])
    force[2] -= m * grav
    out[OUT_FORCE_PAPER : OUT_FORCE_PAPER + 3] = ned_to_paper(force)
    if -force[2] <= min_up:
        return STATUS_NO_UPWARD_FORCE
    axis = -R[:, 2]
    thrust = force[0] * axis[0] + force[1] * axis[1] + force[2] * axis[2]
    force_rate = np.empty(3)
    for i in range(3):
        a_model = thrust / m * axis[i] + (grav if i == 2 else 0.0)  # the unmeasured acceleration, from the model
        force_rate[i] = m * (j_d[i] - kx[i] * e_v[i] - kv[i] * (a_model - a_d[i]) - ki[i] * e_x[i])
    q_d, R_d, omega_d = desired_attitude_and_rate(force, force_rate, psi_d, psi_rate_d)
    e_R = _vee(mm(R_d.T.copy(), R))  # ½ (R_dᵀR − RᵀR_d)^∨
    rel = mtv(R, mv(R_d, omega_d))  # Rᵀ R_d Ω_d
    J_omega = inertia * omega
    gyro = cross(omega, J_omega)
    coupling = cross(omega, rel)
    torque = np.empty(3)
    for i in range(3):
        torque[i] = inertia[i] * (-kR[i] * e_R[i] - kW[i] * (omega[i] - rel[i])) + gyro[i] - inertia[i] * coupling[i]
    eta_d = paper_angles_from_rotation(R_d)
    out[OUT_THRUST] = thrust
    out[OUT_TORQUE_FRD : OUT_TORQUE_FRD + 3] = torque
    out[OUT_Q : OUT_Q + 4] = q_d
    out[OUT_OMEGA_D : OUT_OMEGA_D + 3] = omega_d
    out[OUT_ETA_D : OUT_ETA_D + 3] = eta_d
    out[OUT_ETA_RATE_D : OUT_ETA_RATE_D + 3] = paper_rates_from_body_rates(eta_d, omega_d)
    out[OUT_TAU_GENERALIZED : OUT_TAU_GENERALIZED + 3] = generalized_from_body_torque(eta, torque)
    out[OUT_E1_PAPER : OUT_E1_PAPER + 3] = ned_to_paper(-e_x)
    for i in range(3):
        d = eta_d[i] - eta[i]
        out[OUT_ATTITUDE_ERROR + i] = (d + math.pi) % (2.0 * math.pi) - math.pi
    out[OUT_INTEGRAL : OUT_INTEGRAL + 3] = acc_int
    out[OUT_EX : OUT_EX + 3] = e_x
    total = 0.0
    for i in range(OUT_SIZE):
        total += out[i]
    return STATUS_OK if math.isfinite(total) else STATUS_NOT_FINITE


class Se3Controller:
    """Geometric SE(3) tracking with the law's interface (``update(t_s, state) -> Command``).

    Parameters
    ----------
    params : Se3Params
        Vehicle model and gains; ``params.gains.k_i_1_s3 > 0`` adds the bounded integral.
    reference : Reference
        What to follow (``offboard.references.base`` protocol, paper frame).

    Attributes
    ----------
    freeze_learning : bool
        Accepted for the service's interface; the controller has nothing that learns (no effect).

    Notes
    -----
    Command fields the law has and this controller does not: ``r1`` and ``r2`` (no sliding errors) are zeros,
    ``w1_norm`` and ``w2_norm`` (no networks) are 0.0. ``attitude_error_rad`` is ``η_d − η`` (wrapped),
    ``position_error_m`` is ``ζ_d − ζ`` as for the law. Like the law, an update that raises leaves the
    controller's state as it was, and the next successful update integrates nothing.
    """

    def __init__(self, params: Se3Params, reference: Reference) -> None:
        self.params = params
        self.freeze_learning = False
        self._reference = reference
        self._integral_m_s = np.zeros(3)  # ∫ e_x dt, NED
        self._e_prev_ned_m = np.zeros(3)
        self._hold_axes = np.zeros(3)  # > 0: the integral holds on that axis (NED index = paper index)
        self._t_prev: float | None = None
        self._after_failure = False
        g = params.gains
        self._gains = np.array([g.k_x_1_s2, g.k_v_1_s, g.k_r_1_s2, g.k_omega_1_s, g.k_i_1_s3])
        self._model = np.array([params.mass_kg, params.gravity_m_s2, params.min_vertical_force_n,
                                g.integral_limit_m_s2])
        self._out = np.zeros(OUT_SIZE)

    # ------------------------------------------------------------------------------------------ interface

    @property
    def mass_kg(self) -> float:
        """The mass the controller is told, kg: its thrust is ``m`` times the acceleration it wants."""
        return float(self.params.mass_kg)

    @property
    def reference(self) -> Reference:
        return self._reference

    def set_reference(self, reference: Reference) -> None:
        """Follow ``reference`` from the next update on (the integral is kept)."""
        self._reference = reference

    @property
    def integral_m_s(self) -> np.ndarray:
        """Copy of ∫(x − x_d) dt in the paper frame (north, east, up), m·s."""
        return ned_to_paper(self._integral_m_s.copy())

    def reset(self) -> None:
        """Forget the integral and the clock; the next update initializes."""
        self.restart()

    def restart(self) -> None:
        """Start again from the next update: clock and integral start afresh (nothing else is kept)."""
        self._integral_m_s[:] = 0.0
        self._e_prev_ned_m[:] = 0.0
        self._hold_axes[:] = 0.0
        self._t_prev = None
        self._after_failure = False

    def set_integral_force(self, force_paper_n: np.ndarray) -> None:
        """Start the position integral so that its force ``−m k_i ∫e_x`` is ``force_paper_n`` (N, paper frame),
        within the integral's bound; nothing on an axis without integral gain (plain SE(3) has none). The bumpless
        hand-over of ``NeuroAdaptiveBackstepping.set_integral_force``."""
        f = paper_to_ned(np.asarray(force_paper_n, dtype=float).reshape(3))
        if not np.all(np.isfinite(f)):
            raise ValueError(f"the integral's force must be finite, got {f.tolist()}")
        g = self.params.gains
        m = self.params.mass_kg
        for i in range(3):
            ki = float(g.k_i_1_s3[i])
            if ki > 0.0:
                bound = g.integral_limit_m_s2 / ki
                self._integral_m_s[i] = min(bound, max(-bound, -f[i] / (m * ki)))
            else:
                self._integral_m_s[i] = 0.0

    def set_output_saturation(self, force_axes: Sequence[bool] | None = None,
                              torque_axes: Sequence[bool] | None = None) -> None:
        """Report that the last command was not applied in full: the integral holds along the flagged force axes
        (paper order north, east, up) over the next interval. Torque axes are accepted and ignored (no
        integral acts on them). Each update clears the flags.

        Raises
        ------
        ValueError
            An argument that is not ``None`` or three flags.
        """
        flags = (False, False, False) if force_axes is None else tuple(force_axes)
        if len(flags) != 3:
            raise ValueError(f"force_axes must have 3 flags, got {force_axes!r}")
        if torque_axes is not None and len(tuple(torque_axes)) != 3:
            raise ValueError(f"torque_axes must have 3 flags, got {torque_axes!r}")
        self._hold_axes[:] = [1.0 if f else 0.0 for f in flags]  # north, east, up ↔ NED index 0, 1, 2

    def kernel_state(self) -> KernelState:
        """The state :func:`se3_step` takes after ``(x, ref, dt)``: ``(integral, previous error, held axes, gains,
        model, inertia, out)``; the integral, the error, the held axes and ``out`` are written; and the clock."""
        return KernelState((self._integral_m_s, self._e_prev_ned_m, self._hold_axes, self._gains, self._model,
                            np.asarray(self.params.inertia_kg_m2, dtype=float), self._out),
                           (self._integral_m_s, self._e_prev_ned_m, self._hold_axes, self._out),
                           self._t_prev, self._after_failure)

    def set_clock(self, t_prev_s: float | None, after_failure: bool) -> None:
        """Take the clock a compiled loop left (``offboard.control.types.KernelState``)."""
        self._t_prev = None if t_prev_s is None else float(t_prev_s)
        self._after_failure = bool(after_failure)

    def update(self, t_s: float, state: VehicleState | np.ndarray) -> Command:
        """Advance to ``t_s`` (s) and return the command for ``state`` (paper frame).

        Raises
        ------
        NonFiniteError
            NaN/Inf in the time, the state or the command.
        DegenerateDemandError
            The desired force has no upward component.
        ValueError
            Time went backwards, or a state of the wrong shape.
        """
        try:
            return self._update(t_s, state)
        except ValueError:
            if self._t_prev is not None:
                self._after_failure = True
            raise
        finally:
            self._hold_axes[:] = 0.0

    # ------------------------------------------------------------------------------------------ the law

    def _update(self, t_s: float, state: VehicleState | np.ndarray) -> Command:
        x = state.as_array() if isinstance(state, VehicleState) else np.asarray(state, dtype=float)
        t = float(t_s)
        if x.shape != (12,):
            raise ValueError(f"state must have 12 elements, got shape {x.shape}")
        if not math.isfinite(t) or not math.isfinite(float(np.sum(x))):
            raise NonFiniteError(f"non-finite time or state at t={t_s}: controller state kept, no command")
        if self._t_prev is None or self._after_failure:
            dt = 0.0
        else:
            dt = t - self._t_prev
            if dt < 0.0:
                raise ValueError(f"time went backwards: {t:.6f} s after {self._t_prev:.6f} s")
        ref = np.asarray(self._reference.sample_many(np.array([t]))[0], dtype=float)
        out = self._out
        status = se3_step(x, ref, dt, self._integral_m_s, self._e_prev_ned_m, self._hold_axes, self._gains,
                          self._model, self.params.inertia_kg_m2, out)
        if status == STATUS_NO_UPWARD_FORCE:
            f = out[OUT_FORCE_PAPER : OUT_FORCE_PAPER + 3]
            raise DegenerateDemandError(
                f"desired force ({f[0]:.3g}, {f[1]:.3g}, {f[2]:.3g}) N at t={t:.3f} s has no upward component "
                f"(> {self.params.min_vertical_force_n:g} N)")
        if status != STATUS_OK:
            raise NonFiniteError(f"the SE(3) controller produced a non-finite command at t={t:.3f} s")
        o = out.copy()
        self._integral_m_s[:] = o[OUT_INTEGRAL : OUT_INTEGRAL + 3]
        self._e_prev_ned_m[:] = o[OUT_EX : OUT_EX + 3]
        self._t_prev = t
        self._after_failure = False
        zeros = np.zeros(3)
        return Command(
            t_s=t,
            thrust_n=float(o[OUT_THRUST]),
            tau_generalized_nm=o[OUT_TAU_GENERALIZED : OUT_TAU_GENERALIZED + 3],
            tau_body_frd_nm=o[OUT_TORQUE_FRD : OUT_TORQUE_FRD + 3],
            q_ned_frd=o[OUT_Q : OUT_Q + 4],
            eta_desired_rad=o[OUT_ETA_D : OUT_ETA_D + 3],
            force_desired_n=o[OUT_FORCE_PAPER : OUT_FORCE_PAPER + 3],
            position_error_m=o[OUT_E1_PAPER : OUT_E1_PAPER + 3],
            r1=zeros,
            r2=zeros.copy(),
            attitude_error_rad=o[OUT_ATTITUDE_ERROR : OUT_ATTITUDE_ERROR + 3],
            w1_norm=0.0,
            w2_norm=0.0,
            eta_rate_desired_rad_s=o[OUT_ETA_RATE_D : OUT_ETA_RATE_D + 3],
            body_rates_desired_frd_rad_s=o[OUT_OMEGA_D : OUT_OMEGA_D + 3],
        )
