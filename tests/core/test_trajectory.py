"""The minimum-jerk quintic of Section V and the hover reference (``offboard.references.segment``)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from offboard.references import MinimumJerk, hover

pts = st.lists(st.floats(-50.0, 50.0), min_size=3, max_size=3)


@given(pts, pts, st.floats(-10.0, 10.0), st.floats(0.5, 100.0))
def test_boundary_conditions_hold_for_any_start_end_and_times(p0, pf, t0, duration):
    tr = MinimumJerk(p0, pf, t0, t0 + duration)
    pos, vel, acc, *_ = tr.sample(t0)
    np.testing.assert_allclose(pos, p0, atol=1e-12)
    np.testing.assert_allclose(vel, 0.0, atol=1e-12)
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)
    pos, vel, acc, *_ = tr.sample(t0 + duration)
    np.testing.assert_allclose(pos, pf, atol=1e-9)
    np.testing.assert_allclose(vel, 0.0, atol=1e-9)
    np.testing.assert_allclose(acc, 0.0, atol=1e-9)


def test_holds_end_point_after_tf_and_start_before_t0():
    tr = MinimumJerk([1, 2, 3], [4, 5, 6], 2.0, 12.0)
    for t in (12.5, 100.0):
        pos, vel, acc, jerk, _, yaw_rate = tr.sample(t)
        np.testing.assert_array_equal(pos, [4, 5, 6])
        assert not vel.any() and not acc.any() and not jerk.any() and yaw_rate == 0.0
    np.testing.assert_array_equal(tr.sample(0.0)[0], [1, 2, 3])


def test_derivatives_are_the_analytic_derivatives_of_position():
    tr = MinimumJerk([0, 0, 0], [20, 5, 10], 0.0, 60.0)
    h = 1e-4
    for t in (3.0, 17.0, 30.0, 51.0):
        samples = [tr.sample_many(np.array([t + k * h]))[0] for k in (-1, 1)]
        d = (samples[1] - samples[0]) / (2 * h)
        now = tr.sample_many(np.array([t]))[0]
        np.testing.assert_allclose(d[0:3], now[3:6], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(d[3:6], now[6:9], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(d[6:9], now[9:12], rtol=1e-5, atol=1e-9)


def test_matches_the_listing_coefficients_from_its_linear_solve():
    tf = 60.0
    DTM = np.array([[1, tf, tf**2], [3, 4 * tf, 5 * tf**2], [6, 12 * tf, 20 * tf**2]])
    coeffs = np.linalg.solve(DTM, [20.0 / tf**3, 0.0, 0.0])
    tr = MinimumJerk([0, 0, 0], [20, 5, 10], 0.0, tf)
    for t in (0.5, 10.0, 33.3, 59.9):
        assert tr.sample(t)[0][0] == pytest.approx(coeffs @ [t**3, t**4, t**5], rel=1e-12, abs=1e-12)


def test_midpoint_is_halfway_with_peak_velocity_15_over_8_of_mean():
    tr = MinimumJerk([0, 0, 0], [20, 5, 10], 0.0, 60.0)
    pos, vel, *_ = tr.sample(30.0)
    np.testing.assert_allclose(pos, [10, 2.5, 5])
    np.testing.assert_allclose(vel, np.array([20, 5, 10]) / 60.0 * 15 / 8)


def test_hover_is_constant_and_shifted_keeps_displacement():
    h = hover([1, 2, 3], yaw_rad=0.5)
    assert h.yaw_rad == 0.5
    for t in (-1.0, 0.0, 5.0):
        np.testing.assert_array_equal(h.sample(t)[0], [1, 2, 3])
    tr = MinimumJerk([0, 0, 0], [20, 5, 10], 0.0, 60.0).shifted(np.array([1.0, 1.0, 2.0]), 5.0)
    np.testing.assert_allclose(tr.end_m, [21, 6, 12])
    assert (tr.t0_s, tr.tf_s) == (5.0, 65.0)


def test_rejects_tf_before_t0_and_non_finite_points():
    with pytest.raises(ValueError, match="t0_s <= tf_s"):
        MinimumJerk([0, 0, 0], [1, 1, 1], 5.0, 1.0)
    with pytest.raises(ValueError, match="finite"):
        MinimumJerk([0, np.nan, 0], [1, 1, 1], 0.0, 1.0)


def test_sample_many_is_the_compiled_kernel_row_for_row_and_the_old_import_path_still_works():
    from offboard.control.trajectory import MinimumJerk as OldName
    from offboard.references import min_jerk_sample

    tr = OldName([0, 0, 0], [20, 5, 10], 0.0, 60.0, 0.25)
    t = np.linspace(-1.0, 61.0, 97)
    rows = tr.sample_many(t)
    for i, ti in enumerate(t):
        np.testing.assert_array_equal(rows[i, :12], min_jerk_sample(tr.packed, ti))
    assert np.all(rows[:, 12] == 0.25) and not rows[:, 13].any()
