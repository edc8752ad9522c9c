"""Offboard service: state-in -> setpoint-out latency at 250 Hz over loopback beside MAVSDK; lockstep speed.

Latency: a stimulus process-side peer (this process) looks like PX4 (heartbeat, command acks) and sends
ODOMETRY at 250 Hz for 30 s along the paper's trajectory; it timestamps each datagram on the socket as it goes
out and as the answering SET_ATTITUDE_TARGET comes in (matched by timestamp for the service, by an id carried in
x and returned as thrust for MAVSDK). The service is ``offboard run`` in its own process, flying the law at up
to 250 Hz in OFFBOARD; beside it, in the same run, a MAVSDK 4.x client in its own process answers the same
stream with ``OffboardAsync.set_attitude`` and a trivial law (thrust = x). The service's own arrival -> send
latency (its CSV) is printed too. Lockstep: emulator + service over loopback UDP, the 60 s flight, simulated
seconds per wall second.

Targets: p50 <= 120 us (including the controller step), p99 <= 1 ms; lockstep >= 20x real time.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import csv
import math
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from bench._common import NAN21, OFFBOARD_MODE, REPO, free_udp_port

TARGET_P50_US = 120.0
TARGET_P99_US = 1000.0
TARGET_LOCKSTEP_X = 20.0
RATE_HZ = 250.0
DURATION_S = 30.0



class Stimulus(asyncio.DatagramProtocol):
    """A PX4-looking peer that streams ODOMETRY and times the setpoints that answer it."""

    def __init__(self, dest: tuple[str, int], encode_id_in_x: bool) -> None:
        self.dest = dest
        self.encode_id_in_x = encode_id_in_x
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.transport: asyncio.DatagramTransport | None = None
        self.mode = 3 << 16
        self.armed = False
        self.sent: dict[int, float] = {}
        self.latency_us: list[float] = []
        self.measuring = False
        self.replies = 0
        self.first_reply_wall: float | None = None
        self.k = 0
        self.offboard_k: int | None = None
        self.offboard_wall: float | None = None
        from offboard.config import load_config

        self.reference = load_config(REPO / "configs" / "paper.yaml").reference

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def _send(self, msg: mavlink2.MAVLink_message) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        assert self.transport is not None
        self.transport.sendto(buf, self.dest)

    def heartbeat(self) -> None:
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        self._send(mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, base,
                                                      self.mode, mavlink2.MAV_STATE_ACTIVE, 3))

    def odometry(self, k: int) -> None:
        # The vehicle flies the service's reference exactly (from where it stood, from the moment it went into
        # OFFBOARD), so the law runs in its normal regime for the whole measurement.
        self.k = k
        t_s = (k - self.offboard_k) / RATE_HZ if self.offboard_k is not None else 0.0
        p, v, _, _ = self.reference.sample(min(max(t_s, 0.0), 60.0))
        x = (k % 1000) * 1e-3 if self.encode_id_in_x else float(p[0])
        msg = mavlink2.MAVLink_odometry_message(
            k * 4000, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_NED, x, float(p[1]), -float(p[2]),
            [1.0, 0.0, 0.0, 0.0], float(v[0]), float(v[1]), -float(v[2]), 0.0, 0.0, 0.0, NAN21, NAN21, 0, 0, 100)
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        key = k % 1000 if self.encode_id_in_x else k * 4
        assert self.transport is not None
        t = time.perf_counter()
        self.transport.sendto(buf, self.dest)
        if self.measuring:
            self.sent[key] = t

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        t = time.perf_counter()
        self.dest = addr
        msgs = self.parser.parse_buffer(data) or []
        for m in msgs:
            mid = m.get_msgId()
            if mid == mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
                self.replies += 1
                if self.first_reply_wall is None:
                    self.first_reply_wall = t
                key = int(round(m.thrust * 1000)) % 1000 if self.encode_id_in_x else m.time_boot_ms
                sent = self.sent.pop(key, None)
                if sent is not None:
                    self.latency_us.append((t - sent) * 1e6)
            elif mid == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG:
                if m.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
                    self.armed = m.param1 == 1.0
                elif m.command == mavlink2.MAV_CMD_DO_SET_MODE:
                    self.mode = (int(m.param2) << 16) | (int(m.param3) << 24)
                    if self.mode == OFFBOARD_MODE and self.offboard_wall is None:
                        self.offboard_wall = t
                        self.offboard_k = self.k + 1
                self._send(mavlink2.MAVLink_command_ack_message(m.command, mavlink2.MAV_RESULT_ACCEPTED, 0, 0,
                                                                m.get_srcSystem(), m.get_srcComponent()))
                self.heartbeat()


async def _drive(stim: Stimulus, start_measuring, duration_s: float, setup_timeout_s: float = 60.0) -> None:
    """Stream at RATE_HZ (absolute schedule) until ``duration_s`` of measurement have passed."""
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    k = 0
    measure_from: float | None = None
    next_hb = t0
    while True:
        now = loop.time()
        if now >= next_hb:
            stim.heartbeat()
            next_hb += 1.0
        stim.odometry(k)
        k += 1
        if measure_from is None and start_measuring():
            measure_from = now + 1.0
        if measure_from is not None and not stim.measuring and now >= measure_from:
            stim.measuring = True
        if measure_from is not None and now >= measure_from + duration_s:
            return
        if measure_from is None and now - t0 > setup_timeout_s:
            raise RuntimeError("the client never started answering")
        delay = t0 + k / RATE_HZ - loop.time()
        await asyncio.sleep(max(0.0, delay))


def _stats(values: list[float]) -> dict[str, float]:
    if not values:
        return {"n": 0, "p50": math.nan, "p99": math.nan, "max": math.nan}
    a = np.asarray(values)
    return {"n": len(a), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def _stop(proc: subprocess.Popen, grace_s: float = 15.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5.0)


async def bench_service(duration_s: float = DURATION_S) -> dict[str, object]:
    """``offboard run`` at 250 Hz in its own process against the stimulus."""
    port = free_udp_port()
    log_dir = Path(tempfile.mkdtemp(prefix="bench_service_"))
    proc = subprocess.Popen([sys.executable, "-m", "offboard.cli", "run", "--udp", f"127.0.0.1:{port}", "--arm",
                             "--rate", str(RATE_HZ), "--end", "hold", "--log-dir", str(log_dir)],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    loop = asyncio.get_running_loop()
    try:
        transport, stim = await loop.create_datagram_endpoint(
            lambda: Stimulus(("127.0.0.1", port), encode_id_in_x=False), local_addr=("127.0.0.1", 0))
        await _drive(stim, lambda: stim.offboard_wall is not None and stim.replies > 0, duration_s)
        stim.measuring = False
        proc.send_signal(signal.SIGTERM)
        end = loop.time() + 10.0
        while proc.poll() is None and loop.time() < end:  # keep answering its Hold command while it exits
            stim.odometry(0)
            await asyncio.sleep(0.05)
        transport.close()
    finally:
        _stop(proc)
    internal: list[float] = []
    phases: list[str] = []
    csv_path = log_dir / "controller.csv"
    if csv_path.is_file():
        with csv_path.open() as f:
            rows = list(csv.DictReader(f))
        internal = [float(r["latency_us"]) for r in rows if r["phase"] == "trajectory"]
        phases = sorted({r["phase"] for r in rows})
    return {"round_trip_us": _stats(stim.latency_us), "internal_us": _stats(internal),
            "sent": len(stim.latency_us) + len(stim.sent), "log_dir": str(log_dir), "phases": phases}


async def mavsdk_client(port: int, duration_s: float) -> None:
    """The MAVSDK side: discover the vehicle, answer each ODOMETRY with set_attitude(thrust = x)."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=30.0)
        if system is None:
            raise SystemExit("mavsdk: no autopilot")
        telemetry, offboard = TelemetryAsync(system), OffboardAsync(system)
        end = time.monotonic() + duration_s
        async for odom in telemetry.subscribe_odometry():
            await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, float(odom.position_body.x_m)))
            if time.monotonic() > end:
                break


async def bench_mavsdk(duration_s: float = DURATION_S) -> dict[str, object]:
    port = free_udp_port()
    proc = subprocess.Popen([sys.executable, "-m", "bench.bench_service", "--mavsdk-client", str(port),
                             str(duration_s + 90.0)], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    loop = asyncio.get_running_loop()
    try:
        transport, stim = await loop.create_datagram_endpoint(
            lambda: Stimulus(("127.0.0.1", port), encode_id_in_x=True), local_addr=("127.0.0.1", 0))
        await _drive(stim, lambda: stim.replies > 0, duration_s)
        transport.close()
    finally:
        _stop(proc, 5.0)
    return {"round_trip_us": _stats(stim.latency_us), "sent": len(stim.latency_us) + len(stim.sent)}


def bench_lockstep() -> dict[str, float] | None:
    """The demo's flight in lockstep (attitude on the rigid body, torque on the paper plant): simulated seconds
    per wall second over the 60 s trajectory, and over the whole flight (discovery to landing)."""
    try:
        from offboard.service.demo import fly_demo
    except ImportError:
        return None
    out: dict[str, float] = {}
    for output in ("attitude", "torque"):
        with tempfile.TemporaryDirectory() as d:
            report = fly_demo(Path(d), output=output, lockstep=True, figures=False, quiet=True)
        sim_s, wall_s = report["trajectory_sim_s"], report["trajectory_wall_s"]
        out[f"{output}_trajectory_x"] = sim_s / wall_s
        out[f"{output}_trajectory_wall_s"] = wall_s
        out[f"{output}_flight_x"] = report["sim_time_s"] / report["flight_wall_s"]
        out[f"{output}_flight_sim_s"] = report["sim_time_s"]
        out[f"{output}_rate_hz"] = report["loop"]["steps"] / report["sim_time_s"]
    return out


def _line(name: str, s: dict[str, float]) -> str:
    return (f"  {name:34s} n={s['n']:6d}  p50 {s['p50']:8.1f} us  p99 {s['p99']:8.1f} us  max {s['max']:9.1f} us")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_service")
    parser.add_argument("--mavsdk-client", nargs=2, metavar=("PORT", "DURATION"), help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=float, default=DURATION_S)
    parser.add_argument("--skip", choices=("mavsdk", "lockstep", "latency"), action="append", default=[])
    args = parser.parse_args(argv if argv is not None else (sys.argv[1:] if __name__ == "__main__" else []))
    if args.mavsdk_client:
        asyncio.run(mavsdk_client(int(args.mavsdk_client[0]), float(args.mavsdk_client[1])))
        return
    print(f"state-in -> setpoint-out on loopback, ODOMETRY at {RATE_HZ:g} Hz for {args.duration:g} s "
          f"(targets: p50 <= {TARGET_P50_US:g} us, p99 <= {TARGET_P99_US:g} us)")
    if "latency" not in args.skip:
        ours = asyncio.run(bench_service(args.duration))
        rt, inner = ours["round_trip_us"], ours["internal_us"]
        print(_line("offboard run, round trip", rt) + f"  [{_verdict(rt)}]")
        print(_line("offboard run, arrival->send (CSV)", inner) + f"  [{_verdict(inner)}]")
        print(f"  ({ours['sent']} states measured; replies missing: {ours['sent'] - rt['n']}; service phases: "
              f"{', '.join(ours['phases'])}; logs in {ours['log_dir']})")
    if "mavsdk" not in args.skip:
        try:
            theirs = asyncio.run(bench_mavsdk(args.duration))
            print(_line("MAVSDK set_attitude, round trip", theirs["round_trip_us"]) + "  [reference]")
            print(f"  ({theirs['sent']} states measured; replies missing: "
                  f"{theirs['sent'] - theirs['round_trip_us']['n']})")
        except Exception as exc:  # the comparison must not hide our own figures
            print(f"  MAVSDK comparison failed: {exc!r}")
    if "lockstep" not in args.skip:
        lock = bench_lockstep()
        if lock is None:
            print("lockstep: emulator demo not available in this tree")
        else:
            for output, plant in (("attitude", "rigid body, 250 Hz"), ("torque", "paper plant, 100 Hz")):
                speed = lock[f"{output}_trajectory_x"]
                ok = "ok" if speed >= TARGET_LOCKSTEP_X else "MISSED"
                print(f"lockstep, {output} ({plant}): 60 s trajectory in {lock[f'{output}_trajectory_wall_s']:.2f} s "
                      f"wall = {speed:.1f}x (target >= {TARGET_LOCKSTEP_X:g}x) [{ok}]; whole flight "
                      f"{lock[f'{output}_flight_sim_s']:.0f} s at {lock[f'{output}_flight_x']:.1f}x")


def _verdict(s: dict[str, float]) -> str:
    if not s["n"]:
        return "no data"
    return "ok" if s["p50"] <= TARGET_P50_US and s["p99"] <= TARGET_P99_US else "MISSED"


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        main()
