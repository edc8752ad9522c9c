"""The emulator started in the air: armed, hovering in place, IN_AIR, and ready to be taken over in OFFBOARD."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from offboard.configtools import ConfigError
from sim_bridge import Emulator
from sim_bridge.config import load_sim_config
from sim_bridge.px4 import Mode
from sim_bridge.vehicle import Vehicle

from .conftest import ack_of, async_test, attitude_sp, command, free_udp_port, run, sim_config
from .udp_client import UdpGcs

POSCTL = 3 << 16
HOLD = 4 << 16 | 3 << 24
OFFBOARD = 6 << 16
OFFBOARD_CLI = Path(sys.executable).with_name("offboard")


def _hover_record(v: Vehicle, seconds: float) -> np.ndarray:
    positions = []
    for _ in range(round(seconds / v.dt_s)):
        v.step()
        positions.append(v.true_state().position_ned_m.copy())
    return np.array(positions)


@pytest.mark.parametrize("model", ["rigid_body", "paper"])
def test_started_airborne_it_hovers_in_place_armed_and_in_air(model):
    cfg = sim_config(plant={"model": model, "initial_position_ned_m": [3.0, -2.0, 0.0]},
                     vehicle={"start": "airborne", "start_altitude_m": 12.0})
    v = Vehicle(cfg)
    start = v.true_state().position_ned_m.copy()
    np.testing.assert_allclose(start, [3.0, -2.0, -12.0])
    assert v.armed and not v.landed and v.mode is Mode.POSCTL and v.position_valid
    positions = _hover_record(v, 6.0)
    assert np.abs(positions[:, 2] - start[2]).max() < 0.03  # no drop at start, altitude held
    assert np.abs(positions[:, :2] - start[:2]).max() < 0.03
    out = v.poll()
    ext = [m for m in out if m.get_type() == "EXTENDED_SYS_STATE"]
    assert ext and ext[-1].landed_state == mav.MAV_LANDED_STATE_IN_AIR
    hb = v.heartbeat()
    assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == POSCTL
    assert v.armed  # no auto-disarm (it has flown) and no landing detected
    np.testing.assert_allclose(v.home_ned_m, [3.0, -2.0, 0.0])  # home: the ground below


def test_started_airborne_in_hold_mode_holds_and_takes_offboard_once_setpoints_stream():
    v = Vehicle(sim_config(vehicle={"start": "airborne", "start_altitude_m": 5.0, "start_mode": "hold"}))
    assert v.mode is Mode.AUTO_LOITER and v.heartbeat().custom_mode == HOLD
    run(v, 2.0)
    refused = command(v, mav.MAV_CMD_DO_SET_MODE, 1, 6, 0)  # no setpoints yet: PX4 refuses OFFBOARD
    assert ack_of(refused, mav.MAV_CMD_DO_SET_MODE) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    hover = v.params["MPC_THR_HOVER"]
    attitude_sp(v, hover)
    assert ack_of(command(v, mav.MAV_CMD_DO_SET_MODE, 1, 6, 0), mav.MAV_CMD_DO_SET_MODE) == 0
    assert v.mode is Mode.OFFBOARD and v.armed
    run(v, 1.0, lambda: attitude_sp(v, hover))
    assert -v.true_state().position_ned_m[2] == pytest.approx(5.0, abs=0.3)


def test_airborne_start_config_errors_name_the_key(tmp_path):
    p = tmp_path / "sim.yaml"
    for text, key, problem in [
        ("vehicle:\n  start: flying\n", "vehicle.start", "must be one of"),
        ("vehicle:\n  start: airborne\n  start_altitude_m: 0\n", "vehicle.start_altitude_m", "must be > 0"),
        ("vehicle:\n  start_mode: acro\n", "vehicle.start_mode", "must be one of"),
        ("plant:\n  initial_position_ned_m: [0, 0, -3]\nvehicle:\n  start: airborne\n", "vehicle.start",
         "down component must then be 0"),
    ]:
        p.write_text(text)
        with pytest.raises(ConfigError) as err:
            load_sim_config(p)
        msg = str(err.value)
        assert key in msg and problem in msg and "\n" not in msg, msg


def test_emulator_api_airborne_altitude_overrides_the_config():
    emu = Emulator(sim_config(), airborne_altitude_m=7.5)
    assert emu.vehicle.armed and emu.config.vehicle.start == "airborne"
    assert emu.true_state().position_ned_m[2] == pytest.approx(-7.5)
    with pytest.raises(ValueError, match="altitude"):
        Emulator(sim_config(), airborne_altitude_m=-1.0)


@async_test
async def test_airborne_emulator_on_the_wire_reports_armed_in_air_and_accepts_offboard():
    cfg = sim_config(clock={"mode": "lockstep", "lockstep_timeout_s": 0.01})
    async with Emulator(cfg, link_url="udpin://127.0.0.1:0", airborne_altitude_m=8.0) as emu:
        gcs = await UdpGcs.open(emu.local_address)
        try:
            gcs.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            hb = await gcs.recv("HEARTBEAT", timeout_s=30.0)
            assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == POSCTL
            ext = await gcs.recv("EXTENDED_SYS_STATE", timeout_s=60.0)
            assert ext.landed_state == mav.MAV_LANDED_STATE_IN_AIR
            odo = await gcs.recv("ODOMETRY", timeout_s=30.0)
            assert odo.z == pytest.approx(-8.0, abs=0.03)
            hover = emu.vehicle.params["MPC_THR_HOVER"]
            for _ in range(5):
                gcs.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, hover))
            gcs.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
            ack = await gcs.recv("COMMAND_ACK", timeout_s=30.0, where=lambda m: m.command == mav.MAV_CMD_DO_SET_MODE)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            for _ in range(50):
                gcs.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, hover))
            hb = await gcs.recv("HEARTBEAT", timeout_s=30.0, where=lambda m: m.custom_mode == OFFBOARD)
            assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
            assert emu.vehicle.armed and -emu.true_state().position_ned_m[2] == pytest.approx(8.0, abs=0.2)
        finally:
            gcs.close()


async def _airborne_cli_session(port: int) -> tuple[mav.MAVLink_message, mav.MAVLink_message,
                                                   mav.MAVLink_message]:
    gcs = await UdpGcs.open(("127.0.0.1", port))
    try:
        hb = None
        for _ in range(100):  # the process may still be starting: say hello until it answers
            gcs.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            try:
                hb = await gcs.recv("HEARTBEAT", timeout_s=0.5)
                break
            except asyncio.TimeoutError:
                continue
        assert hb is not None, "offboard sim did not answer"
        ext = await gcs.recv("EXTENDED_SYS_STATE", timeout_s=20.0)
        pos = await gcs.recv("LOCAL_POSITION_NED", timeout_s=20.0)
        return hb, ext, pos
    finally:
        gcs.close()


def test_offboard_sim_airborne_flag_starts_armed_in_the_air():
    port = free_udp_port()
    proc = subprocess.Popen([str(OFFBOARD_CLI), "sim", "--airborne", "6", "--udp-in", f"127.0.0.1:{port}",
                             "--duration", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        hb, ext, pos = asyncio.run(asyncio.wait_for(_airborne_cli_session(port), 120.0))
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == POSCTL
        assert ext.landed_state == mav.MAV_LANDED_STATE_IN_AIR
        assert pos.z == pytest.approx(-6.0, abs=0.05)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
    assert "airborne at 6 m in Position" in out


@pytest.mark.parametrize("value", ["-2", "nan", "1e9"])
def test_offboard_sim_airborne_flag_rejects_a_bad_altitude_in_one_line(value):
    res = subprocess.run([str(OFFBOARD_CLI), "sim", "--airborne", value, "--udp-in", "127.0.0.1:0"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--airborne" in lines[0] and "altitude" in lines[0], res.stderr
