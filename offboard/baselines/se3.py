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

from offboard.control.controller import DegenerateDemandError, NonFiniteError
from offboard.control.types import Command, VehicleState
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
    wrap_pi,
)
from offboard.references.base import Reference

_E3 = np.array([0.0, 0.0, 1.0])
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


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


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` of two (3,) arrays (``np.cross`` costs ten times more at this size)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix of ``w`` (3,): ``hat(w) v = w × v``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _vee(S: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_hat` for a skew-symmetric (3, 3)."""
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def _unit_and_rate(v: np.ndarray, v_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``v / ‖v‖`` and its time derivative given ``v̇``."""
    n = math.sqrt(float(v @ v))
    u = v / n
    return u, (v_dot - u * float(u @ v_dot)) / n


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
    C = _cross(b3, b1c)
    if float(C @ C) < 1e-12:  # thrust horizontal along the heading: the heading does not define R_d's rate
        return q, R_d, _ZERO3.copy()
    b2, b2_dot = _unit_and_rate(C, _cross(b3_dot, b1c) + _cross(b3, b1c_dot))
    b1_dot = _cross(b2_dot, b3) + _cross(b2, b3_dot)
    R_d_dot = np.column_stack((b1_dot, b2_dot, b3_dot))
    omega_hat = R_d.T @ R_d_dot
    return q, R_d, _vee(0.5 * (omega_hat - omega_hat.T))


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
        self._hold_axes = np.zeros(3, dtype=bool)
        self._t_prev: float | None = None
        self._after_failure = False

    # ------------------------------------------------------------------------------------------ interface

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
        self._hold_axes[:] = False
        self._t_prev = None
        self._after_failure = False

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
        self._hold_axes[:] = [bool(f) for f in flags]  # north, east, up ↔ NED index 0, 1, 2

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
            self._hold_axes[:] = False

    # ------------------------------------------------------------------------------------------ the law

    def _update(self, t_s: float, state: VehicleState | np.ndarray) -> Command:
        x = state.as_array() if isinstance(state, VehicleState) else np.asarray(state, dtype=float)
        t = float(t_s)
        if x.shape != (12,):
            raise ValueError(f"state must have 12 elements, got shape {x.shape}")
        if not math.isfinite(t) or not np.all(np.isfinite(x)):
            raise NonFiniteError(f"non-finite time or state at t={t_s}: controller state kept, no command")
        if self._t_prev is None or self._after_failure:
            dt = 0.0
        else:
            dt = t - self._t_prev
            if dt < 0.0:
                raise ValueError(f"time went backwards: {t:.6f} s after {self._t_prev:.6f} s")
        p, g = self.params, self.params.gains
        m, grav = p.mass_kg, p.gravity_m_s2
        ref = self._reference.sample(t)
        x_d = paper_to_ned(np.asarray(ref.position_m, dtype=float))
        v_d = paper_to_ned(np.asarray(ref.velocity_m_s, dtype=float))
        a_d = paper_to_ned(np.asarray(ref.acceleration_m_s2, dtype=float))
        j_d = paper_to_ned(np.asarray(ref.jerk_m_s3, dtype=float))
        psi_d, psi_rate_d = float(ref.yaw_rad), float(ref.yaw_rate_rad_s)

        pos, vel = paper_to_ned(x[0:3].copy()), paper_to_ned(x[3:6].copy())
        eta, eta_rate = x[6:9].copy(), x[9:12].copy()
        R = rotation_from_paper_angles(eta)
        omega = body_rates_from_paper_rates(eta, eta_rate)
        e_x, e_v = pos - x_d, vel - v_d

        integral = self._integral_m_s.copy()
        if g.has_integral:
            grow = ~self._hold_axes
            integral[grow] += dt * self._e_prev_ned_m[grow]
            bound = np.divide(g.integral_limit_m_s2, g.k_i_1_s3, out=np.zeros(3), where=g.k_i_1_s3 > 0.0)
            integral = np.clip(integral, -bound, bound)
        a_cmd = a_d - grav * _E3 - g.k_x_1_s2 * e_x - g.k_v_1_s * e_v - g.k_i_1_s3 * integral
        force = m * a_cmd
        if -force[2] <= p.min_vertical_force_n:
            f = ned_to_paper(force)
            raise DegenerateDemandError(
                f"desired force ({f[0]:.3g}, {f[1]:.3g}, {f[2]:.3g}) N at t={t:.3f} s has no upward component "
                f"(> {p.min_vertical_force_n:g} N)")
        thrust_axis = -R[:, 2]
        thrust_n = float(force @ thrust_axis)
        a_model = grav * _E3 + (thrust_n / m) * thrust_axis  # the unmeasured acceleration, from the model
        force_rate = m * (j_d - g.k_x_1_s2 * e_v - g.k_v_1_s * (a_model - a_d) - g.k_i_1_s3 * e_x)
        q_d, R_d, omega_d = desired_attitude_and_rate(force, force_rate, psi_d, psi_rate_d)

        J = p.inertia_kg_m2
        e_R = 0.5 * _vee(R_d.T @ R - R.T @ R_d)
        RtRd_omega_d = R.T @ (R_d @ omega_d)
        e_omega = omega - RtRd_omega_d
        torque = (J * (-g.k_r_1_s2 * e_R - g.k_omega_1_s * e_omega) + _cross(omega, J * omega)
                  - J * _cross(omega, RtRd_omega_d))
        eta_d = paper_angles_from_rotation(R_d)
        eta_rate_d = paper_rates_from_body_rates(eta_d, omega_d)
        tau_generalized = generalized_from_body_torque(eta, torque)
        total = thrust_n + float(np.sum(torque) + np.sum(q_d) + np.sum(omega_d) + np.sum(eta_rate_d)
                                 + np.sum(tau_generalized))
        if not math.isfinite(total):  # NaN when any term is NaN or ±Inf
            raise NonFiniteError(f"the SE(3) controller produced a non-finite command at t={t:.3f} s")

        self._integral_m_s[:] = integral
        self._e_prev_ned_m[:] = e_x
        self._t_prev = t
        self._after_failure = False
        return Command(
            t_s=t,
            thrust_n=thrust_n,
            tau_generalized_nm=tau_generalized,
            tau_body_frd_nm=torque,
            q_ned_frd=q_d,
            eta_desired_rad=eta_d,
            force_desired_n=ned_to_paper(force),
            position_error_m=ned_to_paper(-e_x),
            r1=np.zeros(3),
            r2=np.zeros(3),
            attitude_error_rad=np.asarray(wrap_pi(eta_d - eta), dtype=float),
            w1_norm=0.0,
            w2_norm=0.0,
            eta_rate_desired_rad_s=eta_rate_d,
            body_rates_desired_frd_rad_s=omega_d,
        )
