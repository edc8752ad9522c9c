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


def test_position_loop_is_eq13_term_by_term(paper_cfg):
    p = paper_cfg.law
    rng = np.random.default_rng(4)
    x = rng.normal(size=12) * 0.1
    ref = rng.normal(size=12)
    z = rng.normal(size=state_size(10)) * 0.1
    F, _, _, mu1, _ = position_loop(x, ref, z, p)
    e1_exp = ref[0:3] - x[0:3]
    r1_exp = ref[3:6] - x[3:6] + p.lambda1 @ e1_exp
    W1 = z[6:36].reshape(3, 10).T
    expected = (p.mass_kg * ref[6:9] - p.mass_kg * p.lambda1 @ p.lambda1 @ e1_exp
                + np.array([0, 0, p.mass_kg * p.gravity_m_s2]) + W1.T @ mu1 + p.k_r1 @ r1_exp + p.k_i1 @ z[0:3])
    np.testing.assert_allclose(F, expected, rtol=1e-12)
    F_listing, *_ = position_loop(x, ref, z, p._replace(mode=MODE_FAITHFUL))
    np.testing.assert_allclose(F_listing, expected - 2 * W1.T @ mu1, rtol=1e-12)


def test_attitude_loop_is_eq31_and_integrals_integrate_r(paper_cfg):
    p = paper_cfg.law._replace(mode=MODE_FAITHFUL)
    rng = np.random.default_rng(5)
    x = rng.normal(size=12) * 0.05
    z = rng.normal(size=state_size(10)) * 0.05
    memory = np.zeros(MEMORY_SIZE)
    memory[3] = 0.0  # t_old = t: the listing then reuses e2dot_old (zero)
    out, z_dot = np.empty(OUTPUT_SIZE), np.empty(state_size(10))
    assert evaluate(0.0, x, np.zeros(12), 0.0, z, memory, p, out, z_dot, True) == STATUS_OK
    e2 = out[19:22]
    r2 = p.lambda2 @ e2  # e2dot = 0 on this call
    from offboard.control.networks import hidden_layer

    mu2 = hidden_layer(p.v2, np.concatenate([x[6:9], out[10:13], r2]))
    W2 = z[36:66].reshape(3, 10).T
    np.testing.assert_allclose(out[OUT_TAU:OUT_TAU + 3], W2.T @ mu2 + p.k_r2 @ r2 + p.k_i2 @ z[3:6], rtol=1e-12)
    np.testing.assert_allclose(z_dot[0:3], out[10:13])
    np.testing.assert_allclose(z_dot[3:6], r2)
    # the faithful backward difference: a second call 0.01 s later differences e2
    e2_first = e2.copy()
    evaluate(0.01, x, np.zeros(12), 0.0, z, memory, p, out, z_dot, True)
    np.testing.assert_allclose(out[13:16], (out[19:22] - e2_first) / 0.01 + p.lambda2 @ out[19:22], rtol=1e-9)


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
