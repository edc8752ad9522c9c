"""Round trips for every conversion of offboard.frames, and the thrust-direction property."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard import frames

angle = st.floats(-3.0, 3.0)
tilt = st.floats(-1.4, 1.4)
vec = st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3).map(np.array)


@given(vec)
def test_paper_ned_round_trip_and_up_is_minus_down(v):
    ned = frames.paper_to_ned(v)
    assert ned[2] == -v[2] and ned[0] == v[0] and ned[1] == v[1]
    np.testing.assert_array_equal(frames.ned_to_paper(ned), v)


@settings(max_examples=200)
@given(angle, tilt, tilt)
def test_paper_angles_rotation_round_trip(psi, theta, phi):
    eta = np.array([psi, theta, phi])
    R = frames.rotation_from_paper_angles(eta)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(frames.paper_angles_from_rotation(R), eta, atol=1e-9)
    np.testing.assert_allclose(frames.paper_angles_from_quat(frames.quat_from_paper_angles(eta)), eta, atol=1e-9)


@settings(max_examples=200)
@given(angle, tilt, tilt)
def test_quaternion_rotation_round_trip(a, b, c):
    R = frames.rotation_from_paper_angles(np.array([a, b, c]))
    q = frames.quat_from_rotation(R)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[0] >= 0.0
    np.testing.assert_allclose(frames.rotation_from_quat(q), R, atol=1e-12)


@settings(max_examples=200)
@given(tilt, tilt, angle)
def test_euler_zyx_round_trip(roll, pitch, yaw):
    q = frames.quat_from_euler_zyx(roll, pitch, yaw)
    np.testing.assert_allclose(frames.euler_zyx_from_quat(q), [roll, pitch, yaw], atol=1e-9)


def test_eq5_is_thrust_of_the_paper_attitude_at_zero_yaw():
    for theta, phi in [(0.3, -0.2), (-0.5, 0.7), (0.0, 0.0)]:
        R = frames.rotation_from_paper_angles(np.array([0.0, theta, phi]))
        f_ned = -R @ np.array([0.0, 0.0, 1.0])
        eq5 = np.array([-np.sin(theta), np.cos(theta) * np.sin(phi), np.cos(theta) * np.cos(phi)])
        np.testing.assert_allclose(frames.ned_to_paper(f_ned), eq5, atol=1e-15)


@settings(max_examples=100)
@given(angle, tilt, tilt, vec)
def test_rates_round_trip_and_match_rotation_derivative(psi, theta, phi, rates):
    eta = np.array([psi, theta, phi])
    rates = rates / 100.0
    omega = frames.body_rates_from_paper_rates(eta, rates)
    np.testing.assert_allclose(frames.paper_rates_from_body_rates(eta, omega), rates, atol=1e-9)
    # omega_frd is the body angular velocity of R(eta(t)): skew(omega) = R^T dR/dt
    h = 1e-6
    R_of = frames.rotation_from_paper_angles
    dR = (R_of(eta + h * rates) - R_of(eta - h * rates)) / (2 * h)
    W = frames.rotation_from_paper_angles(eta).T @ dR
    np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], omega, atol=1e-6)


@settings(max_examples=100)
@given(angle, tilt, tilt, vec)
def test_torque_maps_round_trip_and_conserve_power(psi, theta, phi, tau):
    eta = np.array([psi, theta, phi])
    tau_body = frames.body_torque_from_generalized(eta, tau)
    np.testing.assert_allclose(frames.generalized_from_body_torque(eta, tau_body), tau, rtol=1e-9, atol=1e-9)
    rates = np.array([0.1, -0.2, 0.3])
    power_generalized = tau @ rates
    power_body = tau_body @ frames.body_rates_from_paper_rates(eta, rates)
    assert abs(power_generalized - power_body) < 1e-7 * max(1.0, np.abs(tau).max())


@settings(max_examples=200)
@given(vec, angle)
def test_attitude_from_thrust_direction_points_thrust_along_force_for_any_yaw(f, yaw):
    f = f.copy()
    f[2] = -abs(f[2]) - 1.0  # some upward (negative down) component
    q = frames.attitude_from_thrust_direction(f, yaw)
    np.testing.assert_allclose(frames.thrust_axis_ned(q), f / np.linalg.norm(f), atol=1e-12)
    # heading as PX4 builds it: body y is perpendicular to the heading, body x on the heading's side
    R = frames.rotation_from_quat(q)
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    assert abs(R[:, 1] @ heading) < 1e-9
    assert R[:, 0] @ heading >= -1e-12


def test_quat_multiply_by_conjugate_is_identity():
    q = frames.quat_from_euler_zyx(0.1, 0.2, 0.3)
    np.testing.assert_allclose(frames.quat_multiply(q, frames.quat_conjugate(q)), [1, 0, 0, 0], atol=1e-15)
