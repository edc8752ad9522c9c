"""The two networks: shapes, the logistic sigmoid, and tuning laws (35)/(36)."""

import numpy as np

from offboard.control.networks import hidden_layer, network_output, tuning_law


def test_hidden_layer_is_logistic_sigmoid_of_v_transpose_x():
    rng = np.random.default_rng(1)
    V = 2 * rng.random((12, 10)) - 1
    X = rng.normal(size=12)
    mu = hidden_layer(V, X)
    assert mu.shape == (10,)
    np.testing.assert_allclose(mu, 1 / (1 + np.exp(-V.T @ X)), rtol=1e-14)
    assert np.all((mu > 0) & (mu < 1))


def test_network_output_reads_weights_column_major_as_the_listing_reshape():
    L = 10
    W = np.arange(L * 3, dtype=float).reshape(L, 3)
    packed = np.concatenate([[99.0, 98.0], W.ravel(order="F")])  # column-major, at an offset
    mu = np.linspace(0.1, 0.9, L)
    np.testing.assert_allclose(network_output(packed, 2, L, 3, mu), W.T @ mu)


def test_tuning_law_is_f_mu_r_transpose_minus_kappa_norm_r_f_w():
    L = 10
    rng = np.random.default_rng(2)
    F = np.diag(rng.random(L) + 0.01)
    mu = rng.random(L)
    r_own = rng.normal(size=3)
    W = rng.normal(size=(L, 3))
    packed = W.ravel(order="F").copy()
    out = np.zeros(3 * L)
    kappa, r_norm = 0.01, 2.5
    tuning_law(F, mu, r_own, packed, 0, kappa, r_norm, out, 0)
    expected = F @ np.outer(mu, r_own) - kappa * r_norm * F @ W
    np.testing.assert_allclose(out.reshape(3, L).T, expected, rtol=1e-13)


def test_tuning_law_with_zero_error_only_decays_the_weights():
    L = 4
    W = np.ones((L, 3))
    out = np.zeros(3 * L)
    tuning_law(np.eye(L), np.ones(L), np.zeros(3), W.ravel(order="F").copy(), 0, 0.5, 2.0, out, 0)
    np.testing.assert_allclose(out, -1.0)
