"""What a gain set does before it flies: Theorem 1's margins and the law's poles linearized at hover.

The law is linearized numerically (central differences of its own compiled kernels, as
``tests/core/test_replication.py`` does for docs/seed-notes.md item 7) about hover at the origin of the paper frame
(ζ = ζ_d = 0, η = η̇ = 0, ψ_d = 0, the integrals and the network weights at zero, hover thrust m g). Four loops:

position loop
    ζ̈ = (F̂_d − m g e_z)/m with the law's F̂_d applied exactly (a perfect attitude and thrust): states ζ, ζ̇,
    ∫r1 and, with F1 ≠ 0, network 1's output (``_Coordinates``). For diagonal gains and F1 = 0 its poles are −Λ1
    and the roots of m s² + (K_r1 − mΛ1) s + K_i1.
attitude loop
    J₀ η̈ = τ with η_d held (J₀ the hover inertia on η, ``offboard.config.controller_inertia``): states η, η̇, ∫r2.
torque output
    The whole law on the nominal rigid body (the controller's m, g and Σ; the paper plant's equations, which at
    hover agree with a rigid body to first order): the offline simulation's own closed loop
    (``offboard.simulation.closed_loop_derivative``), every controller state included.
attitude output
    The vehicle's attitude loop modelled as first order, η̇ = ω_i (η_d − η) on all three angles, thrust u applied
    at once along the actual thrust axis: states ζ, ζ̇, η, ∫r1 and network 1's output.

With ``rate_source: observer`` the torque loop carries the velocity observer's six states too.

Pure: numpy and the law's kernels only. With the listing's backward difference (``faithful`` mode or
``rate_source: backward_difference``) ė2 depends on the call history, not the state; the torque loop is then
linearized in paper mode with the analytic η̇_d (a note says so).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from offboard.config import ControllerConfig, controller_inertia, theorem1_margins
from offboard.control.law import (
    MEMORY_SIZE,
    MODE_PAPER,
    NN1_INPUTS,
    NN2_INPUTS,
    OUT_TAU,
    OUT_U,
    OUTPUT_SIZE,
    RATE_ANALYTIC,
    RATE_COMMAND_FILTER,
    RATE_OBSERVER,
    LawParams,
    evaluate,
    inverse_kinematics,
    law_offsets,
    observer_offset,
    position_loop,
    state_size,
    uses_backward_difference,
)
from offboard.control.networks import hidden_layer, tuning_law
from offboard.dynamics.paper_plant import CORIOLIS_CHRISTOFFEL, STATE_SIZE, PaperPlantParams, plant_derivative
from offboard.frames import ned_to_paper, quat_from_paper_angles, thrust_axis_ned
from offboard.references.base import SAMPLE_SIZE
from offboard.references.segment import min_jerk_sample
from offboard.simulation import closed_loop_derivative

DEFAULT_INNER_BANDWIDTH_RAD_S = 6.5  # PX4's default MC_ROLL_P = MC_PITCH_P (attitude error → rate, 1/s)
DEFAULT_LINK_DELAY_S = 0.004  # link and compute: the emulator's controller_latency_s (a sample to its answer's effect)
STABILITY_MARGIN = 1e-6  # a pole with real part above −this (1/s) counts as unstable (numerical differentiation)
_H = 1e-6


@dataclass(frozen=True)
class LoopPoles:
    """The poles of one linearized loop.

    Attributes
    ----------
    name : str
        Which loop (``"position loop"``, ``"attitude loop"``, ``"torque output"``, ``"attitude output"``).
    poles : ndarray (n,), complex
        Eigenvalues of the loop's Jacobian, 1/s, sorted by real part (largest first).
    flies : bool
        Whether this loop is part of the output asked for (the verdict counts only those).
    neutral : int
        Zero eigenvalues left out of ``poles``: directions along which the loop has a family of equilibria (an
        integral and a network output holding the same steady force between them), not a drift.
    """

    name: str
    poles: np.ndarray
    flies: bool
    neutral: int = 0

    @staticmethod
    def of(name: str, poles_and_neutral: tuple[np.ndarray, int], flies: bool) -> LoopPoles:
        """From a ``*_poles`` function's result."""
        return LoopPoles(name, poles_and_neutral[0], flies, poles_and_neutral[1])

    @property
    def slowest(self) -> complex:
        """The pole with the largest real part (1/s); −inf without poles."""
        return complex(self.poles[0]) if self.poles.size else complex(-math.inf)

    @property
    def stable(self) -> bool:
        """Every pole strictly in the left half plane."""
        return self.slowest.real < -STABILITY_MARGIN


@dataclass(frozen=True)
class AsFlown:
    """The loop linearized as it is flown (:class:`FlownLoop`) and its margins.

    Attributes
    ----------
    loop : SampledLoop
        At the told mass.
    inner : str
        What the output flies through (:attr:`FlownLoop.through`).
    delay_margin_s : float
        More loop delay it stays stable with (``delay_margin_s``), s.
    mass_range : tuple of float
        The lightest and heaviest vehicle it is stable on, times the told mass (``mass_range``).
    """

    loop: SampledLoop
    inner: str
    delay_margin_s: float
    mass_range: tuple[float, float]

    def line(self) -> str:
        lp = self.loop
        head = (f"as flown (sampled at {lp.rate_hz:g} Hz, the loop {lp.delay_s * 1000:.3g} ms late, the setpoint "
                f"held, through {self.inner}): {'stable' if lp.stable else 'UNSTABLE'}, one-sample spectral radius "
                f"{lp.spectral_radius:.4f}")
        if not lp.stable:
            return head
        light, heavy = self.mass_range
        return (f"{head}; delay margin {self.delay_margin_s * 1000:.3g} ms; stable on a vehicle {light:.2f} to "
                f"{heavy:.2f} x the told mass")


@dataclass(frozen=True)
class CheckReport:
    """Theorem 1's margins and the hover poles of a controller for one output.

    Attributes
    ----------
    output : str
        ``"attitude"`` or ``"torque"``.
    inner_bandwidth_rad_s : float
        ω_i of the first-order attitude loop (attitude output), rad/s.
    margin1 : float
        Smallest eigenvalue of the symmetric part of K_r1 − mΛ1, N/(m/s).
    margin2 : float
        Smallest eigenvalue of the symmetric part of K_r2 − J(η)Λ2 over the envelope, N·m/(rad/s).
    margin2_at_rad : tuple of float
        (θ, φ) of ``margin2``, rad.
    envelope_max_tilt_rad : float
        The envelope's |θ|, |φ| bound, rad.
    loops : tuple of LoopPoles
    notes : tuple of str
        What zero gains disable, and how the rate source was linearized.
    as_flown : AsFlown or None
        The output sampled and late, when a control rate was given.
    """

    output: str
    inner_bandwidth_rad_s: float
    margin1: float
    margin2: float
    margin2_at_rad: tuple[float, float]
    envelope_max_tilt_rad: float
    loops: tuple[LoopPoles, ...]
    notes: tuple[str, ...]
    as_flown: AsFlown | None = None

    @property
    def theorem1_holds(self) -> bool:
        return self.margin1 > 0.0 and self.margin2 > 0.0

    @property
    def unstable_loop(self) -> LoopPoles | None:
        """The first flown loop with a pole in the closed right half plane, or None."""
        return next((lp for lp in self.loops if lp.flies and not lp.stable), None)

    @property
    def ok(self) -> bool:
        """Theorem 1 holds, every loop the output flies is stable, and so is the sampled, late loop (if checked)."""
        flown = self.as_flown is None or self.as_flown.loop.stable
        return self.theorem1_holds and self.unstable_loop is None and flown

    def verdict(self) -> str:
        """One line: stable, or what fails (the loop and its pole)."""
        bad = self.unstable_loop
        if bad is not None:
            return (f"UNSTABLE: the {bad.name} linearized at hover has a pole at {format_pole(bad.slowest)} 1/s "
                    f"({self.output} output{self._inner()})")
        if self.as_flown is not None and not self.as_flown.loop.stable:
            lp = self.as_flown.loop
            return (f"UNSTABLE as flown: sampled at {lp.rate_hz:g} Hz with the loop {lp.delay_s * 1000:.3g} ms late, "
                    f"the {self.output} output's one-sample map has spectral radius {lp.spectral_radius:.4f} >= 1 "
                    f"(through {self.as_flown.inner})")
        if not self.theorem1_holds:
            which = "K_r1 - m*Lambda1" if self.margin1 <= 0.0 else "K_r2 - J(eta)*Lambda2"
            return f"FAILS Theorem 1: {which} is not positive definite (the linearized loops are stable)"
        slowest = max(lp.slowest.real for lp in self.loops if lp.flies)
        return (f"OK: Theorem 1 holds and the {self.output} output is stable at hover{self._inner()}, "
                f"slowest pole {slowest:.3g} 1/s")

    def _inner(self) -> str:
        return f", inner loop {self.inner_bandwidth_rad_s:g} rad/s" if self.output == "attitude" else ""

    def lines(self) -> list[str]:
        """The report, one item per line (the verdict last)."""
        out = [f"Theorem 1: K_r1 - m*Lambda1 smallest eigenvalue {self.margin1:.4g} N/(m/s) "
               f"({'> 0' if self.margin1 > 0 else 'NOT > 0'})",
               f"Theorem 1: K_r2 - J(eta)*Lambda2 smallest eigenvalue {self.margin2:.4g} N*m/(rad/s) over "
               f"|theta|, |phi| <= {self.envelope_max_tilt_rad:g} rad, at theta={self.margin2_at_rad[0]:.2f}, "
               f"phi={self.margin2_at_rad[1]:.2f} rad ({'> 0' if self.margin2 > 0 else 'NOT > 0'})"]
        for lp in self.loops:
            tag = "" if lp.flies else " (not flown with this output)"
            neutral = (f" (and {lp.neutral} neutral: equilibria an integral and a network output share)"
                       if lp.neutral else "")
            out.append(f"{lp.name}{tag}: {'stable' if lp.stable else 'UNSTABLE'}, poles (1/s): "
                       + ", ".join(format_pole(p) for p in _distinct(lp.poles)) + neutral)
        if self.as_flown is not None:
            out.append(self.as_flown.line())
        out.extend(f"note: {n}" for n in self.notes)
        out.append(self.verdict())
        return out


def format_pole(p: complex) -> str:
    """``-1.71``, ``+0.168+6.91j``: a pole to three significant digits."""
    if abs(p.imag) < 1e-9 * max(1.0, abs(p.real)):
        return f"{p.real:+.3g}"
    return f"{p.real:+.3g}{p.imag:+.3g}j"


def _distinct(poles: np.ndarray) -> list[complex]:
    """The poles with repeats (to 4 digits) listed once, conjugate pairs by their upper member."""
    seen: list[complex] = []
    for p in poles:
        p = complex(p)
        if p.imag < -1e-9:
            continue
        if not any(abs(p - q) <= 1e-4 * max(1.0, abs(q)) for q in seen):
            seen.append(p)
    return seen


def _sorted_eigenvalues(A: np.ndarray) -> np.ndarray:
    ev = np.linalg.eigvals(A) if A.size else np.zeros(0, dtype=complex)
    return ev[np.argsort(-ev.real, kind="stable")]


def _poles_and_neutral(A: np.ndarray) -> tuple[np.ndarray, int]:
    """The eigenvalues of ``A`` without its semisimple zero ones, and how many those were.

    A zero eigenvalue with as many independent eigenvectors as its multiplicity is a family of equilibria (an
    integral and a network output that hold the same steady force between them), not a drift; a defective one
    (a Jordan block: drift) stays among the poles.
    """
    ev = _sorted_eigenvalues(A)
    if not A.size:
        return ev, 0
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    zero = np.abs(ev) < 1e-8 * scale
    n_zero = int(np.count_nonzero(zero))
    if n_zero == 0:
        return ev, 0
    nullity = int(np.count_nonzero(np.linalg.svd(A, compute_uv=False) < 1e-8 * scale))
    if nullity != n_zero:
        return ev, 0
    return ev[~zero], n_zero


def linearizable(law: LawParams) -> LawParams:
    """The law as linearized: with the listing's backward difference (a function of the call history, not of the
    state), paper mode with the analytic η̇_d; every gain kept."""
    if uses_backward_difference(law):
        return law._replace(mode=MODE_PAPER, rate_source=RATE_ANALYTIC)
    return law


def nominal_plant(ctrl: ControllerConfig) -> PaperPlantParams:
    """The rigid body the controller assumes: its m, g and Σ, no uncertainty terms, the textbook Coriolis matrix."""
    p = ctrl.law
    return PaperPlantParams(p.mass_kg, p.gravity_m_s2, np.asarray(ctrl.sigma_kg_m2, dtype=float), 0.0, 0.0,
                            CORIOLIS_CHRISTOFFEL)


def _range_basis(gain: np.ndarray) -> np.ndarray:
    """Orthonormal basis (3, k) of the range of a symmetric positive semidefinite gain (k = its rank)."""
    eig, vec = np.linalg.eigh(gain)
    return vec[:, eig > 1e-12 * max(1.0, float(np.max(np.abs(eig))))]


class _Coordinates:
    """The loop's minimal coordinates ``s`` and the maps to and from the packed ``(x (12), z)`` (``xz = E s``,
    ``s = Π xz``).

    An integral ∫r enters the law only through ``K_i ∫r``, so only its components in the range of K_i are states
    (a zero K_i: none). A network's Ŵ (L×3) enters, to first order about Ŵ = 0, only through ``y = Ŵᵀμ₀`` (μ₀ the
    hidden layer at hover), and its law moves Ŵ only along ``F μ₀``: the state is y, three per learning network.
    The dropped directions are constant and act on nothing (the zero eigenvalues they would add say nothing about
    stability).
    """

    def __init__(self, law: LawParams, plant_states: range, integrals: tuple[bool, bool], networks: tuple[bool, bool],
                 command_filter: bool, observer: bool = False) -> None:
        L = int(law.v1.shape[1])
        o_i1, o_i2, o_w1, o_w2, o_f = law_offsets(L)
        n_full = STATE_SIZE + state_size(L)
        cols: list[np.ndarray] = []
        rows: list[np.ndarray] = []

        def add(col: np.ndarray, row: np.ndarray) -> None:
            cols.append(col)
            rows.append(row)

        for i in plant_states:
            e = np.zeros(n_full)
            e[i] = 1.0
            add(e, e)
        for on, off, gain in ((integrals[0], o_i1, law.k_i1), (integrals[1], o_i2, law.k_i2)):
            if on:
                U = _range_basis(gain)
                for k in range(U.shape[1]):
                    e = np.zeros(n_full)
                    e[STATE_SIZE + off : STATE_SIZE + off + 3] = U[:, k]
                    add(e, e)
        mu0s = (hidden_layer(law.v1, np.zeros(NN1_INPUTS)), hidden_layer(law.v2, np.zeros(NN2_INPUTS)))
        for on, off, gain, mu0 in ((networks[0], o_w1, law.gain1, mu0s[0]), (networks[1], o_w2, law.gain2, mu0s[1])):
            f_mu = gain @ mu0
            c = float(mu0 @ f_mu)
            if on and c > 0.0:
                for j in range(3):
                    col, row = np.zeros(n_full), np.zeros(n_full)
                    col[STATE_SIZE + off + j * L : STATE_SIZE + off + (j + 1) * L] = f_mu / c
                    row[STATE_SIZE + off + j * L : STATE_SIZE + off + (j + 1) * L] = mu0
                    add(col, row)
        if command_filter:
            for i in range(6):
                e = np.zeros(n_full)
                e[STATE_SIZE + o_f + i] = 1.0
                add(e, e)
        if observer:
            for i in range(6):
                e = np.zeros(n_full)
                e[STATE_SIZE + observer_offset(L) + i] = 1.0
                add(e, e)
        self.E = np.column_stack(cols)
        self.P = np.vstack(rows)

    def poles(self, derivative: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, int]:
        """Eigenvalues of the Jacobian at zero of ``derivative(xz) -> xz_dot`` in these coordinates (1/s), and the
        number of neutral directions left out (``_poles_and_neutral``)."""
        n = self.E.shape[1]
        A = np.empty((n, n))
        for j in range(n):
            d = self.E[:, j] * _H
            A[:, j] = self.P @ (derivative(d) - derivative(-d)) / (2.0 * _H)
        return _poles_and_neutral(A)


def _learns(gain: np.ndarray) -> bool:
    return bool(np.any(gain != 0.0))


def _network1_rate(law: LawParams, z: np.ndarray, mu1: np.ndarray, r1: np.ndarray, L: int) -> np.ndarray:
    """dŴ1/dt of law (35) (packed, the whole controller state's length), with ‖r‖ = ‖r1‖."""
    o_w1 = law_offsets(L)[2]
    out = np.zeros(z.shape[0])
    tuning_law(law.gain1, mu1, r1, z, o_w1, law.kappa / law.weight_scale1, float(np.linalg.norm(r1)), out, o_w1)
    return out


def position_loop_poles(law: LawParams) -> tuple[np.ndarray, int]:
    """Poles (1/s) of the position loop with the law's F̂_d applied exactly: states ζ, ζ̇, ∫r1 (and network 1)."""
    L = int(law.v1.shape[1])
    ref = np.zeros(12)
    m, g = law.mass_kg, law.gravity_m_s2
    coords = _Coordinates(law, range(6), (True, False), (_learns(law.gain1), False), False)

    def derivative(xz: np.ndarray) -> np.ndarray:
        x, z = xz[:STATE_SIZE], xz[STATE_SIZE:]
        F, _, r1, mu1, _ = position_loop(x, ref, z, law)
        d = np.zeros_like(xz)
        d[0:3] = x[3:6]
        d[3:6] = F / m
        d[5] -= g
        d[STATE_SIZE:] = _network1_rate(law, z, mu1, r1, L)
        d[STATE_SIZE : STATE_SIZE + 3] = r1
        return d

    return coords.poles(derivative)


def attitude_loop_poles(law: LawParams, sigma_kg_m2: np.ndarray) -> tuple[np.ndarray, int]:
    """Poles (1/s) of ``J₀ η̈ = τ``, ``τ = K_r2 r2 + K_i2 ∫r2``, ``r2 = ė2 + Λ2 e2``, with η_d held at 0 and network 2
    at Ŵ2 = 0 (states η, η̇ and ∫r2 in the range of K_i2; angle order ψ, θ, φ)."""
    J0 = controller_inertia(np.zeros(3), np.asarray(sigma_kg_m2, dtype=float))
    Jinv = np.linalg.inv(J0)
    U = _range_basis(law.k_i2)
    k = U.shape[1]
    Z, I3 = np.zeros((3, 3)), np.eye(3)
    # e2 = −η, r2 = −η̇ − Λ2 η, τ = K_r2 r2 + K_i2 U s with s = Uᵀ ∫r2
    A = np.block([
        [Z, I3, np.zeros((3, k))],
        [-Jinv @ law.k_r2 @ law.lambda2, -Jinv @ law.k_r2, Jinv @ law.k_i2 @ U],
        [-U.T @ law.lambda2, -U.T, np.zeros((k, k))],
    ])
    return _poles_and_neutral(A)


def torque_output_poles(law: LawParams, plant: PaperPlantParams) -> tuple[np.ndarray, int]:
    """Poles (1/s) of the whole law on ``plant`` (torque output): the plant, both integrals, both networks and,
    with those rate sources, the command filter or the velocity observer."""
    law = linearizable(law)
    coords = _Coordinates(law, range(STATE_SIZE), (True, True), (_learns(law.gain1), _learns(law.gain2)),
                          law.mode == MODE_PAPER and law.rate_source == RATE_COMMAND_FILTER,
                          law.mode == MODE_PAPER and law.rate_source == RATE_OBSERVER)
    params = (plant, law, _HOVER_SEGMENT, np.zeros(MEMORY_SIZE), np.zeros(2))
    return coords.poles(lambda xz: closed_loop_derivative(0.0, xz, params))


def attitude_output_poles(law: LawParams, inner_bandwidth_rad_s: float) -> tuple[np.ndarray, int]:
    """Poles (1/s) of the law's attitude setpoint flown by a first-order attitude loop of ``inner_bandwidth_rad_s``:
    states ζ, ζ̇, η, ∫r1 (and network 1); thrust ``u_d`` along the actual thrust axis."""
    if not (math.isfinite(inner_bandwidth_rad_s) and inner_bandwidth_rad_s > 0.0):
        raise ValueError(f"the inner-loop bandwidth must be finite and > 0 rad/s, got {inner_bandwidth_rad_s:g}")
    L = int(law.v1.shape[1])
    coords = _Coordinates(law, range(9), (True, False), (_learns(law.gain1), False), False)
    return coords.poles(lambda xz: _attitude_output_derivative(law, inner_bandwidth_rad_s, xz, L))


@dataclass(frozen=True)
class InnerLoop:
    """The vehicle's attitude loop linearized at hover: per FRD axis, a linear system from the angle setpoint to the
    angle, ``x' = A x + b η_d`` with the angle first in ``x``; and how late the collective thrust follows.

    Attributes
    ----------
    name : str
        What it models, for reports.
    channels : tuple of (ndarray (n, n), ndarray (n,))
        ``(A, b)`` for roll, pitch and yaw (FRD x, y, z; the paper frame's φ, θ, ψ), states in SI units.
    thrust_time_constant_s : float
        First-order lag of the collective thrust, s (0: at once).
    """

    name: str
    channels: tuple[tuple[np.ndarray, np.ndarray], ...]
    thrust_time_constant_s: float = 0.0

    @staticmethod
    def first_order(bandwidth_rad_s: float) -> InnerLoop:
        """``η̇ = ω_i (η_d − η)`` on every angle, the thrust at once."""
        if not (math.isfinite(bandwidth_rad_s) and bandwidth_rad_s > 0.0):
            raise ValueError(f"bandwidth_rad_s must be finite and > 0, got {bandwidth_rad_s:g}")
        w = float(bandwidth_rad_s)
        one = (np.array([[-w]]), np.array([w]))
        return InnerLoop(f"first order at {w:g} rad/s", (one, one, one))

    @property
    def extra_states(self) -> int:
        """States beyond the three angles (rates, torques, integrals, filters, the thrust)."""
        return sum(a.shape[0] - 1 for a, _ in self.channels) + (1 if self.thrust_time_constant_s > 0.0 else 0)


def px4_attitude_cascade(attitude_p: np.ndarray, rate_p: np.ndarray, rate_i: np.ndarray, rate_d: np.ndarray,
                         rate_ff: np.ndarray, unit_torque_nm: np.ndarray, inertia_kg_m2: np.ndarray,
                         motor_time_constant_s: float, angular_drag_nm_s: np.ndarray | None = None,
                         dgyro_cutoff_hz: float = 30.0, rate_loop_dt_s: float = 0.0,
                         name: str = "PX4's attitude and rate loops") -> InnerLoop:
    """PX4's cascade per FRD axis, linear at hover (:class:`InnerLoop`): the attitude P (MC_*_P: rate setpoint
    ``P_a (η_d − η)``), the rate PID on normalized torque (``P e + ∫ I e − D ω̇_f + FF ω_sp``, the gains already
    times MC_*RATE_K, ω̇_f the rate's derivative low-passed at ``dgyro_cutoff_hz``), the torque ``unit_torque_nm``
    per unit of normalized torque through first-order motors, and the body ``J ω̇ = τ − c ω``.

    States per axis: the angle (rad), the rate (rad/s), the motors' torque (N·m), the rate integral (normalized)
    and the filtered rate derivative (rad/s²). The rate loop's sampling (``rate_loop_dt_s``: its output held over a
    step and its derivative a backward difference, about one step late in all) is added to the motors' lag; the
    rate and integral limits, the allocator's saturation and the thrust curve are not in a linear model.
    """
    vecs = [np.broadcast_to(np.asarray(v, dtype=float), (3,))
            for v in (attitude_p, rate_p, rate_i, rate_d, rate_ff, unit_torque_nm, inertia_kg_m2,
                      np.zeros(3) if angular_drag_nm_s is None else angular_drag_nm_s)]
    tau = float(motor_time_constant_s) + float(rate_loop_dt_s)
    if not (math.isfinite(tau) and tau > 0.0):
        raise ValueError(f"the motors' time constant plus the rate loop's step must be > 0 s, got {tau:g}")
    wc = 2.0 * math.pi * float(dgyro_cutoff_hz)
    channels = []
    for k in range(3):
        pa, kp, ki, kd, ff, unit, j, c = (float(v[k]) for v in vecs)
        if not (j > 0.0 and unit > 0.0):
            raise ValueError(f"axis {k}: inertia and torque per unit command must be > 0")
        # x = (angle, rate, torque, integral, filtered derivative); the normalized command
        # n = -(kp + ff) pa angle - kp rate + integral - kd deriv + (kp + ff) pa setpoint
        n_row = np.array([-(kp + ff) * pa, -kp, 0.0, 1.0, -kd])
        a = np.zeros((5, 5))
        a[0, 1] = 1.0
        a[1, 1], a[1, 2] = -c / j, 1.0 / j
        a[2] = unit / tau * n_row
        a[2, 2] -= 1.0 / tau
        a[3] = ki * np.array([-pa, -1.0, 0.0, 0.0, 0.0])
        a[4] = wc * np.array([0.0, -c / j, 1.0 / j, 0.0, -1.0])
        b = np.array([0.0, 0.0, unit / tau * (kp + ff) * pa, ki * pa, 0.0])
        channels.append((a, b))
    return InnerLoop(name, tuple(channels), tau)



@dataclass(frozen=True)
class SampledLoop:
    """The attitude output as it is flown, linearized at hover: the law sampled at ``rate_hz`` on a state
    ``delay_s`` late, its setpoint held between samples, through a first-order attitude loop, on a vehicle
    ``mass_factor`` times the mass the law is told.

    Attributes
    ----------
    rate_hz, delay_s, mass_factor : float
    eigenvalues : ndarray, complex
        Of the one-sample map (stable: every modulus below 1), largest modulus first; the neutral directions of the
        continuous loop (an integral and a network output sharing one force) are left out.
    """

    rate_hz: float
    delay_s: float
    mass_factor: float
    eigenvalues: np.ndarray

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(self.eigenvalues[0])) if self.eigenvalues.size else 0.0

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0 - 1e-9

    @property
    def slowest_rad_s(self) -> complex:
        """The largest-modulus eigenvalue as a continuous pole, ``log(λ) · rate_hz`` (1/s)."""
        return complex(np.log(complex(self.eigenvalues[0])) * self.rate_hz) if self.eigenvalues.size else 0j


def sampled_attitude_output(law: LawParams, inner: InnerLoop, rate_hz: float, delay_s: float = 0.0,
                            mass_factor: float = 1.0) -> SampledLoop:
    """The attitude output's loop as flown (:class:`SampledLoop`): the plant and the vehicle's attitude loop
    ``inner`` (:class:`InnerLoop`: first order, as ``attitude_output_poles`` has it, or PX4's cascade), discretized
    exactly over one period ``1/rate_hz``; the law's integral and network states advanced by forward Euler with the
    previous sample's derivative, as ``controller_step`` does; the whole loop delay ``delay_s`` (estimator, link
    and compute: in a loop of identical channels it does not matter on which side it sits) as whole samples on the
    state the law sees (position, velocity, angles) and the remainder on the setpoint. The vehicle weighs
    ``mass_factor`` times the told mass: the law holds it with its integral, about which it is linearized."""
    _check_sampling(rate_hz, delay_s, mass_factor)
    L = int(law.v1.shape[1])
    o_i1 = law_offsets(L)[0]
    m, g = law.mass_kg, law.gravity_m_s2
    coords = _Coordinates(law, range(9), (True, False), (_learns(law.gain1), False), False)
    n_p, n = 9, coords.E.shape[1]  # the states the law sees (ζ, ζ̇, η); the loop's coordinates
    # the equilibrium: the integral holds the weight the told mass leaves out
    xz0 = np.zeros(coords.E.shape[0])
    xz0[STATE_SIZE + o_i1 : STATE_SIZE + o_i1 + 3] = np.linalg.solve(
        np.asarray(law.k_i1, dtype=float), np.array([0.0, 0.0, (mass_factor - 1.0) * m * g]))

    def law_at(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        setpoint, d = _attitude_output_law(law, xz0 + coords.E @ s, L)
        return setpoint, (coords.P @ d)[n_p:]

    u0 = law_at(np.zeros(n))[0][0]
    G, K = _law_jacobians(law_at, n)  # setpoint (u, θ_d, φ_d) and controller state derivative per state
    A, B = _flown_plant(inner, u0, mass_factor * m, g)
    eig = _sampled_eigenvalues(A, B, G, K, n_p, rate_hz, delay_s)
    # the continuous loop's neutral directions (an integral and a network output sharing a force) stay at 1; they
    # are the law's own, the same through any attitude loop
    _, neutral = coords.poles(lambda xz: _attitude_output_derivative(law, _ANY_BANDWIDTH_RAD_S, xz, L))
    return SampledLoop(float(rate_hz), float(delay_s), float(mass_factor), _without_neutral(eig, neutral))


def sampled_torque_output(law: LawParams, plant: PaperPlantParams, rate_hz: float, delay_s: float = 0.0,
                          mass_factor: float = 1.0) -> SampledLoop:
    """The torque output's loop as flown (:class:`SampledLoop`): the whole law on ``plant`` (the paper's equations,
    linearized at hover) sampled at ``rate_hz``, its thrust and torques held between samples, the loop ``delay_s``
    late, on a plant ``mass_factor`` times ``plant``'s mass (the law is told its own), as
    ``sampled_attitude_output`` has it for the attitude output. Motors that lag are not in it."""
    _check_sampling(rate_hz, delay_s, mass_factor)
    law = linearizable(law)
    L = int(law.v1.shape[1])
    o_i1 = law_offsets(L)[0]
    m, g = law.mass_kg, law.gravity_m_s2
    coords = _Coordinates(law, range(STATE_SIZE), (True, True), (_learns(law.gain1), _learns(law.gain2)),
                          law.mode == MODE_PAPER and law.rate_source == RATE_COMMAND_FILTER,
                          law.mode == MODE_PAPER and law.rate_source == RATE_OBSERVER)
    n_p, n = STATE_SIZE, coords.E.shape[1]
    flown = plant._replace(mass_kg=float(plant.mass_kg) * mass_factor)
    xz0 = np.zeros(coords.E.shape[0])
    xz0[STATE_SIZE + o_i1 : STATE_SIZE + o_i1 + 3] = np.linalg.solve(
        np.asarray(law.k_i1, dtype=float), np.array([0.0, 0.0, (flown.mass_kg - m) * g]))
    ref = np.zeros(SAMPLE_SIZE)
    ref[:12] = min_jerk_sample(_HOVER_SEGMENT, 0.0)

    def law_at(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xz = xz0 + coords.E @ s
        out, z_dot = np.empty(OUTPUT_SIZE), np.empty(xz.shape[0] - STATE_SIZE)
        status = evaluate(0.0, xz[:STATE_SIZE], ref, 0.0, xz[STATE_SIZE:], np.zeros(MEMORY_SIZE), law, out, z_dot,
                          True)
        if status != 0:
            raise ValueError(f"the law cannot be evaluated at hover (status {status})")
        d = np.zeros_like(xz)
        d[STATE_SIZE:] = z_dot
        return np.concatenate(([out[OUT_U]], out[OUT_TAU : OUT_TAU + 3])), (coords.P @ d)[n_p:]

    v0 = law_at(np.zeros(n))[0]
    G, K = _law_jacobians(law_at, n)  # thrust and torques, and controller state derivative, per state
    A = np.empty((n_p, n_p))
    B = np.empty((n_p, 4))
    x0 = np.zeros(n_p)
    for j in range(n_p):
        e = np.zeros(n_p)
        e[j] = _H
        A[:, j] = (plant_derivative(x0 + e, v0[0], v0[1:], flown) - plant_derivative(x0 - e, v0[0], v0[1:], flown)) / (
            2.0 * _H)
    for j in range(4):
        e = np.zeros(4)
        e[j] = _H
        vp, vm = v0 + e, v0 - e
        B[:, j] = (plant_derivative(x0, vp[0], vp[1:], flown) - plant_derivative(x0, vm[0], vm[1:], flown)) / (2.0 * _H)
    eig = _sampled_eigenvalues(A, B, G, K, n_p, rate_hz, delay_s)
    params = (plant._replace(mass_kg=float(m)), law, _HOVER_SEGMENT, np.zeros(MEMORY_SIZE), np.zeros(2))
    _, neutral = coords.poles(lambda xz: closed_loop_derivative(0.0, xz, params))
    return SampledLoop(float(rate_hz), float(delay_s), float(mass_factor), _without_neutral(eig, neutral))


_HOVER_SEGMENT = np.zeros(9)  # a minimum-jerk segment packed (start, end, t0, tf, yaw): hover at the origin


def _check_sampling(rate_hz: float, delay_s: float, mass_factor: float) -> None:
    for name, value in (("rate_hz", rate_hz), ("mass_factor", mass_factor)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be finite and > 0, got {value:g}")
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise ValueError(f"delay_s must be finite and >= 0 s, got {delay_s:g}")


def _without_neutral(eig: np.ndarray, neutral: int) -> np.ndarray:
    """The one-sample map's eigenvalues, largest modulus first, without the ``neutral`` ones nearest 1 (the
    continuous loop's neutral directions stay at 1)."""
    eig = eig[np.argsort(-np.abs(eig))]
    if neutral:
        eig = np.delete(eig, np.argsort(np.abs(eig - 1.0))[:neutral])
    return eig


def _sampled_eigenvalues(A: np.ndarray, B: np.ndarray, G: np.ndarray, K: np.ndarray, n_p: int, rate_hz: float,
                         delay_s: float) -> np.ndarray:
    """Eigenvalues of the one-sample map of a sampled loop: the plant ``x' = A x + B v`` (its first ``n_p`` states
    are what the law sees), the law's output ``v = G (y, c)`` held over a period, its states ``c`` advanced by
    forward Euler with ``c' = K (y, c)``, and the whole delay ``delay_s`` as whole samples on ``y`` and the
    remainder on ``v``."""
    from scipy.linalg import expm  # here: the service's start-up check (no control rate) does not load scipy

    n_x, n_v = A.shape[0], B.shape[1]
    n_c = K.shape[0]
    T = 1.0 / rate_hz
    steps = int(math.floor(delay_s / T + 1e-9))
    frac = delay_s - steps * T  # the setpoint acts this long after its sample's period starts

    def hold(duration: float) -> tuple[np.ndarray, np.ndarray]:
        """exp(A d) and ∫_0^d exp(A s) ds B."""
        M = np.zeros((n_x + n_v, n_x + n_v))
        M[:n_x, :n_x], M[:n_x, n_x:] = A * duration, B * duration
        E = expm(M)
        return E[:n_x, :n_x], E[:n_x, n_x:]

    Phi, _ = hold(T)
    Phi_late, Gam_late = hold(T - frac)  # the part of the period the new setpoint acts
    _, Gam_early = hold(frac)
    Gam0, Gam1 = Gam_late, Phi_late @ Gam_early  # v_k over the period's end, v_{k−1} over its start
    # the one-sample map on [x_k, c_k, v_{k-1}, y_{k-1}, ..., y_{k-steps}]; y_k = x_k[:n_p], the law sees y_{k-steps}
    size = n_x + n_c + n_v + steps * n_p
    M = np.zeros((size, size))
    i_c, i_v, i_buf = n_x, n_x + n_c, n_x + n_c + n_v

    def y_cols(k: int) -> slice:
        return slice(0, n_p) if k == 0 else slice(i_buf + (k - 1) * n_p, i_buf + k * n_p)

    y = y_cols(steps)
    Gp, Gc, Kp, Kc = G[:, :n_p], G[:, n_p:], K[:, :n_p], K[:, n_p:]
    # v_k = Gp y_k + Gc c_k
    M[0:n_x, 0:n_x] += Phi
    M[0:n_x, y] += Gam0 @ Gp
    M[0:n_x, i_c:i_v] += Gam0 @ Gc
    M[0:n_x, i_v:i_buf] += Gam1
    M[i_c:i_v, i_c:i_v] += np.eye(n_c) + T * Kc
    M[i_c:i_v, y] += T * Kp
    M[i_v:i_buf, y] += Gp
    M[i_v:i_buf, i_c:i_v] += Gc
    for k in range(1, steps + 1):
        M[y_cols(k), y_cols(k - 1)] += np.eye(n_p)
    return np.linalg.eigvals(M)


def _law_jacobians(law_at: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                   n: int) -> tuple[np.ndarray, np.ndarray]:
    """Central differences at zero of ``law_at(s) -> (output, controller state derivative)`` over ``n``
    coordinates: ``(G, K)``, one column per coordinate."""
    v0, c0 = law_at(np.zeros(n))
    G = np.empty((v0.shape[0], n))
    K = np.empty((c0.shape[0], n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = _H
        (vp, cp), (vm, cm) = law_at(e), law_at(-e)
        G[:, j] = (vp - vm) / (2.0 * _H)
        K[:, j] = (cp - cm) / (2.0 * _H)
    return G, K


_ANY_BANDWIDTH_RAD_S = 5.0
_PAPER_ANGLE_AXIS = (2, 1, 0)  # η = (ψ, θ, φ) of the paper frame: yaw, pitch and roll of FRD


def _flown_plant(inner: InnerLoop, u0_n: float, mass_kg: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the plant the attitude output flies, linear at hover: ``x = (ζ, ζ̇, η, the inner loop's other
    states, the thrust if it lags)``, ``v = (u, θ_d, φ_d)`` (ψ_d held at 0)."""
    n_x = 9 + inner.extra_states
    A = np.zeros((n_x, n_x))
    B = np.zeros((n_x, 3))

    def accel(eta: np.ndarray, u: float) -> np.ndarray:
        thrust_dir = ned_to_paper(thrust_axis_ned(quat_from_paper_angles(eta.copy())))
        return u * thrust_dir / mass_kg - np.array([0.0, 0.0, g])

    A[0:3, 3:6] = np.eye(3)
    for j in range(3):
        e = np.zeros(3)
        e[j] = _H
        A[3:6, 6 + j] = (accel(e, u0_n) - accel(-e, u0_n)) / (2.0 * _H)
    du = (accel(np.zeros(3), u0_n + _H) - accel(np.zeros(3), u0_n - _H)) / (2.0 * _H)
    nxt = 9
    for j, axis in enumerate(_PAPER_ANGLE_AXIS):
        a, b = inner.channels[axis]
        idx = [6 + j, *range(nxt, nxt + a.shape[0] - 1)]
        nxt += a.shape[0] - 1
        A[np.ix_(idx, idx)] = a
        if j > 0:  # θ_d is v[1], φ_d v[2]
            B[idx, j] = b
    if inner.thrust_time_constant_s > 0.0:
        A[3:6, nxt] = du
        A[nxt, nxt] = -1.0 / inner.thrust_time_constant_s
        B[nxt, 0] = 1.0 / inner.thrust_time_constant_s
    else:
        B[3:6, 0] = du
    return A, B


@dataclass(frozen=True)
class FlownLoop:
    """A law's loop as it is flown, for any delay and vehicle mass: the attitude output through ``inner``
    (:func:`sampled_attitude_output`) or the torque output on ``plant`` (:func:`sampled_torque_output`), the law
    sampled at ``rate_hz``.

    Attributes
    ----------
    law : LawParams
    rate_hz : float
    inner : InnerLoop or None
        The vehicle's attitude loop (attitude output).
    plant : PaperPlantParams or None
        The plant the torques drive (torque output), at the told mass.
    """

    law: LawParams
    rate_hz: float
    inner: InnerLoop | None = None
    plant: PaperPlantParams | None = None

    def __post_init__(self) -> None:
        if (self.inner is None) == (self.plant is None):
            raise ValueError("a flown loop has an inner loop (attitude output) or a plant (torque output), not both")

    @property
    def output(self) -> str:
        return "attitude" if self.inner is not None else "torque"

    @property
    def through(self) -> str:
        """What the output flies through, for reports."""
        return self.inner.name if self.inner is not None else "the paper's plant at hover"

    def at(self, delay_s: float = 0.0, mass_factor: float = 1.0) -> SampledLoop:
        """The loop ``delay_s`` late on a vehicle ``mass_factor`` times the told mass."""
        if self.inner is not None:
            return sampled_attitude_output(self.law, self.inner, self.rate_hz, delay_s, mass_factor)
        assert self.plant is not None
        return sampled_torque_output(self.law, self.plant, self.rate_hz, delay_s, mass_factor)

    def delay_margin_s(self, delay_s: float = 0.0, mass_factor: float = 1.0, max_s: float = 0.5) -> float:
        """How much more loop delay than ``delay_s`` it stays stable with (s; 0 when it is not stable as it is,
        ``max_s`` when it still is at that much more), to a tenth of a sample."""
        def stable(extra: float) -> bool:
            return self.at(delay_s + extra, mass_factor).stable

        if not stable(0.0):
            return 0.0
        if stable(max_s):
            return max_s
        lo, hi = 0.0, max_s
        step = 0.1 / self.rate_hz
        # the first unstable delay on a grid of a quarter sample, then bisection
        grid = np.arange(step * 2.5, max_s, step * 2.5)
        for d in grid:
            if not stable(float(d)):
                hi = float(d)
                break
            lo = float(d)
        while hi - lo > step:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        return lo

    def mass_range(self, delay_s: float = 0.0, lightest: float = 0.3, heaviest: float = 3.0) -> tuple[float, float]:
        """The lightest and heaviest vehicle, as multiples of the told mass, it is stable on (to 1 %;
        ``lightest``/``heaviest`` when stable there, NaN when not stable at the told mass)."""
        def stable(k: float) -> bool:
            return self.at(delay_s, k).stable

        if not stable(1.0):
            return math.nan, math.nan

        def edge(lo: float, hi: float) -> float:  # stable at lo, look towards hi
            if stable(hi):
                return hi
            while abs(hi - lo) > 0.01:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if stable(mid) else (lo, mid)
            return lo

        return edge(1.0, lightest), edge(1.0, heaviest)


def _attitude_output_law(law: LawParams, xz: np.ndarray, L: int) -> tuple[np.ndarray, np.ndarray]:
    """The law's attitude setpoint ``(u, θ_d, φ_d)`` at ``xz`` and the derivative of its states (∫r1 and network 1;
    zero on the plant's)."""
    x, z = xz[:STATE_SIZE], xz[STATE_SIZE:]
    F, _, r1, mu1, _ = position_loop(x, np.zeros(12), z, law)
    u, th_d, phi_d, _ = inverse_kinematics(F, 0.0, law.min_vertical_force_n)
    d = np.zeros_like(xz)
    d[STATE_SIZE:] = _network1_rate(law, z, mu1, r1, L)
    d[STATE_SIZE : STATE_SIZE + 3] = r1
    return np.array([u, th_d, phi_d]), d


def _attitude_output_derivative(law: LawParams, w: float, xz: np.ndarray, L: int) -> np.ndarray:
    (u, th_d, phi_d), d = _attitude_output_law(law, xz, L)
    x = xz[:STATE_SIZE]
    thrust_dir = ned_to_paper(thrust_axis_ned(quat_from_paper_angles(x[6:9].copy())))
    d[0:3] = x[3:6]
    d[3:6] = u * thrust_dir / law.mass_kg
    d[5] -= law.gravity_m_s2
    d[6:9] = w * (np.array([0.0, th_d, phi_d]) - x[6:9])
    return d


def check_controller(ctrl: ControllerConfig, output: str = "torque",
                     inner_bandwidth_rad_s: float = DEFAULT_INNER_BANDWIDTH_RAD_S,
                     plant: PaperPlantParams | None = None, control_rate_hz: float | None = None,
                     loop_delay_s: float = 0.0, inner_loop: InnerLoop | None = None) -> CheckReport:
    """Theorem 1's margins and the hover poles of ``ctrl`` flying ``output``.

    Parameters
    ----------
    ctrl : ControllerConfig
        ``offboard.config.load_controller_config`` (with ``check_theorem=False`` to report a failing set).
    output : {"torque", "attitude"}
        The setpoint the law drives.
    inner_bandwidth_rad_s : float
        Bandwidth of the vehicle's attitude loop, modelled as first order (attitude output), rad/s.
    plant : PaperPlantParams, optional
        The plant of the torque-output loop (default: the controller's nominal rigid body, ``nominal_plant``).
    control_rate_hz : float, optional
        Also check the loop as flown (:class:`AsFlown`, :class:`FlownLoop`), the law sampled at this rate, Hz.
    loop_delay_s : float
        With ``control_rate_hz``: how late the loop acts (the state's delay plus the link and compute), s.
    inner_loop : InnerLoop, optional
        With ``control_rate_hz``: the attitude loop the sampled loop flies through (default: first order at
        ``inner_bandwidth_rad_s``; ``offboard.vehicles.attitude_loop`` gives a vehicle's own PX4 cascade).

    Returns
    -------
    CheckReport
    """
    if output not in ("torque", "attitude"):
        raise ValueError(f"output must be torque or attitude, got {output!r}")
    law = ctrl.law
    m1, m2, where = theorem1_margins(law.k_r1, law.lambda1, law.mass_kg, law.k_r2, law.lambda2, ctrl.sigma_kg_m2,
                                     ctrl.envelope_max_tilt_rad)
    torque = output == "torque"
    loops = [LoopPoles.of("position loop", position_loop_poles(law), True),
             LoopPoles.of("attitude loop", attitude_loop_poles(law, ctrl.sigma_kg_m2), torque)]
    if torque:
        loops.append(LoopPoles.of("torque output", torque_output_poles(law, plant or nominal_plant(ctrl)), True))
    else:
        loops.append(LoopPoles.of("attitude output", attitude_output_poles(law, inner_bandwidth_rad_s), True))
    notes = list(ctrl.switched_off)
    if uses_backward_difference(law) and torque:
        notes.append("the listing's backward-difference e2_dot depends on the call history, not the state: the "
                     "torque loop is linearized in paper mode with the analytic eta_d rate")
    if any(_learns(g) for g in (law.gain1, law.gain2)):
        notes.append("the networks learn from W = 0: each adds its output W^T mu as three states of the loops it is in")
    as_flown = None
    if control_rate_hz is not None:
        law_lin = linearizable(law)
        flown = (FlownLoop(law_lin, control_rate_hz, plant=plant or nominal_plant(ctrl)) if torque else
                 FlownLoop(law_lin, control_rate_hz, inner=inner_loop or InnerLoop.first_order(inner_bandwidth_rad_s)))
        as_flown = AsFlown(flown.at(loop_delay_s), flown.through, flown.delay_margin_s(loop_delay_s),
                           flown.mass_range(loop_delay_s))
    return CheckReport(output, float(inner_bandwidth_rad_s), m1, m2, where, ctrl.envelope_max_tilt_rad,
                       tuple(loops), tuple(notes), as_flown)


def refusal(report: CheckReport, config: str) -> str | None:
    """One line refusing to fly ``report``'s controller when a loop it flies is unstable at hover, or None."""
    bad = report.unstable_loop
    if bad is None:
        return None
    return (f"the {bad.name} of {config} linearized at hover has a pole at {format_pole(bad.slowest)} 1/s (unstable;"
            f" `offboard check {config} --output {report.output}` lists the poles); --force flies it anyway")


__all__ = [
    "DEFAULT_INNER_BANDWIDTH_RAD_S",
    "AsFlown",
    "CheckReport",
    "FlownLoop",
    "InnerLoop",
    "LoopPoles",
    "SampledLoop",
    "attitude_loop_poles",
    "attitude_output_poles",
    "check_controller",
    "format_pole",
    "linearizable",
    "nominal_plant",
    "position_loop_poles",
    "px4_attitude_cascade",
    "refusal",
    "sampled_attitude_output",
    "sampled_torque_output",
    "torque_output_poles",
]
