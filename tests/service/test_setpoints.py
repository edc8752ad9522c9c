"""Setpoints: the attitude's thrust axis along the desired force for any yaw, normalization, saturation."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from offboard.frames import (
    attitude_from_thrust_direction,
    euler_zyx_from_quat,
    paper_to_ned,
    quat_from_euler_zyx,
    rotation_from_quat,
    thrust_axis_ned,
)
from offboard.service.config import GRAVITY_M_S2, ServiceConfig, VehicleModel
from offboard.service.setpoints import (
    IGNORE_BODY_RATES,
    attitude_setpoint,
    current_attitude_hover,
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


def test_saturate_tilt_turns_a_downward_force_up_with_the_minimum_vertical_force() -> None:
    f, shortened, raised = saturate_tilt(np.array([3.0, 0.0, 4.0]), math.radians(20.0), 2.0)  # NED: pointing down
    assert raised and shortened
    assert -f[2] == pytest.approx(2.0)
    assert math.degrees(math.acos(-f[2] / np.linalg.norm(f))) == pytest.approx(20.0)
    assert f[1] == 0.0 and f[0] > 0.0  # heading of the horizontal part kept


def _vertical_force_sent_n(sp, cfg: ServiceConfig) -> float:
    """The upward force (N) the vehicle produces for an attitude setpoint (thrust model inverted)."""
    thrust_n = sp.thrust / cfg.vehicle.normalized_thrust(1.0)
    return float(-thrust_axis_ned(sp.q_ned_frd)[2] * thrust_n)


def _vertical_acceleration_m_s2(sp, cfg: ServiceConfig) -> float:
    return _vertical_force_sent_n(sp, cfg) / cfg.vehicle.mass_kg - GRAVITY_M_S2


@pytest.mark.parametrize("yaw", [0.0, 1.1])
def test_tilt_saturation_keeps_the_vertical_force_of_the_demand(yaw: float) -> None:
    # The demand of a law far from its horizontal reference: 20 N north, 5 N east, the weight up.
    cfg = ServiceConfig(max_tilt_rad=math.radians(35.0))
    force = np.array([20.0, 5.0, 9.81])
    sp = attitude_setpoint(_cmd(force, yaw), cfg)
    assert sp.tilt_saturated and not sp.thrust_saturated
    assert math.degrees(tilt_of(sp.q_ned_frd)) == pytest.approx(35.0, abs=1e-6)
    assert _vertical_force_sent_n(sp, cfg) == pytest.approx(9.81, rel=0.01)
    assert abs(_vertical_acceleration_m_s2(sp, cfg)) < 0.1  # it neither climbs nor sinks
    axis = thrust_axis_ned(sp.q_ned_frd)
    assert math.atan2(axis[1], axis[0]) == pytest.approx(math.atan2(5.0, 20.0), abs=1e-9)
    y_body_ned = rotation_from_quat(sp.q_ned_frd)[:, 1]  # heading ψ_d in the plane of body x and z
    assert y_body_ned @ np.array([math.cos(yaw), math.sin(yaw), 0.0]) == pytest.approx(0.0, abs=1e-9)
    assert sp.force_axes_saturated == (True, True, False)


def test_a_demand_within_the_limits_is_sent_untouched() -> None:
    cfg = ServiceConfig(max_tilt_rad=math.radians(35.0))
    cmd = _cmd([3.0, -2.0, 9.81], 0.4)
    sp = attitude_setpoint(cmd, cfg)
    np.testing.assert_array_equal(sp.q_ned_frd, cmd.q_ned_frd)
    assert sp.thrust == pytest.approx(cfg.vehicle.normalized_thrust(cmd.thrust_n))
    assert not (sp.tilt_saturated or sp.thrust_saturated)
    assert sp.force_axes_saturated == (False, False, False)


def test_a_downward_demand_gets_the_minimum_vertical_force() -> None:
    cfg = ServiceConfig(min_vertical_force_frac=0.3)
    sp = attitude_setpoint(_cmd([1.0, 0.0, -4.0], 0.0, thrust_n=4.1), cfg)
    assert sp.tilt_saturated
    assert _vertical_force_sent_n(sp, cfg) == pytest.approx(0.3 * 9.81, rel=1e-9)
    assert tilt_of(sp.q_ned_frd) <= cfg.max_tilt_rad + 1e-9
    assert sp.force_axes_saturated[2]


def test_thrust_is_clipped_after_the_tilt_saturation() -> None:
    cfg = ServiceConfig(max_tilt_rad=math.radians(35.0), thrust_max=0.6)
    sp = attitude_setpoint(_cmd([30.0, 0.0, 14.0], 0.0), cfg)
    # saturated force: 14 N up, 14 tan 35° N north, |F| = 14 / cos 35° = 17.1 N -> 0.87 > thrust_max
    assert sp.tilt_saturated and sp.thrust_saturated
    assert sp.thrust == pytest.approx(0.6)
    assert math.degrees(tilt_of(sp.q_ned_frd)) == pytest.approx(35.0, abs=1e-6)  # the clip keeps the direction
    assert sp.force_axes_saturated == (True, False, True)
    below = attitude_setpoint(_cmd([30.0, 0.0, 14.0], 0.0), ServiceConfig(max_tilt_rad=math.radians(35.0)))
    assert not below.thrust_saturated
    assert below.thrust == pytest.approx(0.5 * (14.0 / math.cos(math.radians(35.0))) / 9.81)


def test_thrust_clip_alone_flags_every_loaded_axis() -> None:
    cfg = ServiceConfig(thrust_max=0.5)
    sp = attitude_setpoint(_cmd([2.0, 0.0, 15.0], 0.0), cfg)
    assert sp.thrust_saturated and not sp.tilt_saturated
    assert sp.force_axes_saturated == (True, False, True)  # no east demand: nothing withheld there


def test_torque_setpoint_reports_saturated_axes_in_the_laws_angle_order() -> None:
    cfg = ServiceConfig(vehicle=VehicleModel(max_thrust_n=20.0, max_torque_nm=np.array([2.0, 4.0, 1.0])))
    sp = torque_setpoint(_cmd([0, 0, 10.0], 0.0, tau_body=(3.0, -2.0, 0.5)), cfg)  # only FRD x (roll) clipped
    assert sp.torque_axes_saturated == (False, False, True)  # (ψ, θ, φ): φ is the roll
    assert sp.force_axes_saturated == (False, False, False)
    sp = torque_setpoint(_cmd([0, 0, 25.0], 0.0, tau_body=(0.0, 0.0, -1.5)), cfg)
    assert sp.torque_axes_saturated == (True, False, False)
    assert sp.thrust_saturated and sp.force_axes_saturated == (True, True, True)


def test_current_attitude_hover_holds_the_vehicles_attitude_at_hover_thrust() -> None:
    cfg = ServiceConfig(vehicle=VehicleModel(mass_kg=1.5, hover_thrust=0.42))
    q = quat_from_euler_zyx(0.1, -0.05, 2.0)
    sp = current_attitude_hover(2.0 * q, cfg)  # normalized
    np.testing.assert_allclose(sp.q_ned_frd, q, atol=1e-12)
    assert sp.thrust == pytest.approx(0.42)
    assert sp.type_mask == IGNORE_BODY_RATES and not np.any(sp.body_rates_frd_rad_s)
    assert not (sp.tilt_saturated or sp.thrust_saturated)
    with pytest.raises(ValueError, match="quaternion"):
        current_attitude_hover(np.array([math.nan, 0.0, 0.0, 0.0]), cfg)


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


def test_min_vertical_force_key_is_read_from_the_service_config_and_checked(tmp_path) -> None:
    from offboard.configtools import ConfigError
    from offboard.service.config import load_service_config

    p = tmp_path / "s.yaml"
    p.write_text("safety:\n  min_vertical_force_frac: 0.4\n")
    assert load_service_config(p).min_vertical_force_frac == 0.4
    for bad, problem in (("0", "must be > 0"), ("1.5", "must be <= 1")):
        p.write_text(f"safety:\n  min_vertical_force_frac: {bad}\n")
        with pytest.raises(ConfigError) as info:
            load_service_config(p)
        assert str(info.value) == f"{p}: safety.min_vertical_force_frac: {problem}, got {float(bad):g}"


def test_thrust_at_current_tilt_gives_the_demanded_vertical_force_while_the_attitude_lags() -> None:
    cfg = ServiceConfig(max_tilt_rad=math.radians(35.0))
    cmd = _cmd([6.0, 0.0, 9.81], 0.0)  # about 31° of tilt demanded
    level = np.array([1.0, 0.0, 0.0, 0.0])
    at_tilt = np.asarray(cmd.q_ned_frd, dtype=float)
    # still level: only the vertical part is asked for, not the tilted force's magnitude (which would climb)
    sp_level = attitude_setpoint(cmd, cfg, level)
    assert sp_level.thrust == pytest.approx(cfg.vehicle.normalized_thrust(9.81))
    # at the commanded tilt: the magnitude, as the law computed it
    sp_tilted = attitude_setpoint(cmd, cfg, at_tilt)
    assert sp_tilted.thrust == pytest.approx(cfg.vehicle.normalized_thrust(cmd.thrust_n))
    # tilted beyond the limit (recovering): no more than the limit's thrust
    over = quat_from_euler_zyx(math.radians(70.0), 0.0, 0.0)
    sp_over = attitude_setpoint(cmd, cfg, over)
    assert sp_over.thrust == pytest.approx(cfg.vehicle.normalized_thrust(9.81 / math.cos(math.radians(35.0))))
    # switched off: the magnitude whatever the attitude
    off = ServiceConfig(max_tilt_rad=math.radians(35.0), thrust_at_current_tilt=False)
    assert attitude_setpoint(cmd, off, level).thrust == pytest.approx(cfg.vehicle.normalized_thrust(cmd.thrust_n))
