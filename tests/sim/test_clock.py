"""The vehicle's own clock: lockstep waits at each state sample for its answer, link faults on the virtual clock,
reproducible bytes, the offboard-loss timer on virtual time, and the ground station link."""

from __future__ import annotations

import asyncio
import math
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge import Emulator
from sim_bridge.emulator import answer_stamps_in_frames

from .conftest import async_test, free_udp_port, sim_config
from .udp_client import UdpGcs

pytestmark = pytest.mark.sitl

OFFBOARD = 6 << 16
OFFBOARD_BIN = Path(sys.executable).with_name("offboard")


class Pilot(asyncio.DatagramProtocol):
    """A deterministic offboard controller on a raw socket: every decision follows from what it received.

    Each ODOMETRY newer than the last is answered with a level SET_ATTITUDE_TARGET stamped with the sample's time
    (thrust from a P law on altitude towards ``climb_to_m``, so the flight depends on the samples that arrive).
    From ``t_arm_s`` on, a sample that finds the vehicle disarmed (its last HEARTBEAT) is preceded by an ARM command,
    one that finds it armed but not in OFFBOARD by a DO_SET_MODE OFFBOARD (each at most every 0.5 s of samples).
    ``answer_until_s``: samples stamped later are not answered (a controller that died).
    """

    def __init__(self, climb_to_m: float = 2.0, t_arm_s: float = 0.1, answer_until_s: float = math.inf) -> None:
        self.mav = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.climb_to_m, self.t_arm_s, self.answer_until_s = climb_to_m, t_arm_s, answer_until_s
        self.transport: asyncio.DatagramTransport | None = None
        self.remote: tuple[str, int] | None = None
        self.armed = False
        self.custom_mode = 0
        self.last_t_us = -1
        self.answered: list[int] = []  # time_usec of each sample answered
        self._next_command_us = 0

    def connection_made(self, transport) -> None:
        self.transport = transport

    def send(self, msg: mav.MAVLink_message) -> None:
        self.transport.sendto(msg.pack(self.mav), self.remote)
        self.mav.seq = (self.mav.seq + 1) % 256

    def datagram_received(self, data: bytes, addr) -> None:
        self.remote = addr
        for m in self.mav.parse_buffer(data) or []:
            kind = m.get_type()
            if kind == "HEARTBEAT":
                self.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
                self.custom_mode = m.custom_mode
            elif kind == "ODOMETRY" and m.time_usec > self.last_t_us:
                self.last_t_us = m.time_usec
                self._answer(m)

    def _answer(self, m: mav.MAVLink_message) -> None:
        t_us = m.time_usec
        if t_us * 1e-6 > self.answer_until_s:
            return
        if t_us * 1e-6 >= self.t_arm_s and t_us >= self._next_command_us:
            if not self.armed:
                self.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                                           0, 0))
                self._next_command_us = t_us + 500_000
            elif self.custom_mode != OFFBOARD:
                self.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
                self._next_command_us = t_us + 500_000
        up_m, vup = -m.z, -m.vz
        thrust = min(max(0.5 + 0.15 * (self.climb_to_m - up_m) - 0.2 * vup, 0.1), 0.9)
        self.send(mav.MAVLink_set_attitude_target_message(round(t_us / 1000), 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, thrust))
        self.answered.append(t_us)


async def _pilot(emulator_port: int | None = None, **kwargs) -> Pilot:
    loop = asyncio.get_running_loop()
    _, p = await loop.create_datagram_endpoint(lambda: Pilot(**kwargs), local_addr=("127.0.0.1", 0))
    if emulator_port is not None:
        p.remote = ("127.0.0.1", emulator_port)
    return p


def _cfg(faults: dict | None = None, **clock):
    return sim_config(clock={"mode": "lockstep", "lockstep_timeout_s": 10.0, **clock},
                      vehicle={"estimator_init_s": 0.0, "streams_hz": {"ODOMETRY": 100.0}}, faults=faults or {})


async def _fly(cfg, seconds: float, on_step=None, **pilot) -> tuple[Emulator, Pilot]:
    """The pilot's socket first, the emulator sending to it from boot; flown until ``seconds`` of virtual time.
    ``on_step(emulator, vehicle)`` after every physics step."""
    p = await _pilot(**pilot)
    port = p.transport.get_extra_info("sockname")[1]
    emu = Emulator(cfg, link_url=f"udpout://127.0.0.1:{port}?follow=1")
    if on_step is not None:
        emu.on_step(lambda v: on_step(emu, v))
    await emu.start()
    try:
        assert await emu.wait_for(lambda v: v.time_s >= seconds, timeout_s=90.0), emu.counters()
    finally:
        await emu.stop()
        p.transport.close()
    return emu, p


@async_test
async def test_lockstep_applies_each_answer_at_its_sample_time_plus_the_controller_latency():
    applied: list[float] = []  # virtual times a new setpoint took effect
    seen = [-1.0]

    def record(_emu, v):
        if v.last_setpoint_s != seen[0] and isinstance(v.last_setpoint_s, float) and v.last_setpoint_s >= 0.0:
            seen[0] = v.last_setpoint_s
            applied.append(v.last_setpoint_s)

    emu, p = await _fly(_cfg(controller_latency_s=0.007), 1.5, record)
    assert len(p.answered) >= 140  # 100 Hz samples, each answered
    answered_us = set(p.answered)
    late = [a for a in applied[5:-2] if round((a - 0.007) * 1e6) not in answered_us]
    assert applied[5:-2] and not late, late[:5]
    c = emu.counters()
    assert c["clock.answers"] >= 140 and c.get("clock.unanswered", 0) == 0


@async_test
async def test_uplink_delay_takes_effect_on_the_virtual_clock():
    applied: list[float] = []

    def record(_emu, v):
        if not applied or v.last_setpoint_s != applied[-1]:
            applied.append(v.last_setpoint_s)

    cfg = _cfg({"uplink": {"delay_s": 0.05}}, controller_latency_s=0.004)
    emu, p = await _fly(cfg, 1.0, record)
    samples_s = {round(t * 1e-6, 6) for t in p.answered}
    effects = [a for a in applied if math.isfinite(a) and a > 0.2]
    assert effects and all(round(a - 0.054, 6) in samples_s for a in effects), effects[:5]
    assert emu.counters()["uplink.delayed"] > 50


@async_test
async def test_lost_setpoints_leave_the_last_in_force_and_the_offboard_loss_timer_runs_on_virtual_time():
    # The uplink goes dark for 3 s of virtual time once the vehicle flies in OFFBOARD: no answer arrives, the clock
    # goes on at once (the injector says each answer was lost), and COM_OF_LOSS_T later the failsafe takes over.
    offboard: list[float] = []   # virtual times in OFFBOARD
    lost: list[float] = []       # ... and without an offboard signal (older than COM_OF_LOSS_T)
    thrust: list[float] = []     # the thrust setpoint in force during the outage

    def record(_emu, v):
        if v.mode.name == "OFFBOARD":
            offboard.append(v.time_s)
            if not v.offboard_signal:
                lost.append(v.time_s)
            elif v.time_s > 2.05:
                thrust.append(v.setpoint.thrust)

    cfg = sim_config(clock={"mode": "lockstep", "lockstep_timeout_s": 10.0},
                     vehicle={"estimator_init_s": 0.0, "streams_hz": {"ODOMETRY": 100.0},
                              "params": {"COM_OF_LOSS_T": 0.5}},
                     faults={"uplink": {"outages_s": [[2.0, 5.0]]}})
    emu, _ = await _fly(cfg, 4.0, record)
    assert offboard and offboard[0] < 1.5
    # the last setpoint got through just before 2.0 s (in force, unchanged, meanwhile); the loss half a second
    # of virtual time later, while the controller went on answering every sample at once
    assert lost and lost[0] == pytest.approx(2.0 + 0.5, abs=0.02), lost[:3]
    assert thrust and len(set(thrust)) == 1
    c = emu.counters()
    assert c["clock.answers_lost"] > 150 and c.get("clock.unanswered", 0) == 0


@async_test
async def test_a_silent_controller_is_waited_for_at_most_the_timeout_then_counted():
    cfg = _cfg(lockstep_timeout_s=0.02)
    emu, _ = await _fly(cfg, 0.6, answer_until_s=0.3)
    c = emu.counters()
    # 100 Hz samples: about 30 answered, then each later one waited for 20 ms of wall time and counted
    assert 25 <= c["clock.answers"] <= 35
    assert c["clock.unanswered"] >= 25
    assert emu.time_s >= 0.6


async def _digest(seed: int) -> tuple[str, dict, float]:
    faults = {"seed": seed,
              "uplink": {"drop_probability": 0.2, "delay_s": 0.01, "jitter_s": 0.01, "duplicate_probability": 0.1,
                         "reorder_probability": 0.1, "reorder_delay_s": 0.03},
              "downlink": {"drop_probability": 0.2, "delay_s": 0.01, "jitter_s": 0.01, "corrupt_probability": 0.05}}
    at_4_s: list[tuple[str, dict, float]] = []  # taken at the step that reaches 4 s of virtual time

    def snapshot(emu, v):
        if not at_4_s and v.time_s >= 4.0:
            at_4_s.append((emu.sent_digest(), emu.counters(), float(-v.true_state().position_ned_m[2])))

    await _fly(_cfg(faults), 4.1, snapshot)
    return at_4_s[0]


@async_test
async def test_two_lockstep_runs_with_the_same_seed_send_the_same_bytes_under_loss_and_delay():
    a, ca, up_a = await _digest(5)
    b, cb, up_b = await _digest(5)
    c, _, _ = await _digest(6)
    assert a == b and up_a == up_b
    assert a != c
    assert up_a > 0.5  # it flew (armed, OFFBOARD, climbing) through the faults
    for k in ("uplink.dropped", "uplink.delayed", "downlink.dropped", "downlink.corrupted", "uplink.duplicated"):
        assert ca[k] > 0 and ca[k] == cb[k], k


def test_answer_stamps_are_read_from_raw_frames_of_all_three_setpoints():
    m = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    frames = (mav.MAVLink_set_attitude_target_message(1234, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5).pack(m)
              + mav.MAVLink_set_actuator_control_target_message(5_678_000, 0, 1, 1, [0] * 8).pack(m)
              + mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(m)
              + mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0xFF8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                                                                  0).pack(m))
    assert answer_stamps_in_frames(frames) == [1234, 5678, 0]


@async_test
async def test_ground_station_link_sees_heartbeat_and_position_while_a_service_flies_the_offboard_link(tmp_path):
    from offboard.evaluation.sitl import link_service
    from offboard.faults import Scenario, _reference, _service_config

    gcs = await UdpGcs.open(local_port=0)
    cfg = sim_config(clock={"mode": "lockstep"}, vehicle={"estimator_init_s": 0.0})
    emu = Emulator(cfg, link_url="udpin://127.0.0.1:0", gcs_link_url=f"udpout://127.0.0.1:{gcs.port}?follow=1")
    await emu.start()
    svc = link_service(_service_config(Scenario("gcs", "")), _reference(quick=True), tmp_path, lambda _m: None)
    try:
        await svc.open(f"udpout://127.0.0.1:{emu.local_address[1]}")
        task = asyncio.get_running_loop().create_task(svc.fly())
        hb = await gcs.recv("HEARTBEAT", timeout_s=30.0, where=lambda m: m.custom_mode == OFFBOARD
                            and m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)
        first = await gcs.recv("LOCAL_POSITION_NED", timeout_s=30.0)
        later = await gcs.recv("LOCAL_POSITION_NED", timeout_s=30.0, where=lambda m: m.time_boot_ms
                               > first.time_boot_ms + 3000)
        assert later.z < first.z - 0.2  # climbing (NED: up is -z) on the service's trajectory
        # the ground station link has its own streams: normal-mode rates (no ODOMETRY), and turning one on here
        # leaves the offboard link's (the service's 100 Hz ODOMETRY) as it is
        assert not [m for m in gcs.drain() if m.get_type() == "ODOMETRY"]
        offboard_odometry_us = emu.vehicle.streams.interval_us("ODOMETRY")
        gcs.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                  mav.MAVLINK_MSG_ID_ODOMETRY, 500_000, 0, 0, 0, 0, 0))
        ack = await gcs.recv("COMMAND_ACK", timeout_s=30.0)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        o1 = await gcs.recv("ODOMETRY", timeout_s=30.0)
        o2 = await gcs.recv("ODOMETRY", timeout_s=30.0)
        assert o2.time_usec - o1.time_usec == pytest.approx(500_000, abs=20_000)
        assert emu.vehicle.streams.interval_us("ODOMETRY") == offboard_odometry_us < 100_000
        result = await asyncio.wait_for(task, 90.0)
        assert result.ok, result.message
    finally:
        await svc.close()
        await emu.stop()
        gcs.close()


def _sim(tmp_path: Path, *args: str, gcs_port: int, seconds: float = 0.3) -> str:
    """Run ``offboard sim --lockstep`` for ``seconds`` (virtual) with ``gcs.udp_out`` at ``gcs_port`` in its
    config; its standard output."""
    cfg = tmp_path / "sim.yaml"
    cfg.write_text(f"vehicle:\n  estimator_init_s: 0.0\ngcs:\n  udp_out: 127.0.0.1:{gcs_port}\n"
                   "clock:\n  lockstep_timeout_s: 0.01\n")
    proc = subprocess.run([str(OFFBOARD_BIN), "sim", "--lockstep", "--vehicle", str(cfg), "--udp-in", "127.0.0.1:0",
                           "--duration", str(seconds), *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_sim_cli_opens_the_ground_station_link_from_the_config_or_the_flag_and_no_gcs_disables_it(tmp_path):
    import socket

    m = mav.MAVLink(None)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b:
        a.bind(("127.0.0.1", 0))
        b.bind(("127.0.0.1", 0))
        for s in (a, b):
            s.setblocking(False)
        port_a, port_b = a.getsockname()[1], b.getsockname()[1]

        def heartbeats(s) -> int:
            n = 0
            while True:
                try:
                    data = s.recv(65536)
                except BlockingIOError:
                    return n
                n += sum(1 for msg in m.parse_buffer(data) or [] if msg.get_type() == "HEARTBEAT")

        out = _sim(tmp_path, gcs_port=port_a)
        assert heartbeats(a) >= 1 and f"ground station link to 127.0.0.1:{port_a}" in out
        out = _sim(tmp_path, "--gcs-udp-out", f"127.0.0.1:{port_b}", gcs_port=port_a)
        assert heartbeats(b) >= 1 and heartbeats(a) == 0
        out = _sim(tmp_path, "--no-gcs", gcs_port=port_a)
        assert heartbeats(a) == 0 and "ground station" not in out
        bad = subprocess.run([str(OFFBOARD_BIN), "sim", "--gcs-udp-out", "nowhere", "--udp-in", "127.0.0.1:0"],
                             capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and "--gcs-udp-out must be HOST:PORT" in bad.stderr
        assert "Traceback" not in bad.stderr


def test_sim_cli_controller_latency_is_checked_and_reaches_the_clock(tmp_path):
    bad = subprocess.run([str(OFFBOARD_BIN), "sim", "--lockstep", "--controller-latency", "-1", "--udp-in",
                          "127.0.0.1:0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--controller-latency must be between 0 and 1 s" in bad.stderr
    out = _sim(tmp_path, "--controller-latency", "0.02", "-v", gcs_port=free_udp_port())
    assert "controller latency 20 ms" in out
