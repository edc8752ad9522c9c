"""The emulator over real loopback sockets: the lockstep clock idle, the paper plant on the wire, bad input, the CLI."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from offboard import frames
from sim_bridge import Emulator
from sim_bridge.cli import link_url_from_flags

from .conftest import async_test, free_udp_port, sim_config
from .udp_client import UdpGcs

pytestmark = pytest.mark.sitl


def lockstep_config(**over):
    base = {"clock": {"mode": "lockstep", "lockstep_timeout_s": 30.0}, "vehicle": {"estimator_init_s": 0.0}}
    for k, v in over.items():
        base[k] = {**base.get(k, {}), **v}
    return sim_config(**base)


@async_test
async def test_lockstep_greets_a_new_peer_with_a_heartbeat_while_waiting_at_the_first_sample():
    # udpin: the boot HEARTBEAT had nobody to go to; the first client must not wait for the 1 Hz slot. The clock
    # waits (10 s of wall time) at its first state sample for an answer that nobody sends.
    cfg = sim_config(clock={"mode": "lockstep", "lockstep_timeout_s": 10.0}, vehicle={"estimator_init_s": 0.0})
    async with Emulator(cfg, link_url="udpin://127.0.0.1:0") as emu:
        gcs = await UdpGcs.open(emu.local_address)
        try:
            gcs.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            hb = await gcs.recv("HEARTBEAT", timeout_s=30.0)
            assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)
            assert hb.custom_mode == (4 << 16 | 3 << 24)  # Hold, the boot mode
            assert emu.vehicle.step_count == 0
            gcs.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))  # the same peer again: no second greeting
            gcs.send(mav.MAVLink_command_long_message(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0))
            await gcs.recv("COMMAND_ACK", timeout_s=30.0)
            assert [m.get_type() for m in gcs.drain()].count("HEARTBEAT") == 0
            assert emu.vehicle.step_count == 0
        finally:
            gcs.close()


@async_test
async def test_lockstep_sends_the_boot_heartbeat_as_soon_as_the_link_opens():
    cfg = sim_config(clock={"mode": "lockstep", "lockstep_timeout_s": 10.0}, vehicle={"estimator_init_s": 0.0})
    gcs = await UdpGcs.open(local_port=0)
    try:
        async with Emulator(cfg, link_url=f"udpout://127.0.0.1:{gcs.port}?follow=1") as emu:
            hb = await gcs.recv("HEARTBEAT", timeout_s=30.0)
            assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
            assert emu.vehicle.step_count == 0
            gcs.send(mav.MAVLink_command_long_message(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0))
            await gcs.recv("COMMAND_ACK", timeout_s=30.0)
            assert [m.get_type() for m in gcs.drain()].count("HEARTBEAT") == 0  # already greeted at boot
    finally:
        gcs.close()


@async_test
async def test_lockstep_runs_the_estimator_start_up_without_waiting_and_then_paces_by_the_timeout():
    # No state sample before the estimator initializes (1 s): nothing to wait for, virtual time runs free; then
    # each unanswered sample (ODOMETRY at 30 Hz) costs one timeout.
    cfg = sim_config(clock={"mode": "lockstep", "lockstep_timeout_s": 0.01})
    async with Emulator(cfg, link_url="udpin://127.0.0.1:0") as emu:
        assert await emu.wait_for(lambda v: v.time_s >= 1.3, timeout_s=60.0)
        assert emu.time_s == pytest.approx(emu.vehicle.step_count * emu.vehicle.dt_s)
        c = emu.counters()
        assert c["clock.unanswered"] >= 5 and c["clock.samples"] >= c["clock.unanswered"]
        assert c.get("clock.answers", 0) == 0


@async_test
async def test_paper_plant_odometry_round_trips_through_frames():
    cfg = lockstep_config(plant={"model": "paper", "initial_position_ned_m": [1.0, 2.0, -3.0],
                                 "initial_yaw_rad": 0.3, "ground_contact": False})
    async with Emulator(cfg, link_url="udpin://127.0.0.1:0") as emu:
        gcs = await UdpGcs.open(emu.local_address)
        try:
            gcs.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0,
                                                      0))
            await gcs.recv("COMMAND_ACK")
            controls = [0.02, -0.01, 0.015, 0.36, 0, 0, 0, 0]
            gcs.send(mav.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, controls))
            gcs.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
            t_us = -1
            for _ in range(30):  # answer each sample; the clock waits at the newest one until it is answered
                m = await gcs.recv("ODOMETRY", where=lambda m, t=t_us: m.time_usec > t)
                t_us = m.time_usec
                gcs.send(mav.MAVLink_set_actuator_control_target_message(t_us, 0, 1, 1, controls))
            m = await gcs.recv("ODOMETRY", where=lambda m, t=t_us: m.time_usec > t)
            x = emu.vehicle.plant.x  # the clock is waiting at the sample m for its answer
            f32 = np.float32
            assert (m.frame_id, m.child_frame_id) == (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_NED)
            np.testing.assert_array_equal([m.x, m.y, m.z], frames.paper_to_ned(x[0:3]).astype(f32))
            np.testing.assert_array_equal([m.vx, m.vy, m.vz], frames.paper_to_ned(x[3:6]).astype(f32))
            np.testing.assert_array_equal(m.q, frames.quat_from_paper_angles(x[6:9]).astype(f32))
            rates = frames.body_rates_from_paper_rates(x[6:9].copy(), x[9:12].copy()).astype(f32)
            np.testing.assert_array_equal([m.rollspeed, m.pitchspeed, m.yawspeed], rates)
            eta = frames.paper_angles_from_quat(np.array(m.q, float))
            np.testing.assert_allclose(eta, x[6:9], atol=1e-6)
            assert abs(x[9:12]).max() > 1e-3  # the torques did something
        finally:
            gcs.close()


@async_test
async def test_garbage_bad_crc_and_unknown_ids_are_counted_and_the_vehicle_keeps_answering():
    async with Emulator(sim_config(), link_url="udpin://127.0.0.1:0") as emu:
        gcs = await UdpGcs.open(emu.local_address)
        try:
            gcs.send_bytes(b"\x00\x01garbage\xfe\xfd" * 20)
            frame = bytearray(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(gcs.mav))
            frame[-1] ^= 0xFF
            gcs.send_bytes(bytes(frame))
            unknown = bytearray(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(gcs.mav))
            unknown[7:10] = (60000).to_bytes(3, "little")  # msgid nobody knows (CRC extra unknown)
            gcs.send_bytes(bytes(unknown))
            gcs.send(mav.MAVLink_command_long_message(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0))
            ack = await gcs.recv("COMMAND_ACK")
            assert ack.result == mav.MAV_RESULT_UNSUPPORTED
            c = emu.counters()
            assert c["link.rx_bad_crc"] >= 1
            assert c["link.rx_garbage_bytes"] + c["link.rx_bad_frames"] > 0
            assert c["link.rx_unknown_id"] + c["link.rx_bad_crc"] >= 2
            await gcs.recv("HEARTBEAT", timeout_s=5.0)
        finally:
            gcs.close()


def test_cli_flags_map_to_px4_sitl_link_by_default():
    assert link_url_from_flags(None, None) == "udpout://127.0.0.1:14540?local=0.0.0.0:14580&follow=1"
    assert link_url_from_flags(None, ":14600") == "udpin://0.0.0.0:14600"
    assert link_url_from_flags("10.0.0.2:14550", "127.0.0.1:0") == (
        "udpout://10.0.0.2:14550?local=127.0.0.1:0&follow=1")


def test_cli_runs_for_a_duration_and_reports_bad_config(tmp_path, capsys):
    from offboard.cli import main

    port = free_udp_port()
    assert main(["sim", "--udp-out", f"127.0.0.1:{port}", "--udp-in", "127.0.0.1:0", "--lockstep",
                 "--duration", "0.1"]) == 0
    assert "stopped" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant:\n  modle: paper\n")
    assert main(["sim", "--vehicle", str(bad), "--udp-in", "127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert "plant.modle" in err and "unknown key" in err
    assert main(["sim", "--udp-in", "127.0.0.1:0", "--lockstep", "--speed", "2"]) == 2


@async_test
async def test_realtime_speed_factor_runs_simulated_time_faster():
    async with Emulator(sim_config(), link_url="udpin://127.0.0.1:0", clock="realtime", speed=4.0) as emu:
        assert await emu.wait_for(lambda v: v.time_s >= 2.0, timeout_s=60.0)
        assert emu.clock == "realtime" and emu.speed == 4.0


@async_test
async def test_offboard_rules_on_the_wire_refusal_then_loss_to_land_with_statustext():
    cfg = sim_config(vehicle={"params": {"COM_OBL_RC_ACT": 4, "COM_OF_LOSS_T": 0.5}})
    # real time (speed 1): a setpoint every 40 ms against a 0.5 s loss timeout, so that only the end of the stream,
    # never a busy machine's late wake-up, loses offboard
    async with Emulator(cfg, link_url="udpin://127.0.0.1:0", clock="realtime", speed=1.0) as emu:
        gcs = await UdpGcs.open(emu.local_address)
        try:
            set_offboard = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
            gcs.send(set_offboard)
            ack = await gcs.recv("COMMAND_ACK")
            assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED
            await gcs.recv("STATUSTEXT", where=lambda m: "Offboard" in m.text)
            assert await emu.wait_for(lambda v: v.position_valid, 30.0)
            gcs.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0,
                                                      0))
            for _ in range(10):
                gcs.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.7))
                await asyncio.sleep(0.02)
            gcs.send(set_offboard)
            await gcs.recv("COMMAND_ACK", where=lambda m: m.command == mav.MAV_CMD_DO_SET_MODE and m.result == 0)
            for _ in range(25):  # ~1 s of climbing
                gcs.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.7))
                await asyncio.sleep(0.04)
            gcs.drain()
            text = await gcs.recv("STATUSTEXT", where=lambda m: "Offboard lost" in m.text)
            assert "Land" in text.text
            await gcs.recv("HEARTBEAT", where=lambda m: m.custom_mode == (4 << 16 | 6 << 24))
            assert emu.vehicle.offboard_loss_events == 1
        finally:
            gcs.close()



async def _count_in_sim_time(gcs: UdpGcs, kind: str, seconds: float) -> int:
    """How many ``kind`` arrive stamped within the next ``seconds`` of simulated time (ATTITUDE_QUATERNION, always
    on, is the clock)."""
    gcs.drain()
    t0 = (await gcs.recv("ATTITUDE_QUATERNION", timeout_s=60.0)).time_boot_ms
    t1 = t0 + round(seconds * 1000)
    n = 0
    while True:
        m = await asyncio.wait_for(gcs.inbox.get(), 60.0)
        if m.get_type() == kind and t0 <= m.time_boot_ms < t1:
            n += 1
        elif m.get_type() == "ATTITUDE_QUATERNION" and m.time_boot_ms >= t1:
            return n


@async_test
async def test_stream_disabled_then_interval_zero_comes_back_at_its_default_rate_on_the_wire():
    set_interval = mav.MAV_CMD_SET_MESSAGE_INTERVAL
    gpi = mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    async with Emulator(sim_config(vehicle={"estimator_init_s": 0.0}), link_url="udpin://127.0.0.1:0",
                        clock="realtime", speed=2.0) as emu:
        gcs = await UdpGcs.open(emu.local_address)
        try:
            gcs.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            assert await _count_in_sim_time(gcs, "GLOBAL_POSITION_INT", 2.0) == pytest.approx(100, abs=2)  # 50 Hz
            gcs.send(mav.MAVLink_command_long_message(1, 1, set_interval, 0, gpi, -1, 0, 0, 0, 0, 0))
            assert (await gcs.recv("COMMAND_ACK", where=lambda m: m.command == set_interval)).result == 0
            assert await _count_in_sim_time(gcs, "GLOBAL_POSITION_INT", 2.0) == 0
            gcs.send(mav.MAVLink_command_long_message(1, 1, set_interval, 0, gpi, 0, 0, 0, 0, 0, 0))
            assert (await gcs.recv("COMMAND_ACK", where=lambda m: m.command == set_interval)).result == 0
            assert await _count_in_sim_time(gcs, "GLOBAL_POSITION_INT", 2.0) == pytest.approx(100, abs=2)
        finally:
            gcs.close()


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_a_diverging_plant_stops_the_clock_with_one_line_and_no_traceback(clock: str, caplog) -> None:
    """A non-finite plant state (a crash, on a real vehicle) ends the emulator's clock cleanly: one error line
    saying when, ``diverged`` set, a CRITICAL STATUSTEXT queued, and ``stop()`` does not raise."""
    import logging

    from sim_bridge import load_sim_config

    async def main() -> Emulator:
        emu = Emulator(load_sim_config(None), link_url="udpin://127.0.0.1:0", clock=clock)
        await emu.start()
        await asyncio.sleep(0.1)
        emu.vehicle.plant.x[:] = np.nan
        deadline = asyncio.get_running_loop().time() + 10.0
        while emu.diverged is None and asyncio.get_running_loop().time() < deadline:
            await asyncio.sleep(0.02)
        await emu.stop()
        return emu

    with caplog.at_level(logging.ERROR, logger="sim_bridge"):
        emu = asyncio.run(main())
    assert emu.diverged is not None and "physics diverged at t = " in emu.diverged
    assert any("physics diverged" in r.getMessage() for r in caplog.records)
