"""The vehicle keeps its own reason for a disarm and for an offboard-loss failsafe (what a flight's failure
quotes): the STATUSTEXT it sent, and for an automatic one the rule and the parameter that fired."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mav

from sim_bridge.px4 import Mode
from sim_bridge.vehicle import Vehicle

from .conftest import attitude_sp, command, run, sim_config, texts

ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mav.MAV_CMD_DO_SET_MODE


def _in_offboard(params: dict[str, float]) -> Vehicle:
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0, "params": params}))
    command(v, ARM, 1)
    attitude_sp(v, 0.7)
    command(v, SET_MODE, 1, 6, 0)
    assert v.mode is Mode.OFFBOARD
    return v


def test_an_armed_vehicle_that_never_takes_off_keeps_its_preflight_disarm_reason_with_the_parameter():
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0, "params": {"COM_DISARM_PRFLT": 3.0}}))
    command(v, ARM, 1)
    assert v.commander.disarm_reason == ""
    run(v, 3.2)
    assert not v.armed
    assert "Disarmed by auto preflight disarming" in texts(v.poll())  # what it said on the link ...
    assert v.commander.disarm_reason == ("Disarmed by auto preflight disarming (auto-disarm: armed for 3 s without "
                                         "a takeoff, COM_DISARM_PRFLT)")  # ... and why
    command(v, ARM, 1)
    assert v.armed and v.commander.disarm_reason == ""  # a new arming: no disarm yet


def test_an_offboard_loss_keeps_the_failsafe_announced_with_its_timeout_and_action():
    v = _in_offboard({"COM_OF_LOSS_T": 0.5, "COM_OBL_RC_ACT": 5})
    run(v, 0.6)  # no setpoint since the switch
    assert v.mode is Mode.AUTO_LOITER and v.armed
    assert v.commander.failsafe_reason == ("Offboard lost: failsafe Hold: no setpoint for COM_OF_LOSS_T = 0.5 s, "
                                           "action COM_OBL_RC_ACT = 5")
    attitude_sp(v, 0.7)
    command(v, SET_MODE, 1, 6, 0)
    assert v.mode is Mode.OFFBOARD and v.commander.failsafe_reason == ""  # in OFFBOARD again: no failsafe yet


def test_an_offboard_loss_that_disarms_keeps_the_action_parameter_as_the_disarm_reason():
    v = _in_offboard({"COM_OF_LOSS_T": 0.5, "COM_OBL_RC_ACT": 7})
    run(v, 0.6)
    assert not v.armed
    assert v.commander.disarm_reason == "Offboard lost: disarmed (COM_OBL_RC_ACT = 7)"


def test_a_commanded_disarm_keeps_the_statustext_alone():
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0}))
    command(v, ARM, 1)
    command(v, ARM, 0)
    assert not v.armed and v.commander.disarm_reason == "Disarmed by external command"
