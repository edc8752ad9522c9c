"""The geometric SE(3) controller against cases derived by hand (not against its own formulas).

Vehicle told m = 1 kg, g = 9.81 m/s² (configs/airframe.yaml); default gains k_x = 4 1/s² horizontally, k_v = 3 1/s.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from offboard.baselines import Se3Controller, Se3Gains, Se3Params, make_controller
from offboard.config import load_config
from offboard.control.controller import DegenerateDemandError
from offboard.control.types import VehicleState
from offboard.frames import euler_zyx_from_quat, rotation_from_quat
from offboard.references import SAMPLE_YAW_RATE

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "airframe.yaml"
G = 9.81
INERTIA = np.array([0.03, 0.03, 0.06])


def state(position_m=(0.0, 0.0, 5.0), velocity_m_s=(0.0, 0.0, 0.0), eta_rad=(0.0, 0.0, 0.0),
          eta_rate_rad_s=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(np.array(position_m, float), np.array(velocity_m_s, float), np.array(eta_rad, float),
                        np.array(eta_rate_rad_s, float))


def se3(reference, gains: Se3Gains | None = None) -> Se3Controller:
    return Se3Controller(Se3Params(1.0, G, INERTIA, gains or Se3Gains()), reference)


def test_hover_at_the_reference_asks_weight_level_attitude_and_no_torque(min_jerk):
    cmd = se3(min_jerk([0, 0, 5], [0, 0, 5])).update(0.0, state())
    assert cmd.thrust_n == pytest.approx(1.0 * G)
    np.testing.assert_allclose(cmd.q_ned_frd, [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(cmd.force_desired_n, [0.0, 0.0, G], atol=1e-12)
    np.testing.assert_allclose(cmd.tau_body_frd_nm, 0.0, atol=1e-12)
    np.testing.assert_allclose(cmd.body_rates_desired_frd_rad_s, 0.0, atol=1e-12)
    np.testing.assert_allclose(cmd.position_error_m, 0.0, atol=1e-12)


def test_one_metre_north_error_pushes_north_with_the_nose_pitched_down(min_jerk):
    # reference 1 m north of the vehicle: F = m (k_x * 1 m, 0, g) in (north, east, up); the thrust axis tilts
    # north by alpha = atan(k_x / g), i.e. a rotation by -alpha about body y (nose down).
    cmd = se3(min_jerk([1, 0, 5], [1, 0, 5])).update(0.0, state())
    np.testing.assert_allclose(cmd.force_desired_n, [4.0, 0.0, G], atol=1e-12)
    np.testing.assert_allclose(cmd.position_error_m, [1.0, 0.0, 0.0], atol=1e-12)
    alpha = math.atan2(4.0, G)
    np.testing.assert_allclose(cmd.q_ned_frd, [math.cos(alpha / 2), 0.0, -math.sin(alpha / 2), 0.0], atol=1e-12)
    roll, pitch, yaw = euler_zyx_from_quat(cmd.q_ned_frd)
    assert yaw == pytest.approx(0.0, abs=1e-12)
    assert pitch == pytest.approx(-alpha) and roll == pytest.approx(0.0, abs=1e-12)
    assert cmd.thrust_n == pytest.approx(G)  # the force along the current (level) thrust axis


def test_one_metre_below_the_reference_asks_weight_plus_the_vertical_gain(min_jerk):
    # F_up = m (g + k_z * 1 m) with k_z = 6 1/s² (the default vertical gain), level attitude
    cmd = se3(min_jerk([0, 0, 6], [0, 0, 6])).update(0.0, state())
    np.testing.assert_allclose(cmd.force_desired_n, [0.0, 0.0, G + 6.0], atol=1e-12)
    assert cmd.thrust_n == pytest.approx(G + 6.0)
    np.testing.assert_allclose(cmd.q_ned_frd, [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_yaw_reference_of_ninety_degrees_points_the_nose_east(min_jerk):
    cmd = se3(min_jerk([0, 0, 5], [0, 0, 5], yaw_rad=math.pi / 2)).update(0.0, state())
    s = math.sqrt(0.5)
    np.testing.assert_allclose(cmd.q_ned_frd, [s, 0.0, 0.0, s], atol=1e-12)
    np.testing.assert_allclose(rotation_from_quat(cmd.q_ned_frd)[:, 0], [0.0, 1.0, 0.0], atol=1e-12)  # body x east
    assert cmd.eta_desired_rad[0] == pytest.approx(math.pi / 2)


def test_rolled_right_at_the_reference_gets_a_restoring_roll_torque(min_jerk):
    # R = Rx(phi): e_R = (sin phi, 0, 0). The model acceleration g e3 + (f/m)(-R e3) with f = m g cos phi is
    # g cos(phi) sin(phi) east, so F rotates and Omega_d = (-k_v cos phi sin phi, 0, 0); Omega = 0:
    # M_x = J_x (-k_R sin phi - k_Omega k_v cos phi sin phi).
    phi = 0.1
    g = Se3Gains()
    cmd = se3(min_jerk([0, 0, 5], [0, 0, 5]), g).update(0.0, state(eta_rad=(0.0, 0.0, phi)))
    s, c = math.sin(phi), math.cos(phi)
    expected_x = INERTIA[0] * (-g.k_r_1_s2[0] * s - g.k_omega_1_s[0] * g.k_v_1_s[1] * c * s)
    assert cmd.tau_body_frd_nm[0] == pytest.approx(expected_x, rel=1e-9)
    assert cmd.tau_body_frd_nm[0] < 0.0
    np.testing.assert_allclose(cmd.tau_body_frd_nm[1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(cmd.body_rates_desired_frd_rad_s, [-g.k_v_1_s[1] * c * s, 0.0, 0.0], atol=1e-12)
    assert cmd.thrust_n == pytest.approx(G * c)


def test_northward_jerk_asks_a_nose_down_pitch_rate_of_jerk_over_g(min_jerk):
    # At the start of a minimum-jerk move of 10 m north over 10 s the jerk is 60 * 10 / 10^3 = 0.6 m/s³; the vehicle
    # is there, level, at rest: F = -m g e3 (R_d = I) and F_dot = m j, so b3_d turns at j / g toward north.
    cmd = se3(min_jerk([0, 0, 5], [10, 0, 5], 0.0, 10.0)).update(0.0, state())
    np.testing.assert_allclose(cmd.body_rates_desired_frd_rad_s, [0.0, -0.6 / G, 0.0], atol=1e-12)
    assert cmd.eta_rate_desired_rad_s[1] == pytest.approx(-0.6 / G)  # paper theta rate at level attitude


def test_yaw_rate_reference_is_the_body_yaw_rate_feedforward(min_jerk):
    class Turning:
        t0_s, tf_s = 0.0, 10.0

        def __init__(self, inner):
            self.inner = inner

        def sample(self, t_s):
            return self.inner.sample(t_s)._replace(yaw_rate_rad_s=0.5)

        def sample_many(self, t_s):
            rows = self.inner.sample_many(t_s)
            rows[:, SAMPLE_YAW_RATE] = 0.5
            return rows

    cmd = se3(Turning(min_jerk([0, 0, 5], [0, 0, 5]))).update(0.0, state())
    np.testing.assert_allclose(cmd.body_rates_desired_frd_rad_s, [0.0, 0.0, 0.5], atol=1e-12)


def test_a_downward_force_demand_is_refused_with_the_state_kept(min_jerk):
    ctrl = se3(min_jerk([0, 0, 5], [0, 0, 5]))
    ctrl.update(0.0, state())
    with pytest.raises(DegenerateDemandError, match="no upward component"):
        ctrl.update(0.01, state(position_m=(0.0, 0.0, 20.0)))  # 15 m too high: k_z * 15 > g
    assert ctrl.update(0.02, state()).thrust_n == pytest.approx(G)


INTEGRAL = Se3Gains(k_i_1_s3=np.array([1.0, 1.0, 1.0]), integral_limit_m_s2=2.0)


def test_integral_builds_toward_the_reference_under_a_steady_error(min_jerk):
    ctrl = se3(min_jerk([1, 0, 5], [1, 0, 5]), INTEGRAL)  # 1 m north of the vehicle
    first = ctrl.update(0.0, state())
    for k in range(1, 101):
        last = ctrl.update(0.01 * k, state())
    np.testing.assert_allclose(ctrl.integral_m_s, [-1.0, 0.0, 0.0], atol=1e-9)  # ∫(x - x_d) dt over 1 s
    assert last.force_desired_n[0] == pytest.approx(first.force_desired_n[0] + 1.0)  # + m k_i * 1 m s


def test_integral_is_bounded(min_jerk):
    ctrl = se3(min_jerk([1, 0, 5], [1, 0, 5]), INTEGRAL)
    for k in range(0, 1001):  # 10 s of a 1 m error: unbounded it would add 10 m/s²
        cmd = ctrl.update(0.01 * k, state())
    assert cmd.force_desired_n[0] == pytest.approx(4.0 + 2.0)  # k_x e + integral_limit


def test_integral_holds_along_axes_reported_saturated(min_jerk):
    ctrl = se3(min_jerk([1, 1, 5], [1, 1, 5]), INTEGRAL)
    ctrl.update(0.0, state())
    for k in range(1, 51):
        ctrl.set_output_saturation(force_axes=(True, False, False))
        ctrl.update(0.01 * k, state())
    np.testing.assert_allclose(ctrl.integral_m_s, [0.0, -0.5, 0.0], atol=1e-9)


def test_plain_se3_from_the_factory_has_no_integral_even_with_integral_gains(min_jerk):
    cfg = load_config(CONFIG)
    ctrl = make_controller("se3", cfg, min_jerk([1, 0, 5], [1, 0, 5]), gains=INTEGRAL)
    for k in range(0, 101):
        cmd = ctrl.update(0.01 * k, state())
    assert cmd.force_desired_n[0] == pytest.approx(4.0)
    with_integral = make_controller("se3-integral", cfg, min_jerk([1, 0, 5], [1, 0, 5]), gains=INTEGRAL)
    for k in range(0, 101):
        cmd = with_integral.update(0.01 * k, state())
    assert cmd.force_desired_n[0] == pytest.approx(5.0)
