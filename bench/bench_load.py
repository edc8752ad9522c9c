"""Load: a 1 kHz telemetry flood and a 1 kHz control loop for 60 s against ``offboard run``.

A PX4-looking peer (this process) sends ODOMETRY at 1 kHz along the service's reference, plus a flood of other
telemetry (ATTITUDE, HIGHRES_IMU, LOCAL_POSITION_NED, each at 1 kHz: 4 000 datagrams/s in all), answers the
service's commands, and reads every SET_ATTITUDE_TARGET that comes back. The service is ``offboard run --rate
1000`` in its own process, flying the law in OFFBOARD on every sample.

Backlog: each setpoint carries the vehicle time (ms) of the state it answered; at its arrival the peer compares
it with the newest state it has sent. A service that queued input would answer older and older states; one
that always uses the newest answers within a sample or two, the same at the end as at the start.
CPU and memory of the service process from ``/proc/<pid>/stat`` and ``/proc/<pid>/status`` (VmRSS) every
second; memory flat means the RSS does not grow from 10 s into the run to its end.

Targets: control rate >= 950 Hz; answered state at most 5 samples behind the newest (p99), and no growth
(p99 of the last 10 s <= p99 of the first 10 s + 1); RSS growth <= 2 MiB from 10 s to the end.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from bench._common import NAN21, REPO, AcceptsCommands, figure, free_udp_port

RATE_HZ = 1000.0
DURATION_S = 60.0
TARGET_RATE_HZ = 950.0
TARGET_LAG_P99 = 5
TARGET_RSS_GROWTH_MIB = 2.0
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")



def proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (``/proc/<pid>/stat`` fields 14 and 15)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def proc_rss_mib(pid: int) -> float:
    """Resident set size of process ``pid`` (MiB, ``VmRSS`` of ``/proc/<pid>/status``)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


class Peer(AcceptsCommands, asyncio.DatagramProtocol):
    """PX4-looking peer: 1 kHz ODOMETRY along the reference plus a telemetry flood; records answered states."""

    def __init__(self, dest: tuple[str, int]) -> None:
        from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config

        self.dest = dest
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.transport: asyncio.DatagramTransport | None = None
        self.mode = 3 << 16
        self.armed = False
        self.k = 0                      # newest state sent (its vehicle time is k ms)
        self.offboard_k: int | None = None
        self.measuring = False
        self.lags: list[tuple[float, int]] = []  # (wall time, newest k sent - k answered)
        self.replies = 0
        self.bad_replies = 0
        from offboard.config import load_config

        cfg = load_service_config(DEFAULT_SERVICE_CONFIG)
        self.reference = load_config(cfg.controller_config).reference
        # The flood: pre-packed (their content does not matter, their cost to the service does).
        self.flood = [m.pack(self.mav) for m in (
            mavlink2.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            mavlink2.MAVLink_highres_imu_message(0, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0,
                                                 20.0, 0x1FFF),
            mavlink2.MAVLink_local_position_ned_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))]
        self.flood_sent = 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def _send(self, msg: mavlink2.MAVLink_message) -> None:
        assert self.transport is not None
        self.transport.sendto(msg.pack(self.mav), self.dest)

    def heartbeat(self) -> None:
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        self._send(mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, base,
                                                      self.mode, mavlink2.MAV_STATE_ACTIVE, 3))

    def tick(self, k: int, flood: bool) -> None:
        """State sample ``k`` (vehicle time k ms), on the reference from the OFFBOARD switch; then the flood."""
        assert self.transport is not None
        t_s = (k - self.offboard_k) / RATE_HZ if self.offboard_k is not None else 0.0
        p, v = self.reference.sample(min(max(t_s, 0.0), 60.0))[:2]
        self.transport.sendto(mavlink2.MAVLink_odometry_message(
            k * 1000, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_NED, float(p[0]), float(p[1]),
            -float(p[2]), [1.0, 0.0, 0.0, 0.0], float(v[0]), float(v[1]), -float(v[2]), 0.0, 0.0, 0.0, NAN21, NAN21,
            0, 0, 100).pack(self.mav), self.dest)
        self.k = k
        if flood:
            for buf in self.flood:
                self.transport.sendto(buf, self.dest)
            self.flood_sent += len(self.flood)

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        now = time.perf_counter()
        for m in self.parser.parse_buffer(data) or []:
            mid = m.get_msgId()
            if mid == mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
                self.replies += 1
                if self.measuring:
                    lag = self.k - int(m.time_boot_ms)
                    if lag < 0:
                        self.bad_replies += 1
                    self.lags.append((now, lag))
            elif mid == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG:
                self.on_command(m)


async def run_load(duration_s: float = DURATION_S, flood: bool = True) -> dict[str, object]:
    port = free_udp_port()
    log_dir = Path(tempfile.mkdtemp(prefix="bench_load_"))
    proc = subprocess.Popen([sys.executable, "-m", "offboard.cli", "run", "--udp", f"127.0.0.1:{port}", "--arm",
                             "--rate", str(RATE_HZ), "--end", "hold", "--log-dir", str(log_dir)],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    loop = asyncio.get_running_loop()
    samples: list[tuple[float, float, float]] = []  # (wall s from measurement start, cpu s, rss MiB)
    peer: Peer | None = None
    try:
        transport, peer = await loop.create_datagram_endpoint(lambda: Peer(("127.0.0.1", port)),
                                                              local_addr=("127.0.0.1", 0))
        t0 = loop.time()
        k = 0
        next_hb = t0
        t_measure: float | None = None
        next_probe = math.inf
        while True:
            now = loop.time()
            if now >= next_hb:
                peer.heartbeat()
                next_hb += 1.0
            k += 1
            peer.tick(k, flood=flood)
            if t_measure is None:
                if peer.offboard_k is not None:
                    t_measure = now + 1.0  # a second into the trajectory: the law flying at full rate
                    next_probe = t_measure
                elif now - t0 > 90.0:
                    raise RuntimeError("the service never engaged OFFBOARD")
            elif not peer.measuring and now >= t_measure:
                peer.measuring = True
                replies0, k0, flood0, wall0 = peer.replies, k, peer.flood_sent, time.perf_counter()
            if now >= next_probe:
                samples.append((now - t_measure, proc_cpu_s(proc.pid), proc_rss_mib(proc.pid)))
                next_probe += 1.0
            if t_measure is not None and now >= t_measure + duration_s:
                break
            await asyncio.sleep(max(0.0, t0 + k / RATE_HZ - loop.time()))
        measured_s = time.perf_counter() - wall0
        replies = peer.replies - replies0
        states, flooded = k - k0, peer.flood_sent - flood0
        peer.measuring = False
        proc.send_signal(signal.SIGTERM)
        end = loop.time() + 15.0
        while proc.poll() is None and loop.time() < end:  # keep answering its Hold command while it exits
            k += 1
            peer.tick(k, flood=False)
            await asyncio.sleep(0.01)
        transport.close()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10.0)
    assert peer is not None
    lag_t = np.array([t for t, _ in peer.lags])
    lag = np.array([n for _, n in peer.lags])
    start, stop = lag_t[0], lag_t[-1]
    first, last = lag[lag_t <= start + 10.0], lag[lag_t >= stop - 10.0]
    cpu = np.array([c for _, c, _ in samples])
    rss = np.array([r for _, _, r in samples])
    wall = np.array([w for w, _, _ in samples])
    at10 = rss[np.searchsorted(wall, 10.0)] if wall[-1] >= 10.0 else rss[0]
    return {
        "duration_s": measured_s, "states": states, "flood": flooded, "replies": replies,
        "rate_hz": replies / measured_s, "lag_p50": float(np.percentile(lag, 50)),
        "lag_p99": float(np.percentile(lag, 99)), "lag_max": int(lag.max()),
        "lag_first10_p99": float(np.percentile(first, 99)), "lag_last10_p99": float(np.percentile(last, 99)),
        "negative_lags": peer.bad_replies,
        "cpu_percent": 100.0 * (cpu[-1] - cpu[0]) / max(wall[-1] - wall[0], 1e-9),
        "rss_start_mib": float(rss[0]), "rss_10s_mib": float(at10), "rss_end_mib": float(rss[-1]),
        "rss_max_mib": float(rss.max()), "rss_growth_mib": float(rss[-1] - at10), "log_dir": str(log_dir),
        "exit_status": proc.returncode,
    }


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_load")
    parser.add_argument("--duration", type=float, default=DURATION_S)
    parser.add_argument("--no-flood", action="store_true", help="only the 1 kHz state stream")
    args = parser.parse_args(argv if argv is not None else (sys.argv[1:] if __name__ == "__main__" else []))
    print(f"load: ODOMETRY at {RATE_HZ:g} Hz{' + 3 kHz of other telemetry' if not args.no_flood else ''}, "
          f"offboard run --rate {RATE_HZ:g}, {args.duration:g} s")
    r = asyncio.run(run_load(args.duration, flood=not args.no_flood))

    def verdict(ok: bool) -> str:
        return "ok" if ok else "MISSED"

    growth_ok = r["lag_last10_p99"] <= r["lag_first10_p99"] + 1
    print(f"  sent: {r['states']} states + {r['flood']} flood datagrams in {r['duration_s']:.1f} s; "
          f"{r['replies']} setpoints back")
    print(f"  control rate        {r['rate_hz']:8.1f} Hz      (target >= {TARGET_RATE_HZ:g})  "
          f"[{verdict(r['rate_hz'] >= TARGET_RATE_HZ)}]")
    print(f"  answered state lag  p50 {r['lag_p50']:.0f}  p99 {r['lag_p99']:.0f}  max {r['lag_max']} samples "
          f"behind the newest sent (target p99 <= {TARGET_LAG_P99})  [{verdict(r['lag_p99'] <= TARGET_LAG_P99)}]")
    print(f"  backlog growth      p99 first 10 s {r['lag_first10_p99']:.0f}, last 10 s {r['lag_last10_p99']:.0f} "
          f"(target: last <= first + 1)  [{verdict(growth_ok)}]; answers to states not yet sent: "
          f"{r['negative_lags']}")
    print(f"  service CPU         {r['cpu_percent']:8.1f} % of one core")
    print(f"  service RSS         start {r['rss_start_mib']:.1f} MiB, at 10 s {r['rss_10s_mib']:.1f}, end "
          f"{r['rss_end_mib']:.1f}, max {r['rss_max_mib']:.1f}; growth {r['rss_growth_mib']:+.2f} MiB "
          f"(target <= {TARGET_RSS_GROWTH_MIB:g})  [{verdict(r['rss_growth_mib'] <= TARGET_RSS_GROWTH_MIB)}]")
    print(f"  (service stopped by SIGTERM after the measurement: exit status {r['exit_status']} (143: SIGTERM), "
          f"vehicle left in Hold; logs in {r['log_dir']})")
    flood = " + 3 kHz other telemetry" if not args.no_flood else ""
    return [figure(f"{RATE_HZ / 1000:g} kHz state{flood}, {RATE_HZ / 1000:g} kHz control, {args.duration:g} s: "
                   "rate, backlog p99 (first / last 10 s), memory growth",
                   f"{r['rate_hz']:.0f} Hz, {r['lag_p99']:.0f} samples behind ({r['lag_first10_p99']:.0f} / "
                   f"{r['lag_last10_p99']:.0f}), {r['rss_growth_mib']:+.2f} MiB",
                   f"≥ {TARGET_RATE_HZ:g} Hz, ≤ {TARGET_LAG_P99} behind (last ≤ first + 1), "
                   f"≤ {TARGET_RSS_GROWTH_MIB:g} MiB",
                   r["rate_hz"] >= TARGET_RATE_HZ and r["lag_p99"] <= TARGET_LAG_P99 and growth_ok
                   and r["rss_growth_mib"] <= TARGET_RSS_GROWTH_MIB)]


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        main()
