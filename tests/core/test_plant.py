"""The paper's plant: J(eta), the Coriolis forms, the uncertainty terms and the RK4."""

import numpy as np
import pytest

from offboard.dynamics import paper_plant as pp
from offboard.dynamics.rk4 import rk4_step

SIGMA = np.diag([5.0, 5.0, 5.0])
RNG = np.random.default_rng(7)


def _j_dot(eta, eta_dot, sigma, h=1e-5):
    """``dJ/dt`` along ``η + t η̇`` by central differences of ``J`` in time (not the plant's own partials)."""
    return (pp.inertia_matrix(eta + h * eta_dot, sigma) - pp.inertia_matrix(eta - h * eta_dot, sigma)) / (2 * h)


def _kinetic_energy(eta, eta_dot, sigma):
    return 0.5 * eta_dot @ pp.inertia_matrix(eta, sigma) @ eta_dot


def _lagrangian_coriolis_vector(eta, eta_dot, sigma, h=1e-5):
    """Euler-Lagrange of ``T = ½ η̇ᵀ J(η) η̇``: ``d/dt ∂T/∂η̇ − ∂T/∂η = J η̈ + c`` with ``c = J̇ η̇ − ∂T/∂η``,
    both terms by central differences (of ``J`` in time, of the scalar ``T`` in each angle)."""
    grad = np.array([(_kinetic_energy(eta + h * e, eta_dot, sigma) - _kinetic_energy(eta - h * e, eta_dot, sigma))
                     / (2 * h) for e in np.eye(3)])
    return _j_dot(eta, eta_dot, sigma, h) @ eta_dot - grad


def test_inertia_matrix_is_symmetric_positive_definite_away_from_pitch_90():
    for _ in range(200):
        eta = np.array([RNG.uniform(-np.pi, np.pi), RNG.uniform(-1.5, 1.5), RNG.uniform(-np.pi, np.pi)])
        J = pp.inertia_matrix(eta, np.diag(RNG.uniform(0.5, 10.0, 3)))
        np.testing.assert_allclose(J, J.T, atol=1e-12)
        assert np.linalg.eigvalsh(J).min() > 0.0


def test_inertia_matrix_is_singular_at_pitch_90():
    J = pp.inertia_matrix(np.array([0.3, np.pi / 2, 0.0]), SIGMA)
    assert abs(np.linalg.eigvalsh(J).min()) < 1e-9


def test_christoffel_coriolis_vector_is_the_euler_lagrange_one_of_the_kinetic_energy():
    """``C(η, η̇) η̇`` against ``J̇ η̇ − ∂T/∂η`` from finite differences of the kinetic energy (measured 2.6e-9
    worst over 50 states, |C η̇| up to 15)."""
    worst = 0.0
    for _ in range(50):
        eta = RNG.uniform(-1.0, 1.0, 3)
        eta_dot = RNG.uniform(-2.0, 2.0, 3)
        sigma = np.diag(RNG.uniform(1.0, 6.0, 3))
        c = pp.coriolis_christoffel(eta, eta_dot, sigma) @ eta_dot
        worst = max(worst, np.abs(c - _lagrangian_coriolis_vector(eta, eta_dot, sigma)).max())
    assert worst < 1e-8


def test_j_dot_minus_2c_is_skew_for_the_christoffel_coriolis_matrix():
    """With ``J̇`` differenced in time, independently of the partials the Christoffel symbols are built from."""
    for _ in range(50):
        eta = RNG.uniform(-1.0, 1.0, 3)
        eta_dot = RNG.uniform(-2.0, 2.0, 3)
        sigma = np.diag(RNG.uniform(1.0, 6.0, 3))
        N = _j_dot(eta, eta_dot, sigma) - 2 * pp.coriolis_christoffel(eta, eta_dot, sigma)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-8)


def test_j_dot_minus_2c_is_not_skew_for_the_listing_coriolis_matrix():
    """Measured: the listing's C breaks the property the proof of Theorem 1 uses (r^T (J' - 2C) r = 0)."""
    worst = 0.0
    for _ in range(50):
        eta = RNG.uniform(-1.0, 1.0, 3)
        eta_dot = RNG.uniform(-2.0, 2.0, 3)
        N = _j_dot(eta, eta_dot, SIGMA) - 2 * pp.coriolis_listing(eta, eta_dot, SIGMA)
        worst = max(worst, np.abs(N + N.T).max() / max(1e-12, np.abs(N).max()))
    assert worst > 0.5


def test_listing_coriolis_conserves_free_kinetic_energy_but_is_not_the_lagrangian_one():
    """Measured: eta_dot^T (J' - 2C) eta_dot = 0 holds for the listing's C (free motion keeps its kinetic energy),
    r^T (J' - 2C) r = 0 does not for r != eta_dot, and C eta_dot differs from the Lagrangian Coriolis vector."""
    for sigma in (SIGMA, np.diag([1.0, 2.0, 3.0])):
        for _ in range(20):
            eta, eta_dot, r = RNG.uniform(-1, 1, 3), RNG.uniform(-2, 2, 3), RNG.normal(size=3)
            N = _j_dot(eta, eta_dot, sigma) - 2 * pp.coriolis_listing(eta, eta_dot, sigma)
            assert abs(eta_dot @ N @ eta_dot) < 1e-6 * max(1.0, np.abs(N).max())
        lagrangian = _lagrangian_coriolis_vector(eta, eta_dot, sigma)
        assert np.abs(pp.coriolis_listing(eta, eta_dot, sigma) @ eta_dot - lagrangian).max() > 1e-2
        r = np.array([1.0, -0.5, 0.25])
        assert abs(r @ N @ r) > 1e-3


def test_uncertainty_terms_are_section_v():
    x = np.zeros(12)
    x[3:6] = [1.0, 2.0, 3.0]
    x[9:12] = [0.5, -0.25, 0.125]  # psidot, thetadot, phidot
    np.testing.assert_allclose(pp.uncertainty_xyz(x), [1 * 0.125, 4 * -0.25, 9 * 0.5])
    np.testing.assert_allclose(pp.uncertainty_eta(x), [1 * 0.125**2, 2 * 0.25**2, 3 * 0.5**2])


def test_hover_thrust_balances_gravity_and_tilt_accelerates_as_eq5():
    p = pp.default_params()
    x = np.zeros(12)
    np.testing.assert_allclose(pp.plant_derivative(x, 9.81, np.zeros(3), p), 0.0, atol=1e-15)
    x[7] = 0.1  # theta > 0 pushes toward -x
    xd = pp.plant_derivative(x, 9.81, np.zeros(3), p)
    assert xd[3] == pytest.approx(-9.81 * np.sin(0.1))


def test_rk4_is_fourth_order():
    def f(t, x, k):
        return -k * x

    errors = []
    for h in (0.1, 0.05):
        x = np.array([1.0])
        for i in range(int(round(1 / h))):
            x = rk4_step(f, i * h, x, h, 2.0)
        errors.append(abs(x[0] - np.exp(-2.0)))
    assert 14 < errors[0] / errors[1] < 18
