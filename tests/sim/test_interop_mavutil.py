"""A second client, pymavlink's own mavutil connection, used the way its users write it."""

from __future__ import annotations

import asyncio
import struct

import pytest
from pymavlink import mavutil

from sim_bridge import Emulator

from .conftest import async_test, free_udp_port, sim_config

pytestmark = pytest.mark.interop


def _client_session(port: int) -> dict:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        out: dict = {}
        hb = conn.wait_heartbeat(timeout=20)
        assert hb is not None, "no heartbeat"
        out["autopilot"] = hb.autopilot
        # wait for a valid position (health), as a careful user does before arming
        deadline = 200
        while deadline:
            m = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=5)
            if m and m.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK:
                break
            deadline -= 1
        conn.set_mode("POSCTL")
        out["mode_ack"] = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=10).result
        for _ in range(20):
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
            if hb is not None and conn.flightmode == "POSCTL":
                break
        out["flightmode"] = conn.flightmode
        conn.arducopter_arm()
        out["arm_ack"] = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=10).result
        conn.motors_armed_wait()
        out["armed"] = conn.motors_armed()
        conn.param_fetch_one("COM_OF_LOSS_T")
        pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
        out["loss_t"] = pv.param_value
        conn.param_set_send("COM_OF_LOSS_T", 0.7)
        pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
        out["loss_t_set"] = (pv.param_id, round(pv.param_value, 6))
        # INT32 parameters are bytewise on PX4: pack the int's bits into the float field
        wire = struct.unpack("<f", struct.pack("<i", 5))[0]
        conn.param_set_send("COM_OBL_RC_ACT", wire, mavutil.mavlink.MAV_PARAM_TYPE_INT32)
        pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
        out["obl_act"] = struct.unpack("<i", struct.pack("<f", pv.param_value))[0]
        return out
    finally:
        conn.close()


@async_test
async def test_mavutil_heartbeat_set_mode_arm_and_parameters():
    port = free_udp_port()
    # a pilot's RC is present: PX4 accepts POSCTL only with manual control
    cfg = sim_config(vehicle={"manual_control": True})
    async with Emulator(cfg, link_url=f"udpout://127.0.0.1:{port}?follow=1", clock="realtime", speed=2.0) as emu:
        out = await asyncio.get_running_loop().run_in_executor(None, _client_session, port)
        assert out["autopilot"] == mavutil.mavlink.MAV_AUTOPILOT_PX4
        assert out["mode_ack"] == mavutil.mavlink.MAV_RESULT_ACCEPTED
        assert out["flightmode"] == "POSCTL"
        assert out["arm_ack"] == mavutil.mavlink.MAV_RESULT_ACCEPTED
        assert out["armed"] and emu.vehicle.armed
        assert out["loss_t"] == 1.0
        assert out["loss_t_set"] == ("COM_OF_LOSS_T", 0.7)
        assert emu.vehicle.params["COM_OF_LOSS_T"] == pytest.approx(0.7)
        assert out["obl_act"] == 5 and emu.vehicle.params["COM_OBL_RC_ACT"] == 5
