"""The emulator's ground: a vehicle on its landing gear (rests, holds by friction, tilts and tips over), PX4's land
detector with its low-throttle condition, and the loops' handling of a vehicle on the ground."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge.config import load_sim_config
from sim_bridge.px4 import Mode
from sim_bridge.vehicle import Vehicle

from .conftest import command, run, sim_config

ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mav.MAV_CMD_DO_SET_MODE
REPO = Path(__file__).resolve().parents[2]


def _default(**over: object) -> Vehicle:
    """The default (non-ideal) vehicle, its estimator ready at once, armed nowhere yet."""
    cfg = load_sim_config(REPO / "configs" / "vehicles" / "default.yaml",
                          {"vehicle": {"estimator_init_s": 0.0}, **over})
    return Vehicle(cfg)


def _attitude(v: Vehicle, q_ned_frd: np.ndarray, thrust: float) -> None:
    v.handle(mav.MAVLink_set_attitude_target_message(int(v.time_s * 1e3), 1, 1, 0b111, list(q_ned_frd), 0, 0, 0,
                                                     thrust), v.time_s)


def _offboard_on_the_ground(v: Vehicle, q_ned_frd: np.ndarray, thrust: float) -> None:
    _attitude(v, q_ned_frd, thrust)
    command(v, ARM, 1)
    command(v, SET_MODE, 1, 6, 0)
    assert v.armed and v.mode is Mode.OFFBOARD


LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def _pitched(deg: float) -> np.ndarray:
    a = math.radians(deg) / 2.0
    return np.array([math.cos(a), 0.0, math.sin(a), 0.0])


def test_the_vehicle_rests_on_its_gear_at_the_origin_and_friction_holds_it_in_the_wind() -> None:
    v = _default()
    run(v, 5.0)
    p = v.true_state().position_ned_m
    assert abs(p[2]) < 2e-4 and v.plant.on_ground()  # in equilibrium on its feet: down = 0
    assert np.linalg.norm(p[:2]) < 3e-3  # 1.6 m/s of wind with gusts: it creeps at most millimetres
    # armed at 70 % of its hover thrust, level, in a 6 m/s wind: the feet carry the rest, and hold it
    w = _default(plant={"wind": {"constant_ned_m_s": [6.0, 0.0, 0.0], "gust_std_m_s": 0.0}})
    hover = w.params["MPC_THR_HOVER"] * 1.65 / 1.5
    _offboard_on_the_ground(w, LEVEL, 0.7 * hover)
    start = w.true_state().position_ned_m.copy()
    run(w, 10.0, lambda: _attitude(w, LEVEL, 0.7 * hover))
    moved = np.linalg.norm(w.true_state().position_ned_m[:2] - start[:2])
    assert moved < 0.02 and w.plant.on_ground() and not w.crashed


def test_a_tilted_setpoint_near_hover_thrust_on_the_ground_tips_the_vehicle_over_a_crash() -> None:
    v = _default()
    hover = v.params["MPC_THR_HOVER"] * 1.65 / 1.5
    _offboard_on_the_ground(v, _pitched(-40.0), 0.9 * hover)
    texts = []
    for _ in range(round(3.0 / v.dt_s)):
        _attitude(v, _pitched(-40.0), 0.9 * hover)
        v.step()
        texts += [m.text for m in v.poll() if m.get_type() == "STATUSTEXT"]
        if v.crashed:
            break
    assert v.crashed.startswith("tipped over on the ground") and not v.armed
    assert any(t.startswith("Crash: tipped over") for t in texts)
    assert "crash" in v.commander.disarm_reason
    acks = [m for m in command(v, ARM, 1) if m.get_type() == "COMMAND_ACK"]
    assert acks[0].result == mav.MAV_RESULT_DENIED and not v.armed  # a crashed vehicle does not arm again
    lying = v.true_state().position_ned_m.copy()
    run(v, 1.0)
    np.testing.assert_array_equal(v.true_state().position_ned_m, lying)  # it lies where it fell


def test_the_same_tilt_at_idle_thrust_does_not_tip_it() -> None:
    v = _default()
    _offboard_on_the_ground(v, _pitched(-40.0), 0.05)
    run(v, 3.0, lambda: _attitude(v, _pitched(-40.0), 0.05))
    assert not v.crashed and math.degrees(v.plant.tilt_on_ground_rad()) < 1.0  # no torque at idle (no airmode)


def test_the_land_detector_needs_low_throttle_ground_contact_then_maybe_landed_then_landed() -> None:
    v = _default()
    hover = v.params["MPC_THR_HOVER"]
    _offboard_on_the_ground(v, LEVEL, 0.0)
    d = v.commander.detector
    assert d.ground_contact and d.maybe_landed and v.landed  # PX4 starts landed
    # pushing at 90 % of the told hover thrust (the vehicle is 10 % heavier: it stays on the ground)
    run(v, 2.0, lambda: _attitude(v, LEVEL, 0.9 * hover))
    assert v.plant.on_ground() and not v.landed and not d.maybe_landed and not d.ground_contact
    assert v.landed_state == mav.MAV_LANDED_STATE_IN_AIR  # PX4 counts it taken off: the thrust is not low
    run(v, 15.0, lambda: _attitude(v, LEVEL, 0.9 * hover))
    assert v.armed  # no preflight auto-disarm for a vehicle pushing to climb (a takeoff was detected)
    # thrust cut: ground contact after a third of LNDMC_TRIG_TIME, maybe landed after two, landed after three
    seen: dict[str, float] = {}
    t0 = v.time_s

    def watch() -> None:
        _attitude(v, LEVEL, 0.0)
        for name, state in (("ground_contact", d.ground_contact), ("maybe_landed", d.maybe_landed),
                            ("landed", v.landed)):
            if state and name not in seen:
                seen[name] = v.time_s - t0

    run(v, 1.5, watch)
    trig = v.params["LNDMC_TRIG_TIME"]
    assert seen["ground_contact"] == pytest.approx(trig / 3, abs=0.03)
    assert seen["maybe_landed"] == pytest.approx(2 * trig / 3, abs=0.03)
    assert seen["landed"] == pytest.approx(trig, abs=0.03)
    run(v, v.params["COM_DISARM_LAND"] + 0.2, lambda: _attitude(v, LEVEL, 0.0))
    assert not v.armed and "COM_DISARM_LAND" in v.commander.disarm_reason


def test_the_rate_integrators_hold_while_the_vehicle_is_landed() -> None:
    v = _default()
    _offboard_on_the_ground(v, _pitched(-10.0), 0.05)
    run(v, 2.0, lambda: _attitude(v, _pitched(-10.0), 0.05))  # minimal thrust: landed, asking to pitch
    assert v.landed and np.all(v.loops.rate_ctrl.integral == 0.0)
    hover = v.params["MPC_THR_HOVER"] * 1.65 / 1.5
    run(v, 0.5, lambda: _attitude(v, _pitched(-3.0), 1.3 * hover))  # in the air: they integrate
    assert not v.landed and np.any(v.loops.rate_ctrl.integral != 0.0)


def _fail_roll_for(v: Vehicle, seconds: float) -> None:
    """Feed the commander's failure detector a 70° roll (beyond FD_FAIL_R's 60°) for ``seconds`` of its clock."""
    c = v.commander
    start = c.time_s
    while c.time_s < start + seconds:
        c.time_s += 0.01
        c.failure_detector(math.radians(70.0), 0.0)


def test_an_attitude_failure_within_the_lockdown_after_arming_disarms_the_vehicle(vehicle: Vehicle) -> None:
    assert vehicle.arm() == mav.MAV_RESULT_ACCEPTED
    _fail_roll_for(vehicle, 0.5)  # FD_FAIL_R_TTRI 0.3 s, inside COM_LKDOWN_TKO + COM_SPOOLUP_TIME = 4 s
    assert not vehicle.armed
    assert vehicle.commander.disarm_reason == ("Disarmed by failsafe (attitude failure (roll) within 4 s of arming, "
                                               "FD_FAIL_R/P)")


def test_an_airborne_start_is_past_the_lockdown_window_after_arming() -> None:
    v = Vehicle(sim_config(vehicle={"start": "airborne", "start_altitude_m": 5.0}))
    _fail_roll_for(v, 0.5)  # at t = 0.5 s of a vehicle armed long ago: PX4 flies on (CBRK_FLIGHTTERM)
    assert v.armed
