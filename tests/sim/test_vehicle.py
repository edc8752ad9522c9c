"""The vehicle core without sockets: modes, arming, offboard rules, commands, parameters, telemetry, loops."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from offboard import frames
from offboard.px4.modes import custom_mode, split_custom_mode
from sim_bridge.px4 import Mode, mode_from_main_sub
from sim_bridge.vehicle import Vehicle

from .conftest import ack_of, attitude_sp, command, from_gcs, run, sim_config, texts

ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mav.MAV_CMD_DO_SET_MODE


def altitude(v: Vehicle) -> float:
    return -float(v.true_state().position_ned_m[2])


def test_custom_mode_is_main_shl_16_or_sub_shl_24():
    assert Mode.OFFBOARD.custom_mode == 6 << 16
    assert Mode.AUTO_LOITER.custom_mode == (4 << 16) | (3 << 24)
    assert Mode.AUTO_LAND.custom_mode == custom_mode(4, 6)
    assert split_custom_mode(Mode.AUTO_TAKEOFF.custom_mode) == (4, 2)
    assert mode_from_main_sub(3, 0) is Mode.POSCTL
    assert mode_from_main_sub(4, 4) is None  # mission: not emulated


def test_heartbeat_is_px4_quadrotor_with_custom_mode_and_armed_flag(vehicle):
    hb = vehicle.heartbeat()
    assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == Mode.AUTO_LOITER.custom_mode
    command(vehicle, ARM, 1)
    assert vehicle.heartbeat().base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED


def test_arming_refused_without_position_estimate():
    v = Vehicle(sim_config())
    replies = command(v, ARM, 1)
    assert ack_of(replies, ARM) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert not v.armed
    assert any("position" in t for t in texts(replies))


def test_arming_forced_bypasses_checks():
    v = Vehicle(sim_config())
    assert ack_of(command(v, ARM, 1, 21196), ARM) == mav.MAV_RESULT_ACCEPTED
    assert v.armed


def test_arm_accepted_after_estimator_init_and_sets_home(vehicle):
    assert ack_of(command(vehicle, ARM, 1), ARM) == mav.MAV_RESULT_ACCEPTED
    assert vehicle.armed
    np.testing.assert_allclose(vehicle.home_ned_m, [0.0, 0.0, 0.0], atol=1e-9)


def test_offboard_switch_refused_without_setpoints(vehicle):
    replies = command(vehicle, SET_MODE, 1, 6, 0)
    assert ack_of(replies, SET_MODE) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert vehicle.mode is Mode.AUTO_LOITER
    assert any("Offboard" in t for t in texts(replies))


def test_offboard_switch_refused_when_setpoints_stopped_longer_than_loss_timeout(vehicle):
    attitude_sp(vehicle, 0.5)
    run(vehicle, 1.2)  # COM_OF_LOSS_T = 1 s
    assert ack_of(command(vehicle, SET_MODE, 1, 6, 0), SET_MODE) == mav.MAV_RESULT_TEMPORARILY_REJECTED


def test_offboard_switch_accepted_with_setpoints_and_heartbeat_shows_it(vehicle):
    attitude_sp(vehicle, 0.5)
    replies = command(vehicle, SET_MODE, 1, 6, 0)
    assert ack_of(replies, SET_MODE) == mav.MAV_RESULT_ACCEPTED
    assert vehicle.mode is Mode.OFFBOARD
    assert any(m.get_type() == "HEARTBEAT" and m.custom_mode == 6 << 16 for m in replies)


@pytest.mark.parametrize(("action", "manual_control", "expected", "word"), [
    (5, False, Mode.AUTO_LOITER, "Hold"), (4, False, Mode.AUTO_LAND, "Land"), (3, False, Mode.AUTO_RTL, "Return"),
    (0, True, Mode.POSCTL, "Position"), (0, False, Mode.AUTO_LOITER, "Hold"), (1, False, Mode.AUTO_LOITER, "Hold")])
def test_offboard_loss_after_com_of_loss_t_takes_configured_action(action, manual_control, expected, word):
    """PX4's fall-through: Position/Altitude/Stabilized need manual control, without it Hold; Return runs (the
    vehicle has a home)."""
    v = Vehicle(sim_config(vehicle={"params": {"COM_OBL_RC_ACT": action, "COM_OF_LOSS_T": 0.5},
                                    "manual_control": manual_control}))
    run(v, 1.2)
    command(v, ARM, 1)
    attitude_sp(v, 0.7)
    command(v, SET_MODE, 1, 6, 0)
    run(v, 1.0, lambda: attitude_sp(v, 0.7))
    v.poll()
    t_last = v.time_s
    run(v, 0.45)
    assert v.mode is Mode.OFFBOARD
    run(v, 0.1)
    assert v.mode is expected
    assert t_last + 0.5 <= v.time_s
    out = texts(v.poll())
    assert any("Offboard lost" in t and word in t for t in out), out
    assert v.offboard_loss_events == 1


def test_every_valid_setpoint_kind_is_proof_of_life(vehicle):
    v = vehicle
    v.handle(from_gcs(mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)))
    assert v.offboard_signal
    run(v, 1.1)
    assert not v.offboard_signal
    v.handle(from_gcs(mav.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [0, 0, 0, 0.4] + [0] * 4)))
    assert v.offboard_signal


def test_attitude_setpoint_above_hover_climbs_and_below_stays_landed(vehicle):
    v = vehicle
    command(v, ARM, 1)
    attitude_sp(v, 0.3)
    command(v, SET_MODE, 1, 6, 0)
    run(v, 1.0, lambda: attitude_sp(v, 0.3))  # hover is 0.49
    assert 0.0 <= altitude(v) < 0.003 and v.plant.on_ground()  # its feet still carry 40 % of the weight
    run(v, 1.0, lambda: attitude_sp(v, 0.7))
    assert altitude(v) > 1.0
    assert v.true_state().velocity_ned_m_s[2] < -1.0
    assert v.landed_state == mav.MAV_LANDED_STATE_IN_AIR


def test_attitude_setpoint_tilt_is_tracked(vehicle):
    v = vehicle
    command(v, ARM, 1)
    q = frames.quat_from_euler_zyx(math.radians(10.0), 0.0, 0.0)
    attitude_sp(v, 0.6, q)
    command(v, SET_MODE, 1, 6, 0)
    run(v, 1.5, lambda: attitude_sp(v, 0.6, q))
    roll = frames.euler_zyx_from_quat(v.true_state().q_ned_frd)[0]
    assert math.degrees(roll) == pytest.approx(10.0, abs=0.5)
    assert v.true_state().velocity_ned_m_s[1] > 0.3  # right side down pushes east


def test_body_rate_setpoint_without_attitude_is_tracked(vehicle):
    v = vehicle
    command(v, ARM, 1)
    send = lambda: attitude_sp(v, 0.55, type_mask=128, rates=(0.0, 0.0, 0.5))  # noqa: E731
    send()
    command(v, SET_MODE, 1, 6, 0)
    run(v, 1.0, send)
    assert v.true_state().omega_frd_rad_s[2] == pytest.approx(0.5, abs=0.05)


def test_hold_keeps_position(flying):
    v = flying
    p0 = v.true_state().position_ned_m.copy()
    run(v, 3.0)
    assert v.mode is Mode.AUTO_LOITER
    np.testing.assert_allclose(v.true_state().position_ned_m, p0, atol=0.1)
    assert np.linalg.norm(v.true_state().velocity_ned_m_s) < 0.1


def test_land_descends_at_land_speed_then_auto_disarms(flying):
    v = flying
    assert ack_of(command(v, mav.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan),
                  mav.MAV_CMD_NAV_LAND) == 0
    assert v.landed_state == mav.MAV_LANDED_STATE_LANDING or v.mode is Mode.AUTO_LAND
    run(v, 2.0)
    assert v.true_state().velocity_ned_m_s[2] == pytest.approx(0.7, abs=0.1)  # MPC_LAND_SPEED
    run(v, 20.0)
    assert v.landed and not v.armed
    out = texts(v.poll())
    assert "Disarmed by landing" in out


def test_disarm_refused_in_air(flying):
    assert ack_of(command(flying, ARM, 0), ARM) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert flying.armed


def test_auto_disarm_when_armed_and_never_taking_off():
    v = Vehicle(sim_config(vehicle={"params": {"COM_DISARM_PRFLT": 2.0}}))
    run(v, 1.2)
    command(v, ARM, 1)
    run(v, 1.9)
    assert v.armed
    run(v, 0.2)
    assert not v.armed


def test_takeoff_climbs_to_mis_takeoff_alt_then_holds(vehicle):
    v = vehicle
    command(v, ARM, 1)
    assert ack_of(command(v, mav.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7), mav.MAV_CMD_NAV_TAKEOFF) == 0
    assert v.mode is Mode.AUTO_TAKEOFF
    run(v, 0.9)
    assert v.loops.thrust_sp == 0.0 and v.plant.on_ground()  # spooling up (COM_SPOOLUP_TIME 1 s): zero thrust
    climb = []  # then the thrust ramp (MPC_TKO_RAMP_T 3 s) lifts it off, and it climbs no faster than MPC_TKO_SPEED
    run(v, 6.0, lambda: climb.append(-float(v.true_state().velocity_ned_m_s[2])))
    assert 1.0 < max(climb) < 1.5 + 0.1
    run(v, 6.0)
    assert v.mode is Mode.AUTO_LOITER
    assert altitude(v) == pytest.approx(2.5, abs=0.15)


def test_position_setpoint_in_offboard_reaches_target(vehicle):
    v = vehicle
    command(v, ARM, 1)
    sp = lambda: v.handle(from_gcs(mav.MAVLink_set_position_target_local_ned_message(  # noqa: E731
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b100111111000, 3.0, -2.0, -4.0, 0, 0, 0, 0, 0, 0, 0.5, 0)))
    sp()
    command(v, SET_MODE, 1, 6, 0)
    run(v, 12.0, sp)
    np.testing.assert_allclose(v.true_state().position_ned_m, [3.0, -2.0, -4.0], atol=0.1)
    assert frames.euler_zyx_from_quat(v.true_state().q_ned_frd)[2] == pytest.approx(0.5, abs=0.02)


def test_hold_with_mass_mismatch_converges_through_integrator():
    v = Vehicle(sim_config(plant={"told": {"mass_kg": 1.2}}))  # plant is 1.5 kg
    run(v, 1.2)
    command(v, ARM, 1)
    command(v, mav.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)
    run(v, 15.0)
    assert altitude(v) == pytest.approx(2.5, abs=0.2)
    assert v.params["MPC_THR_HOVER"] == pytest.approx(1.2 * 9.81 / 30.0)


def _count(v, name, seconds):
    n = 0
    for _ in range(round(seconds / v.dt_s)):
        v.step()
        n += sum(m.get_type() == name for m in v.poll())
    return n


def _set_interval(v, msg_id, interval_us):
    return ack_of(command(v, mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us), mav.MAV_CMD_SET_MESSAGE_INTERVAL)


def test_set_message_interval_changes_and_disables_a_stream(vehicle):
    v = vehicle
    assert _count(v, "ATTITUDE", 1.0) == pytest.approx(100, abs=2)  # PX4's onboard link: 100 Hz
    assert _set_interval(v, mav.MAVLINK_MSG_ID_ATTITUDE, 50_000) == 0
    assert _count(v, "ATTITUDE", 1.0) == pytest.approx(20, abs=1)
    assert _set_interval(v, mav.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
    assert _count(v, "ATTITUDE", 1.0) == 0


@pytest.mark.parametrize(("name", "default_hz"), [
    ("ATTITUDE", 100), ("LOCAL_POSITION_NED", 30), ("GLOBAL_POSITION_INT", 50), ("ODOMETRY", 30),
    ("ATTITUDE_QUATERNION", 50), ("EXTENDED_SYS_STATE", 5), ("HIGHRES_IMU", 50), ("BATTERY_STATUS", 0.5),
])
def test_interval_zero_restores_the_onboard_links_default_rate_after_disable(vehicle, name, default_hz):
    v = vehicle
    msg_id = getattr(mav, f"MAVLINK_MSG_ID_{name}")
    seconds = 4.0
    assert _count(v, name, seconds) == pytest.approx(default_hz * seconds, abs=1)
    assert _set_interval(v, msg_id, -1) == 0
    assert _count(v, name, seconds) == 0
    assert _set_interval(v, msg_id, 0) == 0  # 0: the stream's default rate on this link, as PX4
    assert _count(v, name, seconds) == pytest.approx(default_hz * seconds, abs=1)
    assert _set_interval(v, msg_id, 1e6) == 0  # changed rate, then 0 again: the default, not the last one
    assert _set_interval(v, msg_id, 0) == 0
    assert _count(v, name, seconds) == pytest.approx(default_hz * seconds, abs=1)


def test_normal_link_mode_has_px4s_normal_defaults_and_restores_them():
    v = Vehicle(sim_config(vehicle={"link_mode": "normal", "estimator_init_s": 0.0}))
    assert _count(v, "ATTITUDE", 2.0) == pytest.approx(30, abs=1)  # 15 Hz
    assert _count(v, "ODOMETRY", 2.0) == 0  # not streamed on a ground-station link
    assert _set_interval(v, mav.MAVLINK_MSG_ID_ODOMETRY, 20_000) == 0
    assert _count(v, "ODOMETRY", 2.0) == pytest.approx(100, abs=1)
    assert _set_interval(v, mav.MAVLINK_MSG_ID_ODOMETRY, 0) == 0
    assert _count(v, "ODOMETRY", 2.0) == 0
    assert _set_interval(v, mav.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
    assert _set_interval(v, mav.MAVLINK_MSG_ID_ATTITUDE, 0) == 0
    assert _count(v, "ATTITUDE", 2.0) == pytest.approx(30, abs=1)


def test_configured_stream_rate_is_the_default_that_interval_zero_restores():
    v = Vehicle(sim_config(vehicle={"streams_hz": {"ATTITUDE": 40}, "estimator_init_s": 0.0}))
    assert _set_interval(v, mav.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
    assert _set_interval(v, mav.MAVLINK_MSG_ID_ATTITUDE, 0) == 0
    assert _count(v, "ATTITUDE", 1.0) == pytest.approx(40, abs=1)


def test_heartbeat_and_unknown_stream_intervals_are_refused_failed(vehicle):
    v = vehicle
    assert _set_interval(v, mav.MAVLINK_MSG_ID_HEARTBEAT, -1) == mav.MAV_RESULT_FAILED
    assert _count(v, "HEARTBEAT", 3.0) == pytest.approx(3, abs=1)  # still 1 Hz
    assert _set_interval(v, mav.MAVLINK_MSG_ID_VFR_HUD, 100_000) == mav.MAV_RESULT_FAILED


def test_request_message_autopilot_version_has_capabilities(vehicle):
    replies = command(vehicle, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                      *[math.nan] * 6)
    assert ack_of(replies, mav.MAV_CMD_REQUEST_MESSAGE) == mav.MAV_RESULT_ACCEPTED
    (av,) = [m for m in replies if m.get_type() == "AUTOPILOT_VERSION"]
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    assert av.flight_sw_version >> 24 == 1 and (av.flight_sw_version >> 16) & 0xFF == 14
    replies = command(vehicle, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", "HOME_POSITION"]
    replies = command(vehicle, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert "AUTOPILOT_VERSION" in [m.get_type() for m in replies]


def test_unknown_command_is_unsupported(vehicle):
    assert ack_of(command(vehicle, 31999), 31999) == mav.MAV_RESULT_UNSUPPORTED
    assert vehicle.counters["rx_unsupported_command"] == 1


def test_command_int_is_handled_like_command_long(vehicle):
    attitude_sp(vehicle, 0.5)
    replies = vehicle.handle(from_gcs(mav.MAVLink_command_int_message(
        1, 1, 0, SET_MODE, 0, 0, 1, 6, 0, math.nan, 0, 0, math.nan)))
    assert ack_of(replies, SET_MODE) == mav.MAV_RESULT_ACCEPTED
    assert vehicle.mode is Mode.OFFBOARD


def test_command_ack_is_addressed_to_the_sender(vehicle):
    (ack,) = command(vehicle, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 0, math.nan)
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_commands_for_another_system_are_ignored_and_counted(vehicle):
    assert command(vehicle, ARM, 1, target=7) == []
    assert not vehicle.armed
    assert vehicle.counters["rx_other_target"] == 1
    assert attitude_sp(vehicle, 0.5) == [] and vehicle.offboard_signal
    vehicle.handle(from_gcs(mav.MAVLink_set_attitude_target_message(0, 9, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5)))
    assert vehicle.counters["rx_other_target"] == 2


def _param(v: Vehicle, name: str) -> mav.MAVLink_message:
    (pv,) = v.handle(from_gcs(mav.MAVLink_param_request_read_message(1, 1, name.encode(), -1)))
    assert pv.get_type() == "PARAM_VALUE" and pv.param_id == name
    return pv


def test_param_read_and_set_float(vehicle):
    pv = _param(vehicle, "COM_OF_LOSS_T")
    assert pv.param_value == 1.0 and pv.param_type == mav.MAV_PARAM_TYPE_REAL32
    (pv,) = vehicle.handle(from_gcs(mav.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 0.5,
                                                                   mav.MAV_PARAM_TYPE_REAL32)))
    assert pv.param_value == 0.5 and vehicle.params["COM_OF_LOSS_T"] == 0.5


def test_param_int32_is_encoded_bytewise_like_px4(vehicle):
    pv = _param(vehicle, "COM_OBL_RC_ACT")
    assert pv.param_type == mav.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 0
    wire = struct.unpack("<f", struct.pack("<i", 4))[0]
    (pv,) = vehicle.handle(from_gcs(mav.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", wire,
                                                                   mav.MAV_PARAM_TYPE_INT32)))
    assert vehicle.params["COM_OBL_RC_ACT"] == 4
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4


def test_param_set_out_of_range_or_nan_is_rejected_and_value_kept(vehicle):
    for bad in (100.0, math.nan):
        replies = vehicle.handle(from_gcs(mav.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", bad,
                                                                         mav.MAV_PARAM_TYPE_REAL32)))
        (pv,) = [m for m in replies if m.get_type() == "PARAM_VALUE"]
        assert pv.param_value == 1.0
    assert vehicle.counters["rx_bad_param"] == 2


def test_param_request_list_sends_every_parameter_with_index_and_count(vehicle):
    replies = vehicle.handle(from_gcs(mav.MAVLink_param_request_list_message(1, 1)))
    n = len(vehicle.params)
    assert len(replies) == n >= 30
    assert sorted(m.param_index for m in replies) == list(range(n))
    assert {m.param_count for m in replies} == {n}
    names = {m.param_id for m in replies}
    assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MPC_THR_HOVER", "SIM_MASS_KG", "SIM_THR_MAX_N"} <= names


def test_telemetry_before_estimator_init_has_no_position_and_no_prearm_bit():
    v = Vehicle(sim_config())
    out = {m.get_type(): m for m in v.poll()}
    assert "GLOBAL_POSITION_INT" not in out and "LOCAL_POSITION_NED" not in out
    assert not out["SYS_STATUS"].onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    assert out["GPS_RAW_INT"].fix_type == mav.GPS_FIX_TYPE_NO_FIX


def test_telemetry_is_consistent_with_the_plant(flying):
    v = flying
    out = {m.get_type(): m for m in v.poll(force=tuple(v.streams))}
    s = v.true_state()
    lp = out["LOCAL_POSITION_NED"]
    np.testing.assert_allclose([lp.x, lp.y, lp.z], s.position_ned_m, atol=1e-5)
    aq = out["ATTITUDE_QUATERNION"]
    np.testing.assert_allclose([aq.q1, aq.q2, aq.q3, aq.q4], s.q_ned_frd, atol=1e-6)
    gp = out["GLOBAL_POSITION_INT"]
    assert gp.relative_alt == pytest.approx(-s.position_ned_m[2] * 1000.0, abs=1.0)
    assert gp.alt == pytest.approx((488.0 - s.position_ned_m[2]) * 1000.0, abs=1.0)
    assert out["EXTENDED_SYS_STATE"].landed_state == mav.MAV_LANDED_STATE_IN_AIR
    sysst = out["SYS_STATUS"]
    assert sysst.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    imu = out["HIGHRES_IMU"]
    assert imu.zacc == pytest.approx(-9.81, abs=0.2)  # hovering: the accelerometer reads -g on z
    od = out["ODOMETRY"]
    assert od.time_usec == round(v.time_s * 1e6)
    assert out["BATTERY_STATUS"].battery_remaining < 100
    at = out["ATTITUDE_TARGET"]
    assert 0.3 < at.thrust < 0.7


def test_nan_and_out_of_range_setpoints_are_rejected_counted_and_never_reach_the_plant(vehicle):
    v = vehicle
    command(v, ARM, 1)
    attitude_sp(v, 0.6)
    command(v, SET_MODE, 1, 6, 0)
    bad = [
        mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [math.nan, 0, 0, 0], 0, 0, 0, 0.5),
        mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, math.nan),
        mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 1.5),
        mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [0, 0, 0, 0], 0, 0, 0, 0.5),
        mav.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1, 0, 0, 0], math.inf, 0, 0, 0.5),
        mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111111000, math.nan, 0, 0,
                                                          0, 0, 0, 0, 0, 0, 0, 0),
        mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111000111, 0, 0, 0,
                                                          1e9, 0, 0, 0, 0, 0, 0, 0),
        mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 8, 0b110111111000, 0, 0, 0,
                                                          0, 0, 0, 0, 0, 0, 0, 0),
        mav.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [math.nan, 0, 0, 0.5, 0, 0, 0, 0]),
        mav.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [0, 0, 0, 2.0, 0, 0, 0, 0]),
        mav.MAVLink_set_actuator_control_target_message(0, 1, 1, 1, [0, 0, 0, 0.5, 0, 0, 0, 0]),
    ]
    for m in bad:
        v.handle(from_gcs(m))
        run(v, 0.02)
    assert v.counters["rx_bad_setpoint"] == len(bad)
    s = v.true_state()
    assert all(np.all(np.isfinite(a)) for a in (s.position_ned_m, s.velocity_ned_m_s, s.q_ned_frd))
    assert isinstance(v.setpoint.thrust, float) and v.setpoint.thrust == 0.6  # the last good one


def test_actuator_controls_on_paper_plant_are_body_torques_normalized_by_limits():
    from offboard.dynamics import paper_plant
    from offboard.dynamics.rk4 import rk4_step
    cfg = sim_config(plant={"model": "paper", "ground_contact": False, "initial_position_ned_m": [0, 0, -5]},
                     vehicle={"estimator_init_s": 0.0})
    v = Vehicle(cfg)
    command(v, ARM, 1)
    controls = np.array([0.1, -0.05, 0.02, 0.4], dtype=np.float32)
    v.handle(from_gcs(mav.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, list(controls) + [0] * 4)))
    command(v, SET_MODE, 1, 6, 0)
    x0 = v.plant.x.copy()
    v.step()
    tau_frd = controls[:3].astype(float) * np.array([20.0, 20.0, 20.0])  # max_torque_nm of the paper plant
    tau_gen = frames.generalized_from_body_torque(x0[6:9].copy(), tau_frd)
    expected = rk4_step(paper_plant.plant_derivative_held_input, 0.0, x0, 0.01,
                    (cfg.plant.paper, float(controls[3]) * 30.0, tau_gen))
    np.testing.assert_allclose(v.plant.x, expected, rtol=0, atol=1e-14)
    assert v.params["SIM_TAU_MAX_R"] == 20.0 and v.params["SIM_THR_MAX_N"] == 30.0


def test_ping_is_answered(vehicle):
    (p,) = vehicle.handle(from_gcs(mav.MAVLink_ping_message(123, 7, 0, 0)))
    assert (p.time_usec, p.seq, p.target_system) == (123, 7, 255)


def test_garbage_fields_never_raise(vehicle):
    m = from_gcs(mav.MAVLink_command_long_message(1, 1, ARM, 0, math.nan, 0, 0, 0, 0, 0, 0))
    assert ack_of(vehicle.handle(m), ARM) == mav.MAV_RESULT_DENIED
    m = from_gcs(mav.MAVLink_command_long_message(1, 1, SET_MODE, 0, math.inf, math.nan, 0, 0, 0, 0, 0))
    assert ack_of(vehicle.handle(m), SET_MODE) == mav.MAV_RESULT_DENIED
