"""The neuro-adaptive backstepping law, eqs. (6)-(36), as compiled kernels over packed arrays.

Position loop (6)-(13), inverse kinematics (16)-(23), attitude loop (24)-(31) and the tuning laws (35)/(36) are
written once here and shared by the offline replication (``offboard.replicate``) and the online controller
(``offboard.control.controller``). Two modes:

``faithful`` (``MODE_FAITHFUL``)
    The listing as it ran: ``F̂_d`` uses ``- Ŵ1ᵀμ1`` (the listing's sign), and ``ė2`` is a backward difference
    over the previous call's ``e2`` kept in ``memory`` (the listing's globals ``e2old, t0ld, e2dotold``), so it
    depends on how often and at which states the law is called. The inverse kinematics ignores ψ_d, as the
    listing's does (offline only: ``controller.check_flyable`` refuses it for flight with ψ_d ≠ 0). The yaw
    error ``ψ_d − ψ`` is wrapped into [−π, π), which leaves every value the listing produces unchanged.
``paper`` (``MODE_PAPER``)
    The equations as printed: ``F̂_d`` uses ``+ Ŵ1ᵀμ1`` (eq. (13)), and by default ``ė2`` is a function of the
    state, so results converge as the step shrinks. Three sources for it (``rate_source``):

    ``RATE_ANALYTIC`` (default)
        ``ė2 = η̇_d − η̇`` with ``η̇_d = ∂IK/∂F · dF̂_d/dt`` differentiated analytically: ``dF̂_d/dt`` uses the
        reference jerk, the model acceleration ``ζ̈ ≈ (u e(η) − Ŵ1ᵀμ1)/m − g e_z`` (the network's own estimate
        of A_xyz; ``e(η)`` the thrust direction of the measured attitude in the paper frame, i.e. eq. (5)
        rotated by the measured ψ) and ``Ŵ1ᵀ μ̇1``; the two terms that would need ``r2`` or ``η̈`` (an
        algebraic loop), ``dŴ1/dt`` and the ``η̈`` part of ``Ẋ1``, are left out.
    ``RATE_COMMAND_FILTER``
        η_d passes through a second-order command filter (``η_c, η̇_c``; bandwidth ω, damping ζ) and
        ``e2 = η_c − η``, ``ė2 = η̇_c − η̇``. With Section V's gains the position loop is faster than the
        attitude loop, and the filter's lag destabilizes the loop unless ω is large (see docs/seed-notes.md).
    ``RATE_BACKWARD_DIFFERENCE``
        The listing's backward difference of ``e2`` (as in faithful mode) with eq. (13)'s sign: the listing
        with the printed sign, i.e. the Octave reference's ``paper_sign`` variant (``uses_backward_difference``).
    ``RATE_OBSERVER``
        As ``RATE_ANALYTIC``, but ``ζ̈`` in ``dF̂_d/dt`` is the estimate of a velocity observer instead of the model
        acceleration: ``v̂' = a_m + d̂ + 2ω_o (ζ̇ − v̂)``, ``d̂' = ω_o² (ζ̇ − v̂)``, ``ζ̈ ≈ a_m + d̂`` with
        ``a_m = u e(η)/m − g e_z`` (ω_o = ``observer_bandwidth_rad_s``). ``d̂`` is every acceleration the thrust
        does not explain (wind, a mass error, drag, the networks' A_xyz), measured through the velocity: a steady
        unmodelled force no longer biases η̇_d. The controller starts ``v̂`` at the first measured velocity.

Network inputs: ``X1 = (ζ, r1, η, η̇)`` and ``X2 = (η, r1, r2)`` as printed by default. With
``nn_relative_position`` the position input is ``ζ − ζ_d`` instead of ``ζ`` (so the sigmoids do not saturate far
from the origin) and the heading input of both networks ``ψ − ψ_d`` wrapped into [−π, π) instead of the measured ψ
(which jumps by 2π where the heading crosses south); the position input is divided by ``nn_length_m`` and r1 (both
networks) by ``nn_speed_m_s`` (1 and 1: as printed).

Units of the networks: ``weight_scale1`` (kg) and ``weight_scale2`` (kg m²) are the networks' natural units
(1 and 1: absolute, as printed). The tuning laws use ``κ / weight_scale`` for each network, and the weight bound of
each is ``weight_norm_max · weight_scale``; with the configuration's ``learning_rates: normalized`` (F1 = f1·m,
F2 = f2·Ī, ``offboard.config``) the networks then learn an acceleration, whatever the vehicle's mass and inertia.

Packed controller state ``z`` (``state_size(L)``,)::

    z = (∫r1 (3), ∫r2 (3), Ŵ1 (3L, column-major L×3), Ŵ2 (3L), η_c (3), η̇_c (3), v̂ (3), d̂ (3))

(v̂, d̂: the velocity observer of ``RATE_OBSERVER``, m/s and m/s², paper frame; zero and still otherwise.)

Plant state ``x`` (12,) as in ``offboard.dynamics.paper_plant``. All angles rad, forces N, torques N·m
(generalized, on η).

Reference ``ref``: a row in the layout of ``offboard.references.base`` (``sample_many``): position, velocity,
acceleration, jerk (12), then ψ_d and ψ̇_d; the kernels take ψ_d as ``yaw_d`` and ψ̇_d from ``ref[13]``
(``reference_yaw_rate``: 0 for a 12-element ``ref``, the position part only). ψ_d enters the inverse kinematics
and e2; ψ̇_d the desired angle rates (η̇_d = (ψ̇_d, θ̇_d, φ̇_d), with the heading frame turning at ψ̇_d) and the
command filter's start. With a constant ψ_d every number is the same as without it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from offboard._jit import njit
from offboard.control.networks import hidden_layer, network_output, tuning_law
from offboard.mat3 import mm, mtv, mv

MODE_FAITHFUL = 0
MODE_PAPER = 1
MODES = {"faithful": MODE_FAITHFUL, "paper": MODE_PAPER}

RATE_ANALYTIC = 0
RATE_COMMAND_FILTER = 1
RATE_BACKWARD_DIFFERENCE = 2
RATE_OBSERVER = 3
RATE_SOURCES = {"analytic": RATE_ANALYTIC, "command_filter": RATE_COMMAND_FILTER,
                "backward_difference": RATE_BACKWARD_DIFFERENCE, "observer": RATE_OBSERVER}

STATUS_OK = 0
STATUS_NO_UPWARD_FORCE = 1
STATUS_NOT_FINITE = 2

NN1_INPUTS = 12  # X1 = (ζ, r1, η, η̇)
NN2_INPUTS = 9  # X2 = (η, r1, r2)
NN_OUTPUTS = 3

# memory (faithful backward difference and the held command of the online controller)
MEM_E2_OLD = 0  # 3
MEM_T_OLD = 3
MEM_E2DOT_OLD = 4  # 3
MEM_ETA_D_PREV = 7  # 3
MEM_OBSERVER_READY = 10  # 1 once the online controller has started the observer's v̂ on a measured velocity
MEMORY_SIZE = 11

# outputs of one law evaluation
OUT_U = 0
OUT_TAU = 1  # 3
OUT_ETA_D = 4  # 3
OUT_FORCE = 7  # 3
OUT_R1 = 10  # 3
OUT_R2 = 13  # 3
OUT_E1 = 16  # 3
OUT_E2 = 19  # 3
OUT_W1_NORM = 22
OUT_W2_NORM = 23
OUT_ETA_D_RATE = 24  # 3: η̇_d as the attitude loop sees it (e2 = η_d − η  ⇒  η̇_d = ė2 + η̇)
OUTPUT_SIZE = 27


class LawParams(NamedTuple):
    """Parameters of the law, in the form the kernels take (see ``offboard.config`` for the YAML keys).

    Matrices are (3, 3) unless noted; ``gain1``/``gain2`` are the paper's F1/F2 (L, L); ``v1`` (12, L) and
    ``v2`` (9, L) the fixed input weights. The fields after ``weight_norm_max`` have defaults that leave the law
    as printed (module docstring: network inputs, units of the networks, ``RATE_OBSERVER``).
    """

    mass_kg: float
    gravity_m_s2: float
    lambda1: np.ndarray
    lambda2: np.ndarray
    k_r1: np.ndarray
    k_r2: np.ndarray
    k_i1: np.ndarray
    k_i2: np.ndarray
    gain1: np.ndarray
    gain2: np.ndarray
    kappa: float
    v1: np.ndarray
    v2: np.ndarray
    mode: int
    rate_source: int
    filter_bandwidth_rad_s: float
    filter_damping: float
    min_vertical_force_n: float
    weight_norm_max: float
    weight_scale1: float = 1.0
    weight_scale2: float = 1.0
    nn_relative_position: bool = False
    nn_length_m: float = 1.0
    nn_speed_m_s: float = 1.0
    observer_bandwidth_rad_s: float = 10.0


def state_size(hidden_units: int) -> int:
    """Length of the packed controller state for ``L`` hidden units."""
    return 18 + 6 * hidden_units


@njit(cache=True)
def observer_offset(L: int) -> int:
    """Offset of the velocity observer's ``(v̂ (3), d̂ (3))`` in the packed state (after the command filter)."""
    return 12 + 6 * L


@njit(cache=True)
def uses_backward_difference(p: LawParams) -> bool:
    """True when ``ė2`` is the listing's backward difference over ``memory`` (faithful mode, or paper mode with
    ``RATE_BACKWARD_DIFFERENCE``): then every call of the law counts, and callers make the listing's calls."""
    return p.mode == MODE_FAITHFUL or p.rate_source == RATE_BACKWARD_DIFFERENCE


@njit(cache=True)
def law_offsets(L: int) -> tuple[int, int, int, int, int]:
    """(∫r1, ∫r2, Ŵ1, Ŵ2, filter) offsets in the packed state."""
    return 0, 3, 6, 6 + 3 * L, 6 + 6 * L


@njit(cache=True)
def _wrap(a: float) -> float:
    """Angle ``a`` (rad) wrapped into [−π, π); returned unchanged (bit for bit) when it is already there."""
    if -math.pi <= a < math.pi:
        return a
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def reference_yaw(ref: np.ndarray) -> float:
    """ψ_d (rad) of a reference row: ``ref[12]``, or 0 for a 12-element (position-only) row."""
    return ref[12] if ref.shape[0] > 12 else 0.0


@njit(cache=True)
def reference_yaw_rate(ref: np.ndarray) -> float:
    """ψ̇_d (rad/s) of a reference row: ``ref[13]``, or 0 for a 12-element (position-only) row."""
    return ref[13] if ref.shape[0] > 13 else 0.0


@njit(cache=True)
def position_loop(
    x: np.ndarray, ref: np.ndarray, z: np.ndarray, p: LawParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (6)-(13): ``(F̂_d, e1, r1, μ1, Ŵ1ᵀμ1)`` for plant state ``x``, reference ``ref`` (12,), state ``z``.

    ``F̂_d = m ζ̈_d − m Λ1² e1 − m_g ± Ŵ1ᵀ μ1(X1) + K_r1 r1 + K_i1 ∫r1`` with ``m_g = (0, 0, −m g)``; the sign of
    the network term is ``+`` (eq. (13)) in paper mode and ``−`` (the listing) in faithful mode.
    """
    L = p.v1.shape[1]
    o_i1, _, o_w1, _, _ = law_offsets(L)
    m = p.mass_kg
    e1 = ref[0:3] - x[0:3]
    e1_dot = ref[3:6] - x[3:6]
    r1 = e1_dot + mv(p.lambda1, e1)
    X1 = np.empty(NN1_INPUTS)
    for i in range(3):
        pos = x[i] - ref[i] if p.nn_relative_position else x[i]
        X1[i] = pos / p.nn_length_m
        X1[3 + i] = r1[i] / p.nn_speed_m_s
    X1[6:12] = x[6:12]
    if p.nn_relative_position:
        X1[6] = _wrap(x[6] - reference_yaw(ref))
    mu1 = hidden_layer(p.v1, X1)
    y1 = network_output(z, o_w1, L, NN_OUTPUTS, mu1)
    sign = 1.0 if p.mode == MODE_PAPER else -1.0
    lam1_sq_e1 = mv(mm(p.lambda1, p.lambda1), e1)
    F = (
        m * ref[6:9]
        - m * lam1_sq_e1
        - np.array([0.0, 0.0, -m * p.gravity_m_s2])
        + sign * y1
        + mv(p.k_r1, r1)
        + mv(p.k_i1, z[o_i1 : o_i1 + 3])
    )
    return F, e1, r1, mu1, y1


@njit(cache=True)
def inverse_kinematics(
    force_n: np.ndarray, yaw_rad: float, min_vertical_force_n: float
) -> tuple[float, float, float, int]:
    """Eqs. (16)-(23): ``(u_d, θ_d, φ_d, status)`` from the desired force (paper frame, N) and heading.

    The force is first taken into the heading frame (a rotation by ``yaw_rad`` about the vertical; the identity for
    ψ_d = 0, the paper's case), where eq. (5) holds. Then ``a = −f_x``, ``b = √(f_y² + f_z²)``,
    ``u_d = √(a² + b²)``, ``θ_d = atan2(a, b)``, ``φ_d = atan2(f_y, f_z)``. Status ``STATUS_NO_UPWARD_FORCE`` when
    ``f_z <= min_vertical_force_n`` (no upward force, or ``|F| ≈ 0``): eq. (5) cannot produce it.
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    fx = c * force_n[0] + s * force_n[1]
    fy = -s * force_n[0] + c * force_n[1]
    fz = force_n[2]
    if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
        return math.nan, math.nan, math.nan, STATUS_NOT_FINITE
    if fz <= min_vertical_force_n:
        return math.nan, math.nan, math.nan, STATUS_NO_UPWARD_FORCE
    a = -fx
    b = math.sqrt(fy * fy + fz * fz)
    u = math.sqrt(a * a + b * b)
    return u, math.atan2(a, b), math.atan2(fy, fz), STATUS_OK


@njit(cache=True)
def desired_angle_rates(
    x: np.ndarray, ref: np.ndarray, z: np.ndarray, p: LawParams, F: np.ndarray, u: float, yaw_d: float,
    r1: np.ndarray, mu1: np.ndarray, y1: np.ndarray,
) -> np.ndarray:
    """``η̇_d = (ψ̇_d, θ̇_d, φ̇_d)`` (rad/s): the inverse kinematics differentiated along ``dF̂_d/dt`` (module doc).

    The model acceleration ``ζ̈ ≈ (u e(η) − Ŵ1ᵀμ1)/m − g e_z`` is taken in the paper frame (north, east, up):
    ``e(η)`` is eq. (5)'s thrust direction of the measured θ, φ in the heading frame, rotated by the measured
    ψ about the vertical (``R = Rz(ψ) Rx(φ) Ry(θ)``, ``offboard.frames``); with ``RATE_OBSERVER`` it is
    ``u e(η)/m − g e_z + d̂`` (the observer's). ``dF̂_d/dt`` is then taken into the
    desired heading frame (``yaw_d``) as the inverse kinematics takes ``F̂_d``; that frame turns at ψ̇_d
    (``ref[13]``), which adds ``ψ̇_d f_y`` to ``d f_x/dt`` and ``−ψ̇_d f_x`` to ``d f_y/dt``.
    """
    m = p.mass_kg
    psi, th, phi = x[6], x[7], x[8]
    hx = -math.sin(th)  # eq. (5) in the heading frame
    hy = math.cos(th) * math.sin(phi)
    cp, sp = math.cos(psi), math.sin(psi)
    thrust_dir = np.array([cp * hx - sp * hy, sp * hx + cp * hy, math.cos(th) * math.cos(phi)])
    L = p.v1.shape[1]
    if p.rate_source == RATE_OBSERVER:
        o_d = observer_offset(L) + 3
        acc = u * thrust_dir / m + z[o_d : o_d + 3]
    else:
        acc = (u * thrust_dir - y1) / m
    acc[2] -= p.gravity_m_s2
    e1_dot = ref[3:6] - x[3:6]
    r1_dot = (ref[6:9] - acc) + mv(p.lambda1, e1_dot)
    X1_dot = np.zeros(NN1_INPUTS)
    for i in range(3):
        vel = x[3 + i] - ref[3 + i] if p.nn_relative_position else x[3 + i]
        X1_dot[i] = vel / p.nn_length_m
        X1_dot[3 + i] = r1_dot[i] / p.nn_speed_m_s
    X1_dot[6:9] = x[9:12]
    if p.nn_relative_position:
        X1_dot[6] = x[9] - reference_yaw_rate(ref)
    mu1_dot = mu1 * (1.0 - mu1) * mtv(p.v1, X1_dot)
    y1_dot = network_output(z, law_offsets(L)[2], L, NN_OUTPUTS, mu1_dot)
    F_dot = (
        m * ref[9:12]
        - m * mv(mm(p.lambda1, p.lambda1), e1_dot)
        + y1_dot
        + mv(p.k_r1, r1_dot)
        + mv(p.k_i1, r1)
    )
    c, s = math.cos(yaw_d), math.sin(yaw_d)
    fx, fy, fz = c * F[0] + s * F[1], -s * F[0] + c * F[1], F[2]
    dfx, dfy, dfz = c * F_dot[0] + s * F_dot[1], -s * F_dot[0] + c * F_dot[1], F_dot[2]
    yaw_rate = reference_yaw_rate(ref)
    if yaw_rate != 0.0:  # the heading frame turns at ψ̇_d: d/dt (Rz(ψ_d)ᵀ F) = Rz(ψ_d)ᵀ dF/dt + ψ̇_d (f_y, −f_x)
        dfx += yaw_rate * fy
        dfy -= yaw_rate * fx
    a, b2 = -fx, fy * fy + fz * fz
    b = math.sqrt(b2)
    da, db = -dfx, (fy * dfy + fz * dfz) / b
    return np.array([yaw_rate, (b * da - a * db) / (a * a + b2), (fz * dfy - fy * dfz) / b2])


@njit(cache=True)
def evaluate(
    t: float, x: np.ndarray, ref: np.ndarray, yaw_d: float, z: np.ndarray, memory: np.ndarray, p: LawParams,
    out: np.ndarray, z_dot: np.ndarray, learn: bool,
) -> int:
    """One evaluation of the whole law at time ``t`` (s); writes ``out`` (OUTPUT_SIZE,) and ``z_dot``.

    ``z_dot`` receives the derivative of the packed controller state (∫r, laws (35)/(36), command filter). With
    the backward difference (``uses_backward_difference``), ``memory`` is read and updated exactly as the listing
    updates its globals (so every call counts, RK4 stages included). Returns a status code (``STATUS_OK`` = 0).
    """
    L = p.v1.shape[1]
    _, o_i2, o_w1, o_w2, o_f = law_offsets(L)
    F, e1, r1, mu1, y1 = position_loop(x, ref, z, p)
    u, th_d, phi_d, status = inverse_kinematics(F, yaw_d if p.mode == MODE_PAPER else 0.0, p.min_vertical_force_n)
    if status != STATUS_OK:
        out[:] = math.nan
        z_dot[:] = 0.0
        out[OUT_FORCE : OUT_FORCE + 3] = F
        return status
    eta = x[6:9]
    eta_rate = x[9:12]
    e2 = np.empty(3)
    e2_dot = np.empty(3)
    if uses_backward_difference(p):
        e2[0] = _wrap(yaw_d - eta[0])  # the listing's yaw_d − ψ wherever it lies in [−π, π) (always, offline)
        e2[1] = th_d - eta[1]
        e2[2] = phi_d - eta[2]
        dt = t - memory[MEM_T_OLD]
        if dt != 0.0:
            for i in range(3):
                e2_dot[i] = (e2[i] - memory[MEM_E2_OLD + i]) / dt
        else:
            for i in range(3):
                e2_dot[i] = memory[MEM_E2DOT_OLD + i]
        for i in range(3):
            memory[MEM_E2_OLD + i] = e2[i]
            memory[MEM_E2DOT_OLD + i] = e2_dot[i]
        memory[MEM_T_OLD] = t
    elif p.rate_source == RATE_ANALYTIC or p.rate_source == RATE_OBSERVER:
        e2[0] = _wrap(yaw_d - eta[0])
        e2[1] = th_d - eta[1]
        e2[2] = phi_d - eta[2]
        e2_dot = desired_angle_rates(x, ref, z, p, F, u, yaw_d, r1, mu1, y1) - eta_rate
    else:
        e2[0] = _wrap(z[o_f + 0] - eta[0])
        e2[1] = z[o_f + 1] - eta[1]
        e2[2] = z[o_f + 2] - eta[2]
        for i in range(3):
            e2_dot[i] = z[o_f + 3 + i] - eta_rate[i]
    r2 = e2_dot + mv(p.lambda2, e2)
    X2 = np.empty(NN2_INPUTS)
    X2[0:3] = eta
    if p.nn_relative_position:
        X2[0] = _wrap(eta[0] - reference_yaw(ref))
    for i in range(3):
        X2[3 + i] = r1[i] / p.nn_speed_m_s
    X2[6:9] = r2
    mu2 = hidden_layer(p.v2, X2)
    y2 = network_output(z, o_w2, L, NN_OUTPUTS, mu2)
    tau = y2 + mv(p.k_r2, r2) + mv(p.k_i2, z[o_i2 : o_i2 + 3])

    # derivative of the controller state
    z_dot[0:3] = r1
    z_dot[3:6] = r2
    if learn:
        r_norm = math.sqrt(np.sum(r1 * r1) + np.sum(r2 * r2))
        tuning_law(p.gain1, mu1, r1, z, o_w1, p.kappa / p.weight_scale1, r_norm, z_dot, o_w1)
        tuning_law(p.gain2, mu2, r2, z, o_w2, p.kappa / p.weight_scale2, r_norm, z_dot, o_w2)
    else:
        z_dot[o_w1 : o_f] = 0.0
    if p.mode == MODE_PAPER and p.rate_source == RATE_COMMAND_FILTER:
        w, zeta = p.filter_bandwidth_rad_s, p.filter_damping
        cmd = np.array([z[o_f] + _wrap(yaw_d - z[o_f]), th_d, phi_d])
        for i in range(3):
            z_dot[o_f + i] = z[o_f + 3 + i]
            z_dot[o_f + 3 + i] = w * w * (cmd[i] - z[o_f + i]) - 2.0 * zeta * w * z[o_f + 3 + i]
    else:
        z_dot[o_f : o_f + 6] = 0.0
    o_o = observer_offset(L)
    if p.mode == MODE_PAPER and p.rate_source == RATE_OBSERVER:
        w = p.observer_bandwidth_rad_s
        c, s = math.cos(eta[0]), math.sin(eta[0])
        hx, hy = -math.sin(eta[1]), math.cos(eta[1]) * math.sin(eta[2])
        a_m = np.array([c * hx - s * hy, s * hx + c * hy, math.cos(eta[1]) * math.cos(eta[2])]) * (u / p.mass_kg)
        a_m[2] -= p.gravity_m_s2
        for i in range(3):
            innovation = x[3 + i] - z[o_o + i]
            z_dot[o_o + i] = a_m[i] + z[o_o + 3 + i] + 2.0 * w * innovation
            z_dot[o_o + 3 + i] = w * w * innovation
    else:
        z_dot[o_o : o_o + 6] = 0.0

    out[OUT_U] = u
    out[OUT_TAU : OUT_TAU + 3] = tau
    out[OUT_ETA_D] = yaw_d
    out[OUT_ETA_D + 1] = th_d
    out[OUT_ETA_D + 2] = phi_d
    out[OUT_FORCE : OUT_FORCE + 3] = F
    out[OUT_R1 : OUT_R1 + 3] = r1
    out[OUT_R2 : OUT_R2 + 3] = r2
    out[OUT_E1 : OUT_E1 + 3] = e1
    out[OUT_E2 : OUT_E2 + 3] = e2
    out[OUT_W1_NORM] = math.sqrt(np.sum(z[o_w1:o_w2] ** 2))
    out[OUT_W2_NORM] = math.sqrt(np.sum(z[o_w2:o_f] ** 2))
    out[OUT_ETA_D_RATE : OUT_ETA_D_RATE + 3] = e2_dot + eta_rate
    if not (math.isfinite(u) and math.isfinite(tau[0]) and math.isfinite(tau[1]) and math.isfinite(tau[2])):
        return STATUS_NOT_FINITE
    return STATUS_OK


@njit(cache=True)
def initialize_filter(t: float, x: np.ndarray, ref: np.ndarray, yaw_d: float, z: np.ndarray, p: LawParams) -> int:
    """Start the command filter on the current command: ``η_c = η_d(t, x)``, ``η̇_c = (ψ̇_d, 0, 0)``."""
    L = p.v1.shape[1]
    o_f = law_offsets(L)[4]
    F, _, _, _, _ = position_loop(x, ref, z, p)
    _, th_d, phi_d, status = inverse_kinematics(F, yaw_d, p.min_vertical_force_n)
    if status != STATUS_OK:
        return status
    z[o_f] = yaw_d
    z[o_f + 1] = th_d
    z[o_f + 2] = phi_d
    z[o_f + 3 : o_f + 6] = 0.0
    z[o_f + 3] = reference_yaw_rate(ref)  # ψ_c already turning with ψ_d
    return STATUS_OK


@njit(cache=True)
def bound_weights(z: np.ndarray, L: int, weight_norm_max: float, scale1: float = 1.0, scale2: float = 1.0) -> None:
    """Project Ŵ1 back onto the ball ``‖Ŵ1‖_F <= weight_norm_max · scale1`` and Ŵ2 onto
    ``‖Ŵ2‖_F <= weight_norm_max · scale2`` (the networks' units, ``LawParams.weight_scale*``; no-op for an
    infinite bound)."""
    if not math.isfinite(weight_norm_max):
        return
    _, _, o_w1, o_w2, o_f = law_offsets(L)
    for lo, hi, scale in ((o_w1, o_w2, scale1), (o_w2, o_f, scale2)):
        bound = weight_norm_max * scale
        n = math.sqrt(np.sum(z[lo:hi] ** 2))
        if n > bound:
            z[lo:hi] *= bound / n


@njit(cache=True)
def _advance_filter(z: np.ndarray, o_f: int, cmd: np.ndarray, dt: float, w: float, zeta: float) -> None:
    """Advance the command filter over ``dt`` with its input held at ``cmd``, RK4 sub-steps of at most 0.2/ω."""
    n = max(1, math.ceil(dt * w / 0.2))
    h = dt / n
    for i in range(3):
        q, v = z[o_f + i], z[o_f + 3 + i]
        for _ in range(n):
            k1q, k1v = v, w * w * (cmd[i] - q) - 2.0 * zeta * w * v
            q2, v2 = q + 0.5 * h * k1q, v + 0.5 * h * k1v
            k2q, k2v = v2, w * w * (cmd[i] - q2) - 2.0 * zeta * w * v2
            q3, v3 = q + 0.5 * h * k2q, v + 0.5 * h * k2v
            k3q, k3v = v3, w * w * (cmd[i] - q3) - 2.0 * zeta * w * v3
            q4, v4 = q + h * k3q, v + h * k3v
            k4q, k4v = v4, w * w * (cmd[i] - q4) - 2.0 * zeta * w * v4
            q += h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        z[o_f + i], z[o_f + 3 + i] = q, v


@njit(cache=True)
def controller_step(
    t: float, dt: float, x: np.ndarray, ref: np.ndarray, yaw_d: float, z: np.ndarray, z_dot: np.ndarray,
    memory: np.ndarray, p: LawParams, learn: bool, saturated: np.ndarray, out: np.ndarray,
) -> int:
    """The online, sampled form: advance ``z`` over ``dt`` (s) then evaluate the law at ``t``.

    ∫r and Ŵ advance by forward Euler with the derivative of the previous sample (zero-order hold); the command
    filter advances with its previous input held; the velocity observer (``RATE_OBSERVER``) by forward Euler,
    whatever the learning and the saturation, and starts at the first call on the measured velocity. Ŵ is then
    bounded (``weight_norm_max``). ``z_dot`` holds the derivative between calls.

    ``saturated`` (6,) says which outputs of the previous sample could not be applied in full over this
    interval (non-zero = saturated): entries 0-2 the force axes (north, east, up), entries 3-5 the torque axes
    (ψ, θ, φ). A flagged entry holds the matching component of ∫r1 (0-2) or ∫r2 (3-5) over ``dt``, and any flag
    holds Ŵ1 and Ŵ2 (conditional integration: the integrals neither wind up nor unwind along a saturated axis).
    All zero: the plain ZOH step above.
    """
    L = p.v1.shape[1]
    o_f = law_offsets(L)[4]
    o_o = observer_offset(L)
    observer = p.mode == MODE_PAPER and p.rate_source == RATE_OBSERVER
    if observer and memory[MEM_OBSERVER_READY] == 0.0:
        z[o_o : o_o + 3] = x[3:6]
        z[o_o + 3 : o_o + 6] = 0.0
        memory[MEM_OBSERVER_READY] = 1.0
    elif observer and dt > 0.0:
        for i in range(o_o, o_o + 6):
            z[i] += dt * z_dot[i]
    if dt > 0.0:
        learn_now = learn
        for i in range(6):
            if saturated[i] != 0.0:
                learn_now = False
            else:
                z[i] += dt * z_dot[i]
        # frozen learning takes effect at once: the held weight derivative is not applied either
        if learn_now:
            for i in range(6, o_f):
                z[i] += dt * z_dot[i]
        if p.mode == MODE_PAPER and p.rate_source == RATE_COMMAND_FILTER:
            prev = memory[MEM_ETA_D_PREV : MEM_ETA_D_PREV + 3].copy()
            prev[0] = z[o_f] + _wrap(prev[0] - z[o_f])
            _advance_filter(z, o_f, prev, dt, p.filter_bandwidth_rad_s, p.filter_damping)
        bound_weights(z, L, p.weight_norm_max, p.weight_scale1, p.weight_scale2)
    status = evaluate(t, x, ref, yaw_d, z, memory, p, out, z_dot, learn)
    if status == STATUS_OK:
        memory[MEM_ETA_D_PREV : MEM_ETA_D_PREV + 3] = out[OUT_ETA_D : OUT_ETA_D + 3]
    return status
