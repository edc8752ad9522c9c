"""Every command the emulator answers ACCEPTED does something a client can see; every other MAV_CMD is answered
UNSUPPORTED and changes nothing. MAVLink FTP requests get a NAK; SYS_STATUS reports no geofence (and no breach)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge import telemetry as tm
from sim_bridge.px4 import Mode
from sim_bridge.vehicle import _COMMANDS, Vehicle

from .conftest import ack_of, command, from_gcs, run, sim_config, texts

NAN = math.nan
Replies = list[mav.MAVLink_message]


def _ready() -> Vehicle:
    v = Vehicle(sim_config(vehicle={"estimator_init_s": 0.0}))
    run(v, 0.1)
    v.poll()
    return v


def _hovering() -> Vehicle:
    v = _ready()
    command(v, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(v, mav.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7)
    run(v, 12.0)
    assert v.mode is Mode.AUTO_LOITER and not v.landed
    v.poll()
    return v


def _types(replies: Replies) -> list[str]:
    return [m.get_type() for m in replies]


def _north_of_home(v: Vehicle, north_m: float) -> float:
    return tm.geodetic_from_ned(v.cfg.vehicle.home, np.array([north_m, 0.0, 0.0]))[0]


def _moved_north(v: Vehicle, replies: Replies) -> bool:
    run(v, 3.0)
    return v.mode is Mode.AUTO_LOITER and v.true_state().position_ned_m[0] > 3.0


# command → (vehicle to send it to, its params (given the vehicle), what the vehicle did (vehicle, replies))
ACCEPTED: dict[int, tuple[Callable[[], Vehicle], Callable[[Vehicle], list[float]],
                          Callable[[Vehicle, Replies], bool]]] = {
    mav.MAV_CMD_COMPONENT_ARM_DISARM: (_ready, lambda v: [1], lambda v, r: v.armed and "HEARTBEAT" in _types(r)),
    mav.MAV_CMD_DO_SET_MODE: (_ready, lambda v: [1, 4, 6], lambda v, r: v.mode is Mode.AUTO_LAND),
    mav.MAV_CMD_NAV_TAKEOFF: (_ready, lambda v: [NAN] * 7, lambda v, r: v.mode is Mode.AUTO_TAKEOFF),
    mav.MAV_CMD_NAV_LAND: (_hovering, lambda v: [NAN] * 7,
                           lambda v, r: v.mode is Mode.AUTO_LAND and "Landing at current position" in texts(r)
                           and v.landed_state == mav.MAV_LANDED_STATE_LANDING),
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: (_hovering, lambda v: [0] * 7,
                                       lambda v, r: v.mode is Mode.AUTO_RTL and "Returning to launch" in texts(r)),
    mav.MAV_CMD_DO_REPOSITION: (_hovering,
                                lambda v: [NAN, 1, NAN, NAN, _north_of_home(v, 5.0), v.cfg.vehicle.home.longitude_deg,
                                           v.altitude_amsl_m()],
                                _moved_north),
    mav.MAV_CMD_SET_MESSAGE_INTERVAL: (_ready, lambda v: [mav.MAVLINK_MSG_ID_ATTITUDE, 1e6],
                                       lambda v, r: v.streams.interval_us("ATTITUDE") == pytest.approx(1e6)),
    mav.MAV_CMD_GET_MESSAGE_INTERVAL: (_ready, lambda v: [mav.MAVLINK_MSG_ID_HEARTBEAT],
                                       lambda v, r: "MESSAGE_INTERVAL" in _types(r)),
    mav.MAV_CMD_REQUEST_MESSAGE: (_ready, lambda v: [mav.MAVLINK_MSG_ID_HOME_POSITION],
                                  lambda v, r: "HOME_POSITION" in _types(r)),
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: (_ready, lambda v: [1], lambda v, r: "AUTOPILOT_VERSION" in _types(r)),
}


def test_the_table_below_covers_every_command_the_emulator_implements():
    assert set(ACCEPTED) == set(_COMMANDS)


@pytest.mark.parametrize("cmd", sorted(ACCEPTED), ids=lambda c: mav.enums["MAV_CMD"][c].name)
def test_every_command_answered_accepted_does_what_it_says(cmd):
    make, params, did = ACCEPTED[cmd]
    v = make()
    replies = command(v, cmd, *params(v))
    assert ack_of(replies, cmd) == mav.MAV_RESULT_ACCEPTED
    assert did(v, replies)


def test_every_other_mav_cmd_is_unsupported_and_changes_nothing():
    v = _hovering()
    mode, position = v.mode, v.true_state().position_ned_m.copy()
    others = [c for c in mav.enums["MAV_CMD"] if c not in _COMMANDS and not mav.enums["MAV_CMD"][c].name.endswith(
        "ENUM_END")]
    assert {mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_DO_LAND_START, mav.MAV_CMD_DO_CHANGE_SPEED,
            mav.MAV_CMD_MISSION_START, mav.MAV_CMD_DO_ORBIT} <= set(others)
    for cmd in others:
        assert ack_of(command(v, cmd, *[0.0] * 7), cmd) == mav.MAV_RESULT_UNSUPPORTED, mav.enums["MAV_CMD"][cmd].name
        v.step()
    assert v.counters["rx_unsupported_command"] == len(others)
    assert v.mode is mode and v.armed
    np.testing.assert_allclose(v.true_state().position_ned_m, position, atol=0.05)


def test_mavproxys_land_do_land_start_is_unsupported_and_says_there_is_no_mission():
    v = _hovering()
    replies = command(v, mav.MAV_CMD_DO_LAND_START, *[0.0] * 7, target=1)
    assert ack_of(replies, mav.MAV_CMD_DO_LAND_START) == mav.MAV_RESULT_UNSUPPORTED
    assert _types(replies)[0] == "COMMAND_ACK" and any("no mission" in t for t in texts(replies))
    assert v.mode is Mode.AUTO_LOITER


def test_pymavlinks_set_mode_loiter_nav_loiter_unlim_is_unsupported():
    v = _ready()
    v.set_mode(Mode.AUTO_LAND)
    assert ack_of(command(v, mav.MAV_CMD_NAV_LOITER_UNLIM), mav.MAV_CMD_NAV_LOITER_UNLIM) == \
        mav.MAV_RESULT_UNSUPPORTED
    assert v.mode is Mode.AUTO_LAND


def test_command_int_with_nan_sent_as_an_int_is_denied_as_px4_does():
    v = _hovering()
    replies = v.handle(from_gcs(mav.MAVLink_command_int_message(
        1, 1, 0, mav.MAV_CMD_DO_REPOSITION, 0, 0, NAN, 1, NAN, NAN, 0x7FF80000, 0x7FF80000, NAN)))
    assert ack_of(replies, mav.MAV_CMD_DO_REPOSITION) == mav.MAV_RESULT_DENIED
    assert v.loops.move is None


# ---------------------------------------------------------------------------------------------- FTP, SYS_STATUS


def _ftp(v: Vehicle, opcode: int, seq: int = 7, session: int = 0, data: bytes = b"") -> Replies:
    payload = [seq & 0xFF, seq >> 8, session, opcode, len(data), 0, 0, 0, 0, 0, 0, 0, *data]
    return v.handle(from_gcs(mav.MAVLink_file_transfer_protocol_message(0, 1, 1, payload + [0] * (251 - len(payload)))))


def test_ftp_open_is_refused_file_not_found_so_mavproxy_falls_back_to_the_parameter_protocol():
    v = _ready()
    (nak,) = _ftp(v, 4, seq=300, data=b"@PARAM/param.pck?withdefaults=1")
    assert (nak.target_system, nak.target_component) == (255, 190)  # the sender
    p = nak.payload
    assert (p[0] | p[1] << 8, p[3], p[4], p[5], p[12]) == (301, 129, 1, 4, 10)  # seq + 1, NAK, size 1, Open, 10


@pytest.mark.parametrize("opcode", [1, 2, 3, 5, 6, 7, 8, 9, 10, 14])
def test_every_other_ftp_request_is_refused_unknown_command(opcode):
    (nak,) = _ftp(_ready(), opcode, seq=65535)
    p = nak.payload
    assert (p[0] | p[1] << 8, p[3], p[5], p[12]) == (0, 129, opcode, 7)


def test_an_ftp_reply_sent_to_the_vehicle_is_not_answered():
    v = _ready()
    assert _ftp(v, 128) == [] and _ftp(v, 129) == []


def test_sys_status_has_no_geofence_and_reports_its_health_bit_set_so_mavproxy_sees_no_breach():
    v = _ready()
    s = v.build_message("SYS_STATUS")
    fence = mav.MAV_SYS_STATUS_GEOFENCE
    assert not s.onboard_control_sensors_present & fence and not s.onboard_control_sensors_enabled & fence
    assert s.onboard_control_sensors_health & fence
    assert not tm.autopilot_version(1).capabilities & mav.MAV_PROTOCOL_CAPABILITY_FTP  # and FTP is not advertised
