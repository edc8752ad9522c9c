"""The vehicle behaves as PX4 where a controller would notice: setpoint fields, failsafe, re-arming, the loops,
the mixer, the hover thrust estimate and the estimator. References are hand-derived (or PX4's documented
defaults), not the emulator's own formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from offboard.dynamics import rigid_body
from sim_bridge import mixer as mx
from sim_bridge.commander import ARMABLE_MODES, TRANSITIONS, Event, transition_for
from sim_bridge.config import load_sim_config
from sim_bridge.control import Px4AttitudeGains, bodyz_to_attitude, px4_attitude_rate_setpoint
from sim_bridge.px4 import Mode
from sim_bridge.vehicle import Vehicle

from .conftest import ack_of, attitude_sp, command, run, sim_config, texts

ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mav.MAV_CMD_DO_SET_MODE
TAKEOFF = mav.MAV_CMD_NAV_TAKEOFF
LAND = mav.MAV_CMD_NAV_LAND
ATT_IGNORE, THRUST_IGNORE = 128, 64


def _offboard(v: Vehicle, **sp) -> None:
    command(v, ARM, 1)
    attitude_sp(v, 0.5, **sp)
    assert ack_of(command(v, SET_MODE, 1, 6, 0), SET_MODE) == mav.MAV_RESULT_ACCEPTED


def _level_vehicle() -> Vehicle:
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0}))
    _offboard(v)
    return v


# ---------------------------------------------------------------------------------------------- setpoints


def test_attitude_setpoint_ignores_roll_and_pitch_rates_as_px4():
    a, b = _level_vehicle(), _level_vehicle()
    for _ in range(3):
        attitude_sp(a, 0.5, type_mask=0, rates=(0.0, 0.0, 0.0))
        attitude_sp(b, 0.5, type_mask=0, rates=(2.0, -1.5, 0.0))  # roll/pitch feed-forward: not used by PX4
        a.step()
        b.step()
    np.testing.assert_array_equal(a.loops.rate_sp, b.loops.rate_sp)


def test_attitude_setpoint_yaw_rate_is_a_feed_forward_about_the_world_vertical():
    a, b = _level_vehicle(), _level_vehicle()
    attitude_sp(a, 0.5, type_mask=0, rates=(0.0, 0.0, 0.0))
    attitude_sp(b, 0.5, type_mask=0, rates=(0.0, 0.0, 0.4))
    a.step()
    b.step()
    # level and at the setpoint's attitude: the whole yaw-rate difference is the feed-forward, on body z
    np.testing.assert_allclose(b.loops.rate_sp - a.loops.rate_sp, [0.0, 0.0, 0.4], atol=0.02)


def test_ignored_thrust_is_zero_thrust_as_px4_publishes_it():
    v = _level_vehicle()
    run(v, 0.2, lambda: attitude_sp(v, 0.6))
    attitude_sp(v, 0.9, type_mask=7 | THRUST_IGNORE)
    v.step()
    assert v.loops.thrust_sp == 0.0


def test_body_rates_without_attitude_need_roll_and_pitch_rates():
    v = _level_vehicle()
    before = v.counters["rx_bad_setpoint"]
    attitude_sp(v, 0.5, type_mask=ATT_IGNORE | 1, rates=(0.0, 0.3, 0.0))  # roll rate ignored: PX4 drops it
    assert v.counters["rx_bad_setpoint"] == before + 1
    attitude_sp(v, 0.5, type_mask=ATT_IGNORE | 4, rates=(0.3, 0.0, 9.0))  # yaw ignored: still a rate setpoint
    v.step()
    assert v.loops.rate_sp[0] == pytest.approx(0.3) and v.loops.rate_sp[2] == 0.0


# ---------------------------------------------------------------------------------------------- commander


def test_position_mode_is_refused_without_manual_control():
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0}))
    replies = command(v, SET_MODE, 1, 3, 0)
    assert ack_of(replies, SET_MODE) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert v.mode is Mode.AUTO_LOITER
    with_rc = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0, "manual_control": True}))
    assert ack_of(command(with_rc, SET_MODE, 1, 3, 0), SET_MODE) == mav.MAV_RESULT_ACCEPTED


def test_after_landing_and_auto_disarm_the_vehicle_is_back_in_hold_and_arms_again():
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0, "params": {"COM_DISARM_LAND": 0.5}}))
    command(v, ARM, 1)
    command(v, TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    run(v, 6.0)
    assert v.mode is Mode.AUTO_LOITER and not v.landed
    command(v, LAND)
    run(v, 8.0)
    out = texts(v.poll())
    assert not v.armed and any("Disarmed by landing" in t for t in out), out
    assert v.mode is Mode.AUTO_LOITER  # Land is not a mode PX4 arms in: back to the last one it can
    assert ack_of(command(v, ARM, 1), ARM) == mav.MAV_RESULT_ACCEPTED


def test_every_row_of_the_commander_table_is_taken_and_moves_to_its_target():
    for row in TRANSITIONS:
        for source in sorted(row.sources, key=lambda m: m.value):
            assert transition_for(row.event, source) is row
    assert transition_for(Event.TAKEOFF_ALTITUDE_REACHED, Mode.OFFBOARD) is None
    assert transition_for(Event.LAND_COMMAND, Mode.AUTO_LAND) is None
    assert Mode.AUTO_LAND not in ARMABLE_MODES and Mode.AUTO_RTL not in ARMABLE_MODES  # PX4: prevent arming
    assert transition_for(Event.OFFBOARD_LOST_RETURN, Mode.OFFBOARD).target is Mode.AUTO_RTL


# ---------------------------------------------------------------------------------------------- loops


def test_yaw_weight_scales_the_yaw_error_as_px4_attitude_control():
    # Level, heading error θ about z: PX4 turns by w θ (w = MC_YAW_WEIGHT) with the gain K/w, so the rate is
    # 2 sin(w θ / 2) K / w (hand-derived from AttitudeControl::update).
    theta, k, w = 1.0, 2.8, 0.4
    gains = Px4AttitudeGains(np.array([6.5, 6.5, k]), w, np.full(3, 100.0))
    q_sp = np.array([math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)])
    rate = px4_attitude_rate_setpoint(np.array([1.0, 0.0, 0.0, 0.0]), q_sp, gains)
    np.testing.assert_allclose(rate, [0.0, 0.0, 2.0 * math.sin(w * theta / 2) * k / w], atol=1e-12)


def test_tilt_is_corrected_along_the_reduced_attitude_axis_turned_only_by_the_weighted_yaw():
    # Level vehicle, setpoint = heading ψ then roll 0.2 rad: the thrust axis must tilt about the x axis turned by
    # ψ. The commanded rotation combines that tilt with a yaw of w ψ, so its tilt part points ψ - w ψ / 2 in body
    # axes (hand-derived); a full-quaternion controller (w = 1) turns it by ψ / 2 instead.
    psi, w = 3.0, 0.4
    gains = Px4AttitudeGains(np.array([6.5, 6.5, 2.8]), w, np.full(3, 100.0))
    from offboard.frames import quat_multiply
    q_sp = quat_multiply(np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)]),
                         np.array([math.cos(0.1), math.sin(0.1), 0.0, 0.0]))
    rate = px4_attitude_rate_setpoint(np.array([1.0, 0.0, 0.0, 0.0]), q_sp, gains)
    assert math.atan2(rate[1], rate[0]) == pytest.approx(psi - w * psi / 2, abs=1e-6)
    assert math.hypot(rate[0], rate[1]) == pytest.approx(2 * 6.5 * math.sin(0.1), rel=1e-6)
    full = px4_attitude_rate_setpoint(np.array([1.0, 0.0, 0.0, 0.0]), q_sp,
                                      Px4AttitudeGains(gains.p, 1.0, gains.max_rate_rad_s))
    assert math.atan2(full[1], full[0]) == pytest.approx(psi - psi / 2, abs=1e-6)


def test_bodyz_to_attitude_is_px4s_construction_not_the_thrust_direction_one():
    # Hand case: body z (0, sin a, cos a), yaw 0 → x_b = y_C × z_b = (1, 0, 0): a pure roll of -a.
    a = 0.6
    q = bodyz_to_attitude(np.array([0.0, math.sin(a), math.cos(a)]), 0.0)
    np.testing.assert_allclose(q, [math.cos(a / 2), -math.sin(a / 2), 0.0, 0.0], atol=1e-12)
    # PX4 keeps the body x axis orthogonal to y_C = (-sin ψ, cos ψ, 0) at any tilt
    z = np.array([0.5, -0.4, 0.77])
    z /= np.linalg.norm(z)
    psi = 0.9
    q = bodyz_to_attitude(z, psi)
    from offboard.frames import rotation_from_quat
    R = rotation_from_quat(q)
    np.testing.assert_allclose(R[:, 2], z, atol=1e-12)
    assert abs(R[:, 0] @ np.array([-math.sin(psi), math.cos(psi), 0.0])) < 1e-12


def test_rate_loop_output_is_normalized_and_knows_no_inertia():
    # PX4's rate PID on normalized torque: the first output is P e (MC_ROLLRATE_P 0.15), whatever the vehicle's
    # inertia (two airframes, one told 3x the inertia of the other, give the same command).
    outs = []
    for inertia in ([0.029, 0.029, 0.055], [0.087, 0.087, 0.165]):
        v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0},
                               plant={"rigid_body": {"inertia_kg_m2": inertia}}))
        _offboard(v)
        attitude_sp(v, 0.5, type_mask=ATT_IGNORE, rates=(1.0, 0.0, 0.0))
        v.step()
        outs.append(v.loops.torque_sp.copy())
    np.testing.assert_array_equal(outs[0], outs[1])
    assert outs[0][0] == pytest.approx(0.15 * 1.0, rel=1e-6)


# ---------------------------------------------------------------------------------------------- mixer


GEOMETRY = mx.QuadXGeometry(arm_m=0.25, moment_ratio_m=0.05, max_thrust_n=30.0)


def test_mixer_normalization_is_px4s_unit_commands():
    mix, unit = mx.normalized_mix(GEOMETRY.effectiveness())
    np.testing.assert_allclose(np.abs(mix[:, 0]), 1 / math.sqrt(2), atol=1e-12)  # roll: ±1/√2 per motor
    np.testing.assert_allclose(np.abs(mix[:, 1]), 1 / math.sqrt(2), atol=1e-12)
    np.testing.assert_allclose(np.abs(mix[:, 2]), 1.0, atol=1e-12)  # yaw: ±1
    np.testing.assert_allclose(mix[:, 3], 1.0, atol=1e-12)  # collective T: every motor at T
    a = 0.25 / math.sqrt(2)
    # hand-derived wrench of a unit command: roll 4 a (7.5 N) / √2, yaw 4 k_m 7.5 N, thrust 30 N
    np.testing.assert_allclose(unit, [4 * a * 7.5 / math.sqrt(2), 4 * a * 7.5 / math.sqrt(2), 4 * 0.05 * 7.5, 30.0],
                               rtol=1e-12)


def test_mixer_lowers_thrust_not_roll_when_a_motor_saturates_at_the_top():
    mix, _ = mx.normalized_mix(GEOMETRY.effectiveness())
    r = 0.4  # each motor ±0.4/√2 = ±0.283
    t = mx.allocate(mix, np.array([r, 0.0, 0.0, 0.9]))
    d = r / math.sqrt(2)
    # 0.9 + 0.283 > 1: the thrust comes down until the top motor is at 1, the roll difference is kept
    assert max(t) == pytest.approx(1.0, abs=1e-9)
    assert max(t) - min(t) == pytest.approx(2 * d, abs=1e-9)
    # and a yaw demand on top is cut to what fits (PX4: up to 15 % above the top, then thrust lowered)
    t2 = mx.allocate(mix, np.array([r, 0.0, 1.0, 0.9]))
    assert max(t2) <= 1.0 and min(t2) >= 0.0


def test_mixer_never_raises_the_thrust_to_unsaturate_the_bottom_airmode_off():
    mix, _ = mx.normalized_mix(GEOMETRY.effectiveness())
    t = mx.allocate(mix, np.array([0.5, 0.0, 0.0, 0.1]))  # 0.1 ∓ 0.354: the low motors would go negative
    assert min(t) == pytest.approx(0.0, abs=1e-9)
    assert np.mean(t) <= 0.1 + 1e-9  # the collective is not raised (roll is reduced instead)


def test_thrust_curve_compensation_inverts_thr_mdl_fac():
    for f in (0.0, 0.3, 0.7):
        for u in (0.0, 0.2, 0.55, 1.0):
            assert mx.thrust_from_command(mx.command_from_thrust(u, f), f) == pytest.approx(u, abs=1e-12)
    assert mx.thrust_from_command(0.5, 0.3) == pytest.approx(0.7 * 0.5 + 0.3 * 0.25)


def test_motor_lag_acts_on_the_mixed_wrench_with_the_motor_time_constant():
    # A thrust step through the plant reaches 1 - 1/e of its change after one motor time constant (0.02 s).
    cfg = load_sim_config(None, {"plant": {"ground_contact": False}})
    plant = cfg.build_plant()
    steps = round(0.02 / cfg.plant.dt_s)
    for _ in range(steps):
        plant.step(cfg.plant.dt_s, 20.0, np.zeros(3))
    assert plant.true_state().thrust_n == pytest.approx(20.0 * (1 - math.exp(-1)), rel=0.01)


# ---------------------------------------------------------------------------------------------- physics


def test_rigid_body_steps_at_the_physics_rate_inside_one_vehicle_step():
    cfg = load_sim_config(None, {"plant": {"ground_contact": False, "dt_s": 0.004, "physics_dt_s": 0.001}})
    plant = cfg.build_plant()
    x = plant.x.copy()
    plant.step(0.004, 16.0, np.array([0.01, 0.0, 0.0]))
    for _ in range(4):  # the same as four 1 ms RK4 steps
        x = rigid_body.rk4_step_held_input(x, 0.001, 16.0, np.array([0.01, 0.0, 0.0]), np.zeros(3),
                                           cfg.plant.rigid_body)
    np.testing.assert_array_equal(plant.x, x)


# ---------------------------------------------------------------------------------------------- hover thrust


def test_hover_thrust_estimate_converges_to_the_true_hover_thrust_from_the_told_one():
    cfg = sim_config(vehicle={"estimator_init_s": 0.0}, plant={"rigid_body": {"mass_kg": 1.65},
                                                               "told": {"mass_kg": 1.5}})
    v = Vehicle(cfg)
    told = v.params["MPC_THR_HOVER"]
    assert told == pytest.approx(1.5 * 9.81 / 30.0)
    command(v, ARM, 1)
    command(v, TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    run(v, 25.0)  # 1 s spool-up and a 3 s thrust ramp (COM_SPOOLUP_TIME, MPC_TKO_RAMP_T), then 21 s in the air
    true_hover = 1.65 * 9.81 / 30.0
    assert v.loops.hte.valid
    assert v.loops.hover_thrust == pytest.approx(true_hover, abs=0.006)  # started 0.049 away
    assert v.params["MPC_THR_HOVER"] == told  # PX4 does not rewrite the parameter
    assert abs(v.true_state().position_ned_m[2] + 2.5) < 0.05


# ---------------------------------------------------------------------------------------------- estimator


def test_odometry_asked_faster_than_the_estimator_comes_at_the_estimator_rate():
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0}, estimator={"rate_hz": 100.0}))
    v.handle(_cmd(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ODOMETRY, 1000))  # 1 kHz asked
    stamps = []
    for _ in range(250):
        v.step()
        stamps += [m.time_usec for m in v.poll() if m.get_type() == "ODOMETRY"]
    assert 95 <= len(stamps) <= 101  # one second: 100 samples
    assert len(set(stamps)) == len(stamps)  # each sample once


def test_estimator_samples_are_the_true_state_delay_s_earlier():
    cfg = sim_config(vehicle={"estimator_init_s": 0.0}, estimator={"rate_hz": 250.0, "delay_s": 0.02})
    v = Vehicle(cfg)
    _offboard(v)
    truth = {}
    for _ in range(200):
        attitude_sp(v, 0.7)
        v.step()
        truth[round(v.time_s, 6)] = v.true_state().position_ned_m.copy()
    assert v.estimator.sample_time_s == pytest.approx(v.time_s - 0.02)
    np.testing.assert_array_equal(v.estimate.position_ned_m, truth[round(v.time_s - 0.02, 6)])
    assert v.estimate.velocity_ned_m_s[2] < -0.5  # climbing: the delayed sample is not the current state


def test_default_config_is_non_ideal_and_ideal_config_is_ideal():
    d = load_sim_config("configs/vehicles/default.yaml")
    assert d.plant.rigid_body.mass_kg == pytest.approx(1.1 * d.plant.nominal.mass_kg)
    assert d.sensors.position_m > 0 and d.estimator.delay_s > 0 and d.plant.wind.gust_std_m_s > 0
    assert d.estimator.rate_hz == 100.0 and d.plant.physics_dt_s == 0.001
    assert d.vehicle.params["THR_MDL_FAC"] != d.plant.thrust_curve_factor
    i = load_sim_config("configs/vehicles/ideal.yaml")
    assert i.plant.rigid_body.mass_kg == i.plant.nominal.mass_kg and i.sensors.position_m == 0
    assert i.estimator.delay_s == 0 and i.plant.wind.gust_std_m_s == 0


def _cmd(command_id: int, *params: float) -> mav.MAVLink_message:
    from .conftest import from_gcs
    p = [*params, *([0.0] * (7 - len(params)))]
    return from_gcs(mav.MAVLink_command_long_message(1, 1, command_id, 0, *p))
