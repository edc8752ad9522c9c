"""Setpoints: the attitude's thrust axis along the desired force for any yaw, normalization, saturation."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from offboard.frames import attitude_from_thrust_direction, euler_zyx_from_quat, paper_to_ned, thrust_axis_ned
from offboard.service.config import ServiceConfig, VehicleModel
from offboard.service.setpoints import (
    IGNORE_BODY_RATES,
    attitude_setpoint,
    level_hover_attitude,
    saturate_tilt,
    tilt_of,
    torque_setpoint,
)


def _cmd(force_paper, yaw, thrust_n=None, tau_body=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    f = np.asarray(force_paper, dtype=float)
    q = attitude_from_thrust_direction(paper_to_ned(f), yaw)
    return SimpleNamespace(thrust_n=float(np.linalg.norm(f)) if thrust_n is None else thrust_n, q_ned_frd=q,
                           force_desired_n=f, eta_desired_rad=np.array([yaw, 0.0, 0.0]),
                           tau_body_frd_nm=np.asarray(tau_body, dtype=float),
                           body_rates_desired_frd_rad_s=np.asarray(rates, dtype=float))


@pytest.mark.parametrize("yaw", [0.0, 0.9, -2.5])
def test_attitude_thrust_axis_points_along_desired_force_for_any_yaw(yaw: float) -> None:
    force = np.array([1.5, -2.0, 9.0])  # paper frame: north, east, up
    sp = attitude_setpoint(_cmd(force, yaw), ServiceConfig())
    axis = thrust_axis_ned(sp.q_ned_frd)
    np.testing.assert_allclose(axis, paper_to_ned(force) / np.linalg.norm(force), atol=1e-9)
    assert euler_zyx_from_quat(sp.q_ned_frd)[2] == pytest.approx(yaw, abs=0.05)
    assert not sp.tilt_saturated and sp.type_mask == IGNORE_BODY_RATES


def test_attitude_tilt_is_saturated_keeping_heading_of_the_force() -> None:
    cfg = ServiceConfig(max_tilt_rad=math.radians(30.0))
    force = np.array([10.0, 10.0, 5.0])
    sp = attitude_setpoint(_cmd(force, 0.7), cfg)
    assert sp.tilt_saturated
    assert tilt_of(sp.q_ned_frd) == pytest.approx(math.radians(30.0), abs=1e-9)
    axis = thrust_axis_ned(sp.q_ned_frd)
    assert math.atan2(axis[1], axis[0]) == pytest.approx(math.atan2(force[1], force[0]), abs=1e-9)


def test_saturate_tilt_turns_a_downward_force_up() -> None:
    f, sat = saturate_tilt(np.array([3.0, 0.0, 4.0]), math.radians(20.0))  # NED: pointing down
    assert sat and f[2] < 0.0
    assert math.degrees(math.acos(-f[2] / np.linalg.norm(f))) == pytest.approx(20.0)


def test_hover_thrust_model_normalizes_weight_to_hover_thrust() -> None:
    cfg = ServiceConfig(vehicle=VehicleModel(mass_kg=1.5, hover_thrust=0.42))
    sp = attitude_setpoint(_cmd([0, 0, 1.5 * 9.81], 0.0), cfg)
    assert sp.thrust == pytest.approx(0.42)


def test_max_thrust_model_and_thrust_saturation() -> None:
    cfg = ServiceConfig(vehicle=VehicleModel(thrust_model="max", max_thrust_n=30.0), thrust_max=0.8)
    assert attitude_setpoint(_cmd([0, 0, 15.0], 0.0), cfg).thrust == pytest.approx(0.5)
    sp = attitude_setpoint(_cmd([0, 0, 29.0], 0.0), cfg)
    assert sp.thrust == pytest.approx(0.8) and sp.thrust_saturated


def test_torque_setpoint_normalized_by_vehicle_limits() -> None:
    cfg = ServiceConfig(vehicle=VehicleModel(max_thrust_n=20.0, max_torque_nm=np.array([2.0, 4.0, 1.0])))
    sp = torque_setpoint(_cmd([0, 0, 10.0], 0.0, tau_body=(1.0, -2.0, 3.0)), cfg)
    np.testing.assert_allclose(sp.torque, [0.5, -0.5, 1.0])
    assert sp.thrust == pytest.approx(0.5) and sp.torque_saturated


def test_failsafe_setpoint_is_level_at_current_heading_with_hover_thrust() -> None:
    sp = level_hover_attitude(1.2, ServiceConfig())
    roll, pitch, yaw = euler_zyx_from_quat(sp.q_ned_frd)
    assert (roll, pitch) == pytest.approx((0.0, 0.0), abs=1e-12) and yaw == pytest.approx(1.2)
    assert sp.thrust == pytest.approx(0.5)


def test_feedforward_rates_are_sent_only_when_switched_on_and_the_tilt_is_not_saturated() -> None:
    rates = (0.1, -0.2, 0.05)
    cmd = _cmd([1.0, 0.5, 9.0], 0.3, rates=rates)
    off = attitude_setpoint(cmd, ServiceConfig())
    assert off.type_mask == IGNORE_BODY_RATES and not np.any(off.body_rates_frd_rad_s)
    on = attitude_setpoint(cmd, ServiceConfig(feedforward_rates=True))
    assert on.type_mask == 0 and np.array_equal(on.body_rates_frd_rad_s, rates)
    np.testing.assert_array_equal(on.q_ned_frd, off.q_ned_frd)
    saturated = attitude_setpoint(_cmd([10.0, 10.0, 5.0], 0.3, rates=rates),
                                  ServiceConfig(feedforward_rates=True, max_tilt_rad=math.radians(30.0)))
    assert saturated.tilt_saturated and saturated.type_mask == IGNORE_BODY_RATES
    bad = attitude_setpoint(_cmd([1.0, 0.5, 9.0], 0.3, rates=(math.nan, 0.0, 0.0)),
                            ServiceConfig(feedforward_rates=True))
    assert bad.type_mask == IGNORE_BODY_RATES and not np.any(bad.body_rates_frd_rad_s)
