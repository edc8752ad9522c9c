"""The auto modes' moves as PX4 flies them: DO_REPOSITION in Hold (the line move at cruise speed), Return (its
phases, the cone rule, the landing), without sockets. Expected numbers come from PX4's parameters and rules
(docs/emulator.md), not from the emulator's own formulas."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge import telemetry as tm
from sim_bridge.moves import LineMove, MoveLimits, line_limits, trapezoid, trapezoid_at
from sim_bridge.px4 import Mode
from sim_bridge.rtl import ReturnToLaunch, RtlParams, RtlPhase, return_altitude_m
from sim_bridge.vehicle import Vehicle

from .conftest import ack_of, command, from_gcs, run, sim_config, texts

ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mav.MAV_CMD_DO_SET_MODE
TAKEOFF = mav.MAV_CMD_NAV_TAKEOFF
REPOSITION = mav.MAV_CMD_DO_REPOSITION
RTL = mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAN = math.nan
LIMITS = MoveLimits(cruise_m_s=5.0, up_m_s=3.0, down_m_s=1.5, acc_hor_m_s2=3.0, acc_up_m_s2=4.0, acc_down_m_s2=3.0,
                    xy_err_max_m=2.0, yaw_rate_max_rad_s=math.radians(45.0), heading_radius_m=2.0)


def _height(v: Vehicle) -> float:
    return -float(v.true_state().position_ned_m[2])


def _hovering(params: dict | None = None, **vehicle) -> Vehicle:
    """Armed, taken off with NAV_TAKEOFF (MIS_TAKEOFF_ALT, 2.5 m) and settled in Hold."""
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.5, "params": params or {}, **vehicle}))
    run(v, 0.6)
    assert ack_of(command(v, ARM, 1), ARM) == mav.MAV_RESULT_ACCEPTED
    assert ack_of(command(v, TAKEOFF, *[NAN] * 7), TAKEOFF) == mav.MAV_RESULT_ACCEPTED
    run(v, 12.0)
    assert v.mode is Mode.AUTO_LOITER and _height(v) == pytest.approx(2.5, abs=0.1)
    v.poll()
    return v


def _latlon(v: Vehicle, north_m: float, east_m: float = 0.0) -> tuple[float, float]:
    lat, lon, _ = tm.geodetic_from_ned(v.cfg.vehicle.home, np.array([north_m, east_m, 0.0]))
    return lat, lon


def _reposition_int(v: Vehicle, lat: float, lon: float, alt_amsl_m: float, speed: float = NAN, flags: int = 1,
                    yaw_rad: float = NAN, frame: int = mav.MAV_FRAME_GLOBAL) -> list[mav.MAVLink_message]:
    """DO_REPOSITION as MAVSDK's goto_location sends it (COMMAND_INT, degE7)."""
    return v.handle(from_gcs(mav.MAVLink_command_int_message(
        1, 1, frame, REPOSITION, 0, 0, speed, flags, NAN, yaw_rad, round(lat * 1e7), round(lon * 1e7), alt_amsl_m)))


def _fly(v: Vehicle, seconds: float, rec: dict[str, list] | None = None) -> dict[str, list]:
    """Step ``seconds`` (or until disarmed), recording into ``rec`` the true horizontal speed, height, position and
    vertical speed, Return's phase and EXTENDED_SYS_STATE's landed state."""
    rec = {k: [] for k in ("speed_xy", "height", "north", "east", "vz", "phase", "landed_state")} if rec is None \
        else rec
    for _ in range(round(seconds / v.dt_s)):
        v.step()
        t = v.true_state()
        rec["speed_xy"].append(math.hypot(*t.velocity_ned_m_s[:2]))
        rec["height"].append(-float(t.position_ned_m[2]))
        rec["north"].append(float(t.position_ned_m[0]))
        rec["east"].append(float(t.position_ned_m[1]))
        rec["vz"].append(float(t.velocity_ned_m_s[2]))
        rec["phase"].append(v.rtl_phase)
        rec["landed_state"].append(v.landed_state)
        if not v.armed:
            break
    return rec


# ---------------------------------------------------------------------------------------------- the line move


def test_a_long_line_accelerates_to_the_cruise_speed_cruises_and_brakes_to_a_stop_at_the_target():
    p = trapezoid(20.0, 0.0, 5.0, 3.0)
    assert p.v_peak_m_s == 5.0
    assert p.duration_s == pytest.approx(20.0 / 5.0 + 5.0 / 3.0)  # L / v + v / a
    assert trapezoid_at(p, p.t_acc_s) == pytest.approx((25.0 / 6.0, 5.0, 0.0))
    assert trapezoid_at(p, 1e3) == (20.0, 0.0, 0.0)


def test_a_short_line_is_a_triangle_and_a_moving_start_keeps_its_speed():
    p = trapezoid(3.0, 0.0, 5.0, 3.0)
    assert p.t_cruise_s == 0.0 and p.v_peak_m_s == pytest.approx(3.0)  # sqrt(a L)
    moving = trapezoid(20.0, 4.0, 5.0, 3.0)
    assert trapezoid_at(moving, 0.0)[1] == 4.0
    too_fast = trapezoid(1.0, 5.0, 5.0, 3.0)  # cannot stop in 1 m from 5 m/s: starts at what can
    assert too_fast.v0_m_s == pytest.approx(math.sqrt(6.0))


def test_the_speed_along_a_line_keeps_its_vertical_part_within_the_auto_climb_and_descent_speeds():
    up = np.array([0.6, 0.0, -0.8])  # 0.8 of the speed upwards: 3 m/s up caps it at 3.75 m/s
    assert line_limits(up, LIMITS) == pytest.approx((3.75, 5.0))
    down = np.array([0.0, 0.6, 0.8])
    assert line_limits(down, LIMITS)[0] == pytest.approx(1.5 / 0.8)
    assert line_limits(np.array([1.0, 0.0, 0.0]), LIMITS) == pytest.approx((5.0, 3.0))


def test_a_lagging_vehicle_slows_the_move_down_and_stops_it_two_metres_behind():
    free, held = (LineMove(np.zeros(3), np.array([20.0, 0.0, 0.0]), LIMITS, 0.0, 0.0) for _ in range(2))
    for _ in range(250):
        free.advance(0.004, free.sample().position_ned_m)  # the vehicle on its setpoint
        held.advance(0.004, np.zeros(3))  # the vehicle stuck at the start
    assert free.sample().position_ned_m[0] == pytest.approx(0.5 * 3.0 * 1.0**2, abs=0.02)
    assert held.sample().position_ned_m[0] <= 2.0 and held.tau_s < free.tau_s


def test_a_move_without_a_heading_turns_towards_its_target_no_faster_than_the_auto_yaw_rate():
    m = LineMove(np.zeros(3), np.array([0.0, 10.0, 0.0]), LIMITS, NAN, 0.0)  # target due east
    yaws = [m.advance(0.004, np.zeros(3)).yaw_rad for _ in range(250)]
    assert yaws[-1] == pytest.approx(math.radians(45.0), abs=0.01)  # 45 deg/s for 1 s
    assert max(np.diff(yaws)) <= math.radians(45.0) * 0.004 + 1e-9


# ---------------------------------------------------------------------------------------------- DO_REPOSITION


def test_reposition_flies_to_the_point_at_the_cruise_speed_and_holds_there():
    v = _hovering()
    lat, lon = _latlon(v, 10.0)
    alt = v.cfg.vehicle.home.altitude_m + 2.5
    assert ack_of(_reposition_int(v, lat, lon, alt, yaw_rad=0.0), REPOSITION) == mav.MAV_RESULT_ACCEPTED
    assert v.mode is Mode.AUTO_LOITER
    rec = _fly(v, 10.0)
    p = v.true_state().position_ned_m
    assert math.hypot(p[0] - 10.0, p[1]) < 0.15 and _height(v) == pytest.approx(2.5, abs=0.1)
    assert 4.7 < max(rec["speed_xy"]) < 5.4  # MPC_XY_CRUISE, not the P gain's 9.5 m/s at a 10 m step
    reached = next(i for i, n in enumerate(rec["north"]) if n > 9.5) * v.dt_s
    assert 10.0 / 5.0 < reached < 10.0 / 5.0 + 5.0 / 3.0 + 1.0  # no faster than L / v; about L / v + v / a
    assert max(rec["north"]) < 10.5  # no overshoot beyond half a metre


def test_reposition_speed_and_heading_come_from_param1_and_param4_in_radians():
    v = _hovering()
    lat, lon = _latlon(v, 0.0, 6.0)
    alt = v.cfg.vehicle.home.altitude_m + 2.5
    assert ack_of(_reposition_int(v, lat, lon, alt, speed=2.0, yaw_rad=math.pi / 2), REPOSITION) == 0
    rec = _fly(v, 7.0)
    # the trapezoid's acceleration steps: the vehicle lags, then catches up about 20 % above the speed
    assert 1.8 < max(rec["speed_xy"]) < 2.6
    assert v.true_state().position_ned_m[1] == pytest.approx(6.0, abs=0.15)
    yaw = tm.wire.euler_zyx_from_quat(v.true_state().q_ned_frd)[2]
    assert yaw == pytest.approx(math.pi / 2, abs=0.03)


def test_reposition_over_command_long_nan_altitude_keeps_the_height_nan_position_keeps_the_point():
    v = _hovering()
    lat, lon = _latlon(v, -4.0, 3.0)
    assert ack_of(command(v, REPOSITION, -1, 1, 0, NAN, lat, lon, NAN), REPOSITION) == mav.MAV_RESULT_ACCEPTED
    _fly(v, 6.0)
    p = v.true_state().position_ned_m
    assert math.hypot(p[0] + 4.0, p[1] - 3.0) < 0.3  # COMMAND_LONG's float latitude: about 1 m resolution
    assert _height(v) == pytest.approx(2.5, abs=0.1)
    alt = v.cfg.vehicle.home.altitude_m + 5.0
    assert ack_of(command(v, REPOSITION, -1, 1, 0, NAN, NAN, NAN, alt), REPOSITION) == mav.MAV_RESULT_ACCEPTED
    _fly(v, 5.0)
    q = v.true_state().position_ned_m
    assert math.hypot(q[0] - p[0], q[1] - p[1]) < 0.15 and _height(v) == pytest.approx(5.0, abs=0.1)


def test_reposition_with_nothing_given_stops_at_the_braking_point():
    v = _hovering()
    lat, lon = _latlon(v, 30.0)
    _reposition_int(v, lat, lon, v.cfg.vehicle.home.altitude_m + 2.5)
    run(v, 3.0)
    assert v.true_state().velocity_ned_m_s[0] > 4.0
    assert ack_of(command(v, REPOSITION, -1, 1, 0, NAN, NAN, NAN, NAN), REPOSITION) == mav.MAV_RESULT_ACCEPTED
    north = v.true_state().position_ned_m[0]
    _fly(v, 6.0)
    assert north < v.true_state().position_ned_m[0] < north + 6.0 < 30.0
    assert np.linalg.norm(v.true_state().velocity_ned_m_s) < 0.2


@pytest.mark.parametrize("flags", [0, 2, 3, NAN])
def test_reposition_without_exactly_the_change_mode_flag_is_unsupported_and_changes_nothing(flags):
    v = _hovering()
    v.set_mode(Mode.AUTO_LAND)
    lat, lon = _latlon(v, 5.0)
    replies = command(v, REPOSITION, -1, flags, 0, NAN, lat, lon, v.cfg.vehicle.home.altitude_m + 2.5)
    assert ack_of(replies, REPOSITION) == mav.MAV_RESULT_UNSUPPORTED
    assert v.mode is Mode.AUTO_LAND and v.loops.move is None


def test_reposition_while_disarmed_changes_the_mode_and_discards_the_point():
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0}))
    v.set_mode(Mode.AUTO_LAND)
    lat, lon = _latlon(v, 5.0)
    replies = command(v, REPOSITION, -1, 1, 0, NAN, lat, lon, v.cfg.vehicle.home.altitude_m + 3.0)
    assert ack_of(replies, REPOSITION) == mav.MAV_RESULT_ACCEPTED
    assert v.mode is Mode.AUTO_LOITER and v.loops.move is None
    command(v, ARM, 1)
    run(v, 5.0)
    assert v.plant.on_ground() and np.linalg.norm(v.true_state().position_ned_m) < 0.01


def test_reposition_above_an_armed_vehicle_on_the_ground_takes_off_and_flies_there():
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.5}))
    run(v, 0.6)
    command(v, ARM, 1)
    lat, lon = _latlon(v, 5.0)
    assert ack_of(_reposition_int(v, lat, lon, v.cfg.vehicle.home.altitude_m + 4.0), REPOSITION) == 0
    run(v, 0.9)
    assert v.loops.thrust_sp == 0.0 and v.plant.on_ground()  # spooling up: the move waits on the ground
    _fly(v, 12.0)
    assert any("Takeoff detected" in t for t in texts(v.poll()))
    p = v.true_state().position_ned_m
    assert math.hypot(p[0] - 5.0, p[1]) < 0.2 and _height(v) == pytest.approx(4.0, abs=0.15)


def test_reposition_to_a_relative_looking_altitude_is_read_as_amsl_and_descends_to_the_ground():
    """MAVProxy's default ``guided`` frame is relative; PX4 ignores the frame: 5 m AMSL is below the ground."""
    v = _hovering()
    lat, lon = _latlon(v, 0.0)
    replies = _reposition_int(v, lat, lon, 5.0, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert ack_of(replies, REPOSITION) == mav.MAV_RESULT_ACCEPTED
    rec = _fly(v, 4.0)
    assert max(rec["vz"]) == pytest.approx(1.5, abs=0.15)  # descending at MPC_Z_V_AUTO_DN
    _fly(v, 6.0)
    assert v.landed


# ---------------------------------------------------------------------------------------------- Return


RTL_PARAMS = RtlParams(return_alt_m=30.0, descend_alt_m=10.0, land_delay_s=0.0, min_dist_m=10.0,
                       cone_half_angle_deg=45.0, acceptance_radius_m=2.0, altitude_acceptance_m=0.8)


@pytest.mark.parametrize(("distance_m", "current_m", "expected_m"), [
    (1.0, 0.5, 2.0),    # within NAV_ACC_RAD: twice the distance
    (1.0, 3.0, 3.0),    # ... never below the current altitude
    (3.0, 0.0, 4.0),    # within RTL_MIN_DIST: the cone (3 m at 45 deg), at least twice NAV_ACC_RAD
    (8.0, 2.5, 8.0),    # the cone
    (12.0, 2.5, 30.0),  # beyond RTL_MIN_DIST: RTL_RETURN_ALT
    (50.0, 42.0, 42.0),  # above the return altitude: returns where it is
])
def test_the_return_altitude_follows_px4s_cone_rule(distance_m, current_m, expected_m):
    assert return_altitude_m(0.0, current_m, distance_m, RTL_PARAMS) == pytest.approx(expected_m)


def test_return_phases_follow_each_other_as_each_item_is_reached_and_a_negative_land_delay_loiters_for_ever():
    p = RtlParams(**{**RTL_PARAMS.__dict__, "land_delay_s": -1.0})
    home = np.zeros(3)
    rtl = ReturnToLaunch(p, home, 0.3, np.array([40.0, 0.0, -5.0]), 1.0, False, 0.0, 488.0)
    assert rtl.phase is RtlPhase.CLIMBING and rtl.goal is not None and rtl.goal.yaw_rad == 1.0  # its heading
    assert rtl.texts == ["RTL: start return at 518 m (30 m above destination)"]
    np.testing.assert_allclose(rtl.goal.target_ned_m, [40.0, 0.0, -30.0])
    assert rtl.update(1.0, np.array([40.0, 0.0, -29.5]), 1.0)[0].phase is RtlPhase.MOVE_TO_LOITER
    assert math.isnan(rtl.goal.yaw_rad)  # 40 m away: facing home on the way
    assert rtl.update(2.0, np.array([5.0, 0.0, -30.0]), 1.0) == (None, [])  # not within NAV_ACC_RAD yet
    goal, _ = rtl.update(3.0, np.array([1.5, 0.0, -30.0]), 1.0)
    assert goal.phase is RtlPhase.LOITER_DOWN and goal.yaw_rad == 0.3  # home's heading
    np.testing.assert_allclose(goal.target_ned_m, [0.0, 0.0, -10.0])  # RTL_DESCEND_ALT
    assert rtl.update(4.0, np.array([0.0, 0.0, -10.5]), 0.3)[0].phase is RtlPhase.LOITER_HOLD
    for t in (5.0, 50.0, 500.0):
        goal, out = rtl.update(t, np.array([0.0, 0.0, -10.0]), 0.3)
        assert goal is None and rtl.phase is RtlPhase.LOITER_HOLD
        assert out == (["RTL: completed, loitering"] if t == 5.0 else [])


def test_return_from_8_m_climbs_to_the_cones_8_m_flies_home_at_cruise_speed_lands_and_disarms():
    v = _hovering()
    lat, lon = _latlon(v, 8.0)
    _reposition_int(v, lat, lon, v.cfg.vehicle.home.altitude_m + 2.5, yaw_rad=0.0)
    _fly(v, 8.0)
    replies = command(v, SET_MODE, 1, 4, 5)  # MAVSDK's return_to_launch
    assert ack_of(replies, SET_MODE) == mav.MAV_RESULT_ACCEPTED and v.mode is Mode.AUTO_RTL
    (start,) = [t for t in texts(replies) if t.startswith("RTL: start return")]
    assert re.fullmatch(r"RTL: start return at 49[67] m \([89] m above destination\)", start)  # 8 m, rounded up
    rec = _fly(v, 40.0)
    assert not v.armed and v.mode is Mode.AUTO_LOITER  # disarmed by landing, back in the mode it arms in
    assert max(rec["height"]) == pytest.approx(8.0, abs=0.3)
    assert 4.5 < max(rec["speed_xy"]) < 5.4
    p = v.true_state().position_ned_m
    assert math.hypot(p[0], p[1]) < 0.3 and v.plant.on_ground()
    phases = [ph for i, ph in enumerate(rec["phase"]) if i == 0 or ph != rec["phase"][i - 1]]
    # 8 m = the return and the loiter altitude: down, hold and the land hover are reached at once
    assert phases[:3] == ["climbing", "move to loiter", "loiter down"] and phases[-2:] == ["land", ""]
    landing = [s for s, ph in zip(rec["landed_state"], rec["phase"], strict=True) if ph == "land"]
    assert mav.MAV_LANDED_STATE_LANDING in landing and mav.MAV_LANDED_STATE_LANDING not in rec["landed_state"][:100]
    top = rec["height"].index(max(rec["height"]))
    assert min(rec["height"][:top]) > 2.2  # it never descends before it is home


def test_return_from_beyond_the_cone_descends_to_the_loiter_altitude_holds_the_land_delay_then_lands():
    v = _hovering(params={"RTL_RETURN_ALT": 12.0, "RTL_DESCEND_ALT": 6.0, "RTL_LAND_DELAY": 3.0})
    lat, lon = _latlon(v, 0.0, 14.0)
    _reposition_int(v, lat, lon, v.cfg.vehicle.home.altitude_m + 2.5, yaw_rad=0.0)
    _fly(v, 8.0)
    v.poll()
    replies = command(v, RTL)
    assert ack_of(replies, RTL) == mav.MAV_RESULT_ACCEPTED
    heights, phases, out = [], [], texts(replies)
    for _ in range(round(60 / 0.25)):
        heights.append(_fly(v, 0.25)["height"][-1])
        phases.append(v.rtl_phase)
        out += texts(v.poll())
        if not v.armed:
            break
    assert out[0] == "Returning to launch"  # the commander's, before the navigator's (cut at 50 characters):
    assert out[1] == "RTL: start return at 500 m (12 m above destination)"[:50]
    assert "RTL: land at destination" in out and "Disarmed by landing" in out
    assert max(heights) == pytest.approx(12.0, abs=0.3)
    hold = [h for h, ph in zip(heights, phases, strict=True) if ph == "loiter hold"]
    assert hold and min(hold) == pytest.approx(6.0, abs=0.9)  # within NAV_MC_ALT_RAD of the loiter altitude
    assert 3.0 <= len([ph for ph in phases if ph == "loiter hold"]) * 0.25 <= 3.0 + 1.0  # RTL_LAND_DELAY
    assert math.hypot(*v.true_state().position_ned_m[:2]) < 0.3


def test_return_above_the_return_altitude_comes_back_at_its_altitude():
    v = _hovering(params={"RTL_RETURN_ALT": 5.0, "RTL_DESCEND_ALT": 4.0})
    lat, lon = _latlon(v, 12.0)
    _reposition_int(v, lat, lon, v.cfg.vehicle.home.altitude_m + 9.0)
    _fly(v, 9.0)
    command(v, SET_MODE, 1, 4, 5)
    heights = []
    while v.rtl_phase == "move to loiter":
        heights += _fly(v, 0.1)["height"]
    assert min(heights) > 8.7 and max(heights) < 9.3 and v.rtl_phase == "loiter down"
    assert math.hypot(*v.true_state().position_ned_m[:2]) < 2.0  # NAV_ACC_RAD


def test_return_on_the_ground_does_not_fly_and_the_vehicle_cannot_be_armed_in_return():
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0}))
    assert ack_of(command(v, SET_MODE, 1, 4, 5), SET_MODE) == mav.MAV_RESULT_ACCEPTED  # disarmed: always
    replies = command(v, ARM, 1)
    assert ack_of(replies, ARM) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Arming denied: Return mode" in texts(replies)
    command(v, SET_MODE, 1, 4, 3)
    command(v, ARM, 1)
    assert ack_of(command(v, SET_MODE, 1, 4, 5), SET_MODE) == mav.MAV_RESULT_ACCEPTED  # armed on the ground
    assert v.rtl_phase == "idle"
    run(v, 5.0)
    assert v.plant.on_ground() and v.loops.thrust_sp == 0.0


def test_offboard_loss_with_action_return_flies_home_and_lands():
    v = _hovering(params={"COM_OBL_RC_ACT": 3})
    lat, lon = _latlon(v, 6.0)
    _reposition_int(v, lat, lon, v.cfg.vehicle.home.altitude_m + 3.0)
    _fly(v, 6.0)
    sp = lambda: v.handle(from_gcs(mav.MAVLink_set_position_target_local_ned_message(  # noqa: E731
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b100111111000, 6.0, 0.0, -3.0, 0, 0, 0, 0, 0, 0, 0.0, 0)))
    sp()
    assert ack_of(command(v, SET_MODE, 1, 6, 0), SET_MODE) == mav.MAV_RESULT_ACCEPTED
    run(v, 1.0, sp)
    run(v, 1.1)  # the setpoints stop: COM_OF_LOSS_T later, Return
    assert v.mode is Mode.AUTO_RTL
    assert any("Offboard lost: failsafe Return" in t for t in texts(v.poll()))
    for _ in range(40):
        run(v, 1.0)
        if not v.armed:
            break
    assert not v.armed and math.hypot(*v.true_state().position_ned_m[:2]) < 0.3
