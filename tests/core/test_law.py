"""Each loop of the law on its own: position loop (13), inverse kinematics (16)-(23), attitude loop (31)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.control.law import (
    MEMORY_SIZE,
    MODE_FAITHFUL,
    MODE_PAPER,
    OUT_E2,
    OUT_ETA_D,
    OUT_ETA_D_RATE,
    OUT_R1,
    OUT_R2,
    OUT_TAU,
    OUT_U,
    OUTPUT_SIZE,
    STATUS_NO_UPWARD_FORCE,
    STATUS_OK,
    evaluate,
    inverse_kinematics,
    position_loop,
    state_size,
)
from offboard.control.trajectory import MinimumJerk, min_jerk_sample
from offboard.dynamics.paper_plant import thrust_force
from offboard.frames import ned_to_paper, paper_to_ned, rot_z, rotation_from_paper_angles

force = st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(0.5, 40))


@settings(max_examples=300)
@given(force, st.floats(-3.1, 3.1))
def test_inverse_kinematics_round_trip_force_to_thrust_and_angles_to_force(f, yaw):
    F = np.array(f)
    u, theta, phi, status = inverse_kinematics(F, yaw, 1e-6)
    assert status == STATUS_OK
    assert u == pytest.approx(np.linalg.norm(F), rel=1e-12)
    # eq. (5) in the heading frame, rotated back by the heading, gives F again
    f_heading = thrust_force(u, np.array([0.0, theta, phi]))
    f_ned = rot_z(yaw) @ paper_to_ned(f_heading)
    np.testing.assert_allclose(ned_to_paper(f_ned), F, atol=1e-9 * max(1.0, u))


@pytest.mark.parametrize("f", [[1.0, 2.0, 0.0], [0.0, 0.0, -9.81], [0.0, 0.0, 0.0], [3.0, -1.0, -0.1]])
def test_inverse_kinematics_reports_a_demand_with_no_upward_force(f):
    u, theta, phi, status = inverse_kinematics(np.array(f), 0.0, 1e-6)
    assert status == STATUS_NO_UPWARD_FORCE
    assert np.isnan(u) and np.isnan(theta) and np.isnan(phi)


def test_position_loop_at_rest_on_the_reference_demands_m_g(paper_cfg):
    x = np.zeros(12)
    z = np.zeros(state_size(10))
    F, e1, r1, mu1, y1 = position_loop(x, np.zeros(12), z, paper_cfg.law)
    np.testing.assert_allclose(F, [0, 0, 9.81])
    assert mu1.shape == (10,) and y1.shape == (3,) and not r1.any() and not e1.any()


def _spd(rng, scale):
    """A random symmetric positive definite (3, 3) gain, not diagonal (so that products' order matters)."""
    A = rng.normal(size=(3, 3))
    return scale * (np.eye(3) + 0.3 * (A @ A.T))


def _jacobian(f, x, h=1e-4):
    """Central-difference Jacobian of ``f`` at ``x`` (columns = d f / d x_j)."""
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.array(cols).T


def _sigmoid_layer(V, X):
    """The paper's μ = 1 / (1 + exp(−Vᵀ X)), written here with numpy."""
    return 1.0 / (1.0 + np.exp(-(V.T @ X)))


def _gains(paper_cfg, seed):
    rng = np.random.default_rng(seed)
    return paper_cfg.law._replace(lambda1=_spd(rng, 1.0), k_r1=_spd(rng, 15.0), k_i1=_spd(rng, 5.0),
                                  lambda2=_spd(rng, 1.0), k_r2=_spd(rng, 15.0), k_i2=_spd(rng, 5.0),
                                  mass_kg=1.3)


@pytest.mark.parametrize("mode", [MODE_PAPER, MODE_FAITHFUL])
def test_position_loop_derivatives_are_eq13s_gains(paper_cfg, mode):
    """With Ŵ1 = 0, eq. (13)'s F̂_d is affine: ∂/∂ζ = mΛ1² − K_r1Λ1, ∂/∂ζ̇ = −K_r1, ∂/∂ζ̈_d = m I, ∂/∂∫r1 = K_i1,
    and F̂_d = m g e_z on the reference at rest (finite differences of the kernel, non-diagonal gains)."""
    p = _gains(paper_cfg, 3)._replace(mode=mode)
    m = p.mass_kg
    rng = np.random.default_rng(4)
    x, ref = rng.normal(size=12) * 0.3, rng.normal(size=12)
    z = np.zeros(state_size(10))
    z[0:3] = rng.normal(size=3)

    def F_of_x(xx):
        return position_loop(xx, ref, z, p)[0]

    def F_of_ref(rr):
        return position_loop(x, rr, z, p)[0]

    def F_of_int(ii):
        zz = z.copy()
        zz[0:3] = ii
        return position_loop(x, ref, zz, p)[0]

    J_x, J_ref = _jacobian(F_of_x, x), _jacobian(F_of_ref, ref)
    np.testing.assert_allclose(J_x[:, 0:3], m * p.lambda1 @ p.lambda1 - p.k_r1 @ p.lambda1, atol=1e-8)
    np.testing.assert_allclose(J_x[:, 3:6], -p.k_r1, atol=1e-8)
    np.testing.assert_allclose(J_x[:, 6:12], 0.0, atol=1e-8)  # η, η̇ enter only through the network
    np.testing.assert_allclose(J_ref[:, 6:9], m * np.eye(3), atol=1e-8)
    np.testing.assert_allclose(J_ref[:, 9:12], 0.0, atol=1e-8)
    np.testing.assert_allclose(_jacobian(F_of_int, z[0:3]), p.k_i1, atol=1e-8)
    F0 = position_loop(np.zeros(12), np.zeros(12), np.zeros(state_size(10)), p)[0]
    np.testing.assert_allclose(F0, [0.0, 0.0, m * p.gravity_m_s2], atol=1e-12)


def test_network_term_of_eq13_is_plus_w1_mu1_in_paper_mode_and_minus_in_the_listing(paper_cfg):
    """∂F̂_d/∂Ŵ1[l, j] = ±μ1_l e_j with μ1 = σ(V1ᵀ X1), X1 = (ζ, r1, η, η̇) and r1 = ė1 + Λ1 e1 (eq. (8)),
    Ŵ1 column-major in the packed state; the sign is eq. (13)'s (+) in paper mode and the listing's (−)."""
    p = _gains(paper_cfg, 5)
    L = p.v1.shape[1]
    rng = np.random.default_rng(6)
    x, ref = rng.normal(size=12) * 0.3, rng.normal(size=12)
    z = rng.normal(size=state_size(L)) * 0.1
    e1, e1_dot = ref[0:3] - x[0:3], ref[3:6] - x[3:6]
    mu1 = _sigmoid_layer(p.v1, np.concatenate([x[0:3], e1_dot + p.lambda1 @ e1, x[6:12]]))
    for mode, sign in ((MODE_PAPER, 1.0), (MODE_FAITHFUL, -1.0)):
        q = p._replace(mode=mode)
        J_w = _jacobian(lambda w, q=q: position_loop(x, ref, np.concatenate([z[:6], w, z[6 + 3 * L:]]), q)[0],
                        z[6 : 6 + 3 * L])
        expected = np.zeros((3, 3 * L))
        for j in range(3):
            expected[j, j * L : (j + 1) * L] = sign * mu1
        np.testing.assert_allclose(J_w, expected, atol=1e-9)


def _attitude_call(p, x, z, memory, t):
    out, z_dot = np.empty(OUTPUT_SIZE), np.empty(state_size(p.v1.shape[1]))
    assert evaluate(t, x, np.zeros(12), 0.0, z, memory, p, out, z_dot, True) == STATUS_OK
    return out, z_dot


def test_attitude_loop_derivatives_are_eq31s_gains_with_the_listings_backward_difference(paper_cfg):
    """Faithful mode, Ŵ = 0: τ = K_r2 r2 + K_i2 ∫r2 with r2 = ė2 + Λ2 e2, e2 = η_d − η. On the first call
    (t = t_old: the listing reuses ė2_old = 0) ∂τ/∂η = −K_r2Λ2; on a call 0.01 s later the backward difference
    adds −K_r2/0.01; ∂τ/∂∫r2 = K_i2, and ∂τ/∂η̇ = 0 (the listing never reads η̇ there)."""
    p = _gains(paper_cfg, 7)._replace(mode=MODE_FAITHFUL)
    rng = np.random.default_rng(5)
    x = rng.normal(size=12) * 0.05
    z = np.zeros(state_size(10))
    z[3:6] = rng.normal(size=3)

    def tau_first(xx, zz=z):
        return _attitude_call(p, xx, zz, np.zeros(MEMORY_SIZE), 0.0)[0][OUT_TAU : OUT_TAU + 3]

    def tau_second(xx):
        memory = np.zeros(MEMORY_SIZE)
        _attitude_call(p, x, z, memory, 0.0)  # the previous call, at the unperturbed state
        return _attitude_call(p, xx, z, memory, 0.01)[0][OUT_TAU : OUT_TAU + 3]

    def tau_of_int(ii):
        zz = z.copy()
        zz[3:6] = ii
        return tau_first(x, zz)

    J1, J2 = _jacobian(tau_first, x, h=1e-6), _jacobian(tau_second, x, h=1e-6)
    np.testing.assert_allclose(J1[:, 6:9], -p.k_r2 @ p.lambda2, atol=1e-6)
    np.testing.assert_allclose(J1[:, 9:12], 0.0, atol=1e-6)
    np.testing.assert_allclose(J2[:, 6:9], -p.k_r2 @ (np.eye(3) / 0.01 + p.lambda2), rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(_jacobian(tau_of_int, z[3:6]), p.k_i2, atol=1e-8)


def test_attitude_network_term_is_w2_mu2_and_the_integrals_integrate_r(paper_cfg):
    """∂τ/∂Ŵ2[l, j] = μ2_l e_j with μ2 = σ(V2ᵀ X2), X2 = (η, r1, r2) (eq. (31)); d∫r1/dt = r1, d∫r2/dt = r2."""
    p = _gains(paper_cfg, 8)._replace(mode=MODE_FAITHFUL)
    L = p.v2.shape[1]
    rng = np.random.default_rng(9)
    x = rng.normal(size=12) * 0.05
    z = rng.normal(size=state_size(L)) * 0.05
    out, z_dot = _attitude_call(p, x, z, np.zeros(MEMORY_SIZE), 0.0)
    r1, r2 = out[OUT_R1 : OUT_R1 + 3], out[OUT_R2 : OUT_R2 + 3]
    np.testing.assert_allclose(r2, p.lambda2 @ out[OUT_E2 : OUT_E2 + 3], atol=1e-12)  # ė2 = 0 on this call
    mu2 = _sigmoid_layer(p.v2, np.concatenate([x[6:9], r1, r2]))
    o_w2 = 6 + 3 * L
    J_w = _jacobian(lambda w: _attitude_call(p, x, np.concatenate([z[:o_w2], w, z[o_w2 + 3 * L:]]),
                                             np.zeros(MEMORY_SIZE), 0.0)[0][OUT_TAU : OUT_TAU + 3],
                    z[o_w2 : o_w2 + 3 * L])
    expected = np.zeros((3, 3 * L))
    for j in range(3):
        expected[j, j * L : (j + 1) * L] = mu2
    np.testing.assert_allclose(J_w, expected, atol=1e-9)
    np.testing.assert_array_equal(z_dot[0:3], r1)
    np.testing.assert_array_equal(z_dot[3:6], r2)


def test_frozen_learning_gives_zero_weight_derivative(paper_cfg):
    x = np.zeros(12)
    x[0] = 0.5
    z = np.zeros(state_size(10))
    out, z_dot = np.empty(OUTPUT_SIZE), np.empty(state_size(10))
    evaluate(0.0, x, np.zeros(12), 0.0, z, np.zeros(MEMORY_SIZE), paper_cfg.law, out, z_dot, False)
    assert not z_dot[6:66].any() and z_dot[0:3].any()
    evaluate(0.0, x, np.zeros(12), 0.0, z, np.zeros(MEMORY_SIZE), paper_cfg.law, out, z_dot, True)
    assert z_dot[6:66].any()


def test_paper_mode_desired_angle_rate_matches_finite_difference_along_the_flow(paper_cfg):
    """The analytic eta_d rate equals d/dt of eta_d when the plant moves as the model says (no uncertainty)."""
    from offboard.dynamics.paper_plant import plant_derivative
    from offboard.simulation import closed_loop_derivative

    p = paper_cfg.law._replace(mode=MODE_PAPER, gain1=0 * paper_cfg.law.gain1, gain2=0 * paper_cfg.law.gain2)
    plant = paper_cfg.plant._replace(uncertainty_xyz_gain=0.0, uncertainty_eta_gain=0.0)
    ref = paper_cfg.reference.packed
    xz = np.zeros(12 + state_size(10))
    xz[0:3] = [0.3, -0.2, 0.1]
    xz[3:6] = [0.1, 0.05, -0.02]
    params = (plant, p, ref, np.zeros(MEMORY_SIZE), np.zeros(2))
    d = closed_loop_derivative(10.0, xz, params)
    h = 1e-6

    def eta_d(t, state):
        out, z_dot = np.empty(OUTPUT_SIZE), np.empty(state_size(10))
        from offboard.control.trajectory import min_jerk_sample

        evaluate(t, state[:12], min_jerk_sample(ref, t), 0.0, state[12:], np.zeros(MEMORY_SIZE), p, out, z_dot, True)
        return out[4:7].copy(), out[13:16].copy(), out[19:22].copy()

    fd = (eta_d(10.0 + h, xz + h * d)[0] - eta_d(10.0 - h, xz - h * d)[0]) / (2 * h)
    _, r2, e2 = eta_d(10.0, xz)
    analytic_rate = r2 - p.lambda2 @ e2 + xz[9:12]
    np.testing.assert_allclose(analytic_rate, fd, rtol=1e-4, atol=1e-7)
    assert np.isfinite(plant_derivative(xz[:12], 9.81, np.zeros(3), plant)).all()
    assert OUT_U == 0


@pytest.mark.parametrize(
    ("psi", "psi_d"),
    [(0.5, 0.5), (1.2, 0.9), (math.pi / 2, math.pi / 2), (-2.6, -2.9), (3.13, -3.13), (-3.13, 3.13),
     (math.pi - 1e-9, math.pi)],
)
def test_paper_mode_desired_angle_rate_matches_finite_difference_at_any_heading(paper_cfg, psi, psi_d):
    """Along the motion the law's model predicts, d/dt of (θ_d, φ_d) is the analytic η̇_d, at any yaw.

    The motion is written here from the frame convention alone: the thrust ``u_d`` along ``−z_frd`` of
    ``R = Rz(ψ) Rx(φ) Ry(θ)`` in the paper frame, ``ζ̈ = (thrust − Ŵ1ᵀμ1)/m − g e_z``, η̈ = 0, d∫r1/dt = r1, Ŵ held
    (the two terms the analytic rate leaves out). Near ±π the state's ψ crosses the cut during the difference.
    """
    p = paper_cfg.law._replace(mode=MODE_PAPER)
    L = p.v1.shape[1]
    rng = np.random.default_rng(11)
    x = np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.1, psi, 0.15, -0.1, 0.05, -0.04, 0.03])
    z = np.zeros(state_size(L))
    z[0:3] = [0.02, -0.01, 0.03]
    z[6 : 6 + 6 * L] = 0.01 * rng.normal(size=6 * L)
    ref = MinimumJerk(np.zeros(3), np.array([20.0, 5.0, 10.0]), 0.0, 60.0, psi_d).packed

    def law(t, x, z):
        out, z_dot = np.empty(OUTPUT_SIZE), np.empty(state_size(L))
        assert evaluate(t, x, min_jerk_sample(ref, t), psi_d, z, np.zeros(MEMORY_SIZE), p, out, z_dot, True) == 0
        return out, z_dot

    def flow(t, x, z):
        out, z_dot = law(t, x, z)
        y1 = position_loop(x, min_jerk_sample(ref, t), z, p)[4]
        thrust_paper = ned_to_paper(-out[OUT_U] * rotation_from_paper_angles(x[6:9])[:, 2])
        acc = (thrust_paper - y1) / p.mass_kg
        acc[2] -= p.gravity_m_s2
        zd = np.zeros_like(z)
        zd[0:3] = z_dot[0:3]
        return np.concatenate([x[3:6], acc, x[9:12], np.zeros(3)]), zd

    t, h = 10.0, 1e-6
    xd, zd = flow(t, x, z)
    fd = (law(t + h, x + h * xd, z + h * zd)[0][OUT_ETA_D : OUT_ETA_D + 3]
          - law(t - h, x - h * xd, z - h * zd)[0][OUT_ETA_D : OUT_ETA_D + 3]) / (2 * h)
    analytic = law(t, x, z)[0][OUT_ETA_D_RATE : OUT_ETA_D_RATE + 3]
    assert np.abs(fd[1:]).max() > 0.05  # the demand is moving: the check is not 0 = 0
    np.testing.assert_allclose(analytic, fd, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("mode", [MODE_FAITHFUL, MODE_PAPER])
def test_yaw_error_takes_the_short_way_across_plus_minus_pi_in_both_modes(paper_cfg, mode):
    p = paper_cfg.law._replace(mode=mode)
    x = np.zeros(12)
    x[6] = 3.0  # heading 171.9°, desired −171.9°: 16.3° apart across the cut, not 343.8°
    out, z_dot = np.empty(OUTPUT_SIZE), np.empty(state_size(10))
    memory = np.zeros(MEMORY_SIZE)
    assert evaluate(0.0, x, np.zeros(12), -3.0, np.zeros(state_size(10)), memory, p, out, z_dot, True) == STATUS_OK
    assert out[OUT_E2] == pytest.approx(2 * math.pi - 6.0, abs=1e-12)
