"""The ground phases' pure parts (``offboard.service.ground``): PX4's take-off thrust ramp, lift-off and touchdown
detection, the climb and the descent, where a reference is joined in the air, and the bumpless hand-over of the
lift-off thrust to each controller's integral."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offboard.baselines.se3 import Se3Controller, Se3Gains, Se3Params
from offboard.config import load_config
from offboard.configtools import REPO_ROOT as REPO
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.control.types import VehicleState
from offboard.missions import load_mission
from offboard.references import hover
from offboard.service.config import ServiceConfig, VehicleModel
from offboard.service.ground import (
    GroundSettings,
    LiftOffDetector,
    TouchdownDetector,
    climb_reference,
    descent_reference,
    entry_time_s,
    ground_settings_for,
    lift_off_integral_force_n,
    takeoff_thrust,
)

G = 9.81


def test_takeoff_thrust_is_zero_for_the_spool_up_then_px4s_linear_ramp_then_held() -> None:
    g = GroundSettings(spoolup_s=1.0, ramp_s=3.0, takeoff_speed_m_s=1.5, z_vel_p_acc=4.0, hover_thrust=0.5,
                       thrust_max=0.95)
    end = 0.5 * (1.0 + 4.0 * 1.5 / G)  # PX4's ramp ends at the thrust of a climb at MPC_TKO_SPEED
    assert g.ramp_end_thrust == pytest.approx(end)
    assert takeoff_thrust(g, 0.0) == 0.0 and takeoff_thrust(g, 0.999) == 0.0
    assert takeoff_thrust(g, 2.5) == pytest.approx(end * 1.5 / 3.0)
    assert takeoff_thrust(g, 4.0) == pytest.approx(end) and takeoff_thrust(g, 60.0) == pytest.approx(end)
    heavy = GroundSettings(hover_thrust=0.8, thrust_max=0.95)
    assert heavy.ramp_end_thrust == 0.95  # never above the service's thrust limit


def test_ground_settings_come_from_the_vehicles_parameters_with_px4_defaults_for_the_rest() -> None:
    cfg = ServiceConfig(vehicle=VehicleModel(mass_kg=1.5, hover_thrust=0.49))
    g = ground_settings_for(cfg, {"MPC_TKO_SPEED": 2.0, "MPC_LAND_SPEED": 0.9, "MPC_TILTMAX_LND": 10.0})
    assert (g.takeoff_speed_m_s, g.land_speed_m_s, g.tilt_max_rad) == (2.0, 0.9, pytest.approx(math.radians(10)))
    assert (g.spoolup_s, g.ramp_s, g.takeoff_altitude_m) == (1.0, 3.0, 2.5)  # PX4's defaults
    assert g.hover_thrust == pytest.approx(0.49)
    torque = ground_settings_for(ServiceConfig(output="torque", vehicle=VehicleModel(mass_kg=1.0, max_thrust_n=40.0)),
                                 {})
    assert torque.hover_thrust == pytest.approx(G / 40.0)  # the torque output normalizes by the maximum thrust
    assert ground_settings_for(ServiceConfig(takeoff_altitude_m=1.2), {"MIS_TAKEOFF_ALT": 5.0}).takeoff_altitude_m \
        == 1.2


def test_lift_off_is_not_the_estimates_noise_but_a_climb_that_lasts() -> None:
    rng = np.random.default_rng(3)
    still = LiftOffDetector()
    # a vehicle at rest, its estimate with the default vehicle's noise (1 cm, 2 cm/s): 20 minutes of samples
    assert not any(still.update(0.01 * k, float(rng.normal(0, 0.01)), float(rng.normal(0, 0.02)))
                   for k in range(120_000))
    rising = LiftOffDetector()
    t = np.arange(0.0, 1.0, 0.01)
    climb = 2.0 * t  # lifted off at t = 0, accelerating at 2 m/s²
    found = next(k for k in range(t.size) if rising.update(float(t[k]), float(t[k] ** 2), float(climb[k])))
    assert 0.05 <= t[found] <= 0.08  # three samples above 0.1 m/s
    assert rising.climb.acceleration_m_s2() == pytest.approx(2.0, rel=1e-6)


def test_touchdown_is_a_vehicle_that_stopped_while_its_reference_descends() -> None:
    d = TouchdownDetector(0.7)
    assert not d.update(-0.7, -0.7) and not d.update(-0.68, -0.7)  # descending with its reference
    assert not d.update(0.0, -0.2)  # the reference speeding up at the start of the descent: not yet
    assert not d.update(-0.1, -0.7)  # stopped: one sample
    assert d.update(-0.05, -0.7)  # two in a row


def test_the_lift_off_integral_is_the_thrust_beyond_the_laws_model() -> None:
    # a vehicle of 1.65 kg lifting off at 1.2 m/s² while the law is told 1.5 kg
    thrust = 1.65 * (G + 1.2)
    assert lift_off_integral_force_n(thrust, 1.5, 1.2) == pytest.approx(0.15 * (G + 1.2))


def test_the_climb_starts_at_the_vehicles_state_and_arrives_at_rest_at_the_takeoff_height() -> None:
    ref = climb_reference(10.0, np.array([1.0, 2.0, 0.04]), np.array([0.0, 0.0, 0.3]), 0.9, 2.5, 1.5, 0.4)
    s0, s1 = ref.sample(10.0), ref.sample(ref.tf_s)
    np.testing.assert_allclose(s0.position_m, [1.0, 2.0, 0.04])
    np.testing.assert_allclose(s0.velocity_m_s, [0.0, 0.0, 0.3], atol=1e-12)
    assert s0.acceleration_m_s2[2] == pytest.approx(0.9)
    np.testing.assert_allclose(s1.position_m, [1.0, 2.0, 2.5], atol=1e-9)
    np.testing.assert_allclose(s1.velocity_m_s, 0.0, atol=1e-9)
    speeds = ref.sample_many(np.linspace(10.0, ref.tf_s, 400))[:, 5]
    assert 1.2 < speeds.max() <= 1.5 + 1e-9  # at most MPC_TKO_SPEED
    assert s0.yaw_rad == pytest.approx(0.4) and ref.sample(ref.tf_s + 5.0).position_m[2] == pytest.approx(2.5)


def test_the_descent_reaches_the_landing_speed_and_goes_on_below_the_ground() -> None:
    ref = descent_reference(5.0, np.array([3.0, 1.0, 4.0]), 0.7, 0.0, 0.2)
    assert ref.sample(5.0).velocity_m_s[2] == 0.0
    rows = ref.sample_many(np.linspace(6.0, 10.0, 50))
    np.testing.assert_allclose(rows[:, 5], -0.7, atol=1e-9)
    np.testing.assert_allclose(rows[:, 0:2], [[3.0, 1.0]] * 50)
    assert ref.sample(ref.tf_s).position_m[2] == pytest.approx(-2.0)  # LANDING_DEPTH_M below the ground


def test_a_reference_that_starts_on_the_ground_is_joined_where_it_first_reaches_the_takeoff_height() -> None:
    paper, _ = load_mission(REPO / "configs" / "missions" / "paper_segment.yaml")
    t = entry_time_s(paper, 2.5)
    assert paper.sample(t).position_m[2] == pytest.approx(2.5, abs=0.05) and 20.0 < t < 30.0
    above = hover(np.array([0.0, 0.0, 3.0]))
    assert entry_time_s(above, 2.5) == above.t0_s


def _rest(z_up_m: float) -> VehicleState:
    return VehicleState(np.array([0.0, 0.0, z_up_m]), np.zeros(3), np.zeros(3), np.zeros(3))


def test_the_law_started_from_the_lift_off_integral_asks_the_lift_off_thrust_at_once() -> None:
    scenario = load_config(REPO / "configs" / "airframe.yaml")
    law = NeuroAdaptiveBackstepping(scenario.law, hover(np.array([0.0, 0.0, 0.05])))
    m = scenario.law.mass_kg
    law.set_integral_force(np.array([0.0, 0.0, 1.7]))
    cmd = law.update(3.0, _rest(0.05))
    assert cmd.force_desired_n[2] == pytest.approx(m * G + 1.7, rel=1e-9)
    law.restart()  # a restart clears the integrals: the next start is from zero
    assert law.update(4.0, _rest(0.05)).force_desired_n[2] == pytest.approx(m * G, rel=1e-9)


def test_se3_with_an_integral_starts_from_the_lift_off_force_and_plain_se3_has_none() -> None:
    params = Se3Params(1.5, G, np.array([0.03, 0.03, 0.05]), Se3Gains(k_i_1_s3=np.array([0.5, 0.5, 1.0])))
    c = Se3Controller(params, hover(np.array([0.0, 0.0, 0.05])))
    c.set_integral_force(np.array([0.0, 0.0, 1.2]))
    assert c.update(0.0, _rest(0.05)).thrust_n == pytest.approx(1.5 * G + 1.2, rel=1e-9)
    plain = Se3Controller(Se3Params(1.5, G, np.array([0.03, 0.03, 0.05])), hover(np.array([0.0, 0.0, 0.05])))
    plain.set_integral_force(np.array([0.0, 0.0, 1.2]))
    assert plain.update(0.0, _rest(0.05)).thrust_n == pytest.approx(1.5 * G, rel=1e-9)
