"""The latency harness: one ODOMETRY stream, three clients, measured socket to socket.

A stimulus in this process looks like PX4 (heartbeat, command acks, mode changes) and streams ODOMETRY along the
service's reference trajectory at a fixed rate (absolute schedule). It stamps each datagram with
``time.perf_counter()`` just before ``sendto`` and each answering SET_ATTITUDE_TARGET as its datagram is received,
and matches the two by the sample's id (``time_boot_ms`` of the answer, or the id the MAVSDK client carries in
the thrust). Clients measured together (:func:`measure_together`) each get their own stimulus and stream, the
streams a fraction of a period apart, all measured over the same seconds. The clients, each in its own process:

``raw``
    ``python -m bench.clients raw``: an asyncio echo that decodes nothing: the event loop's wake-up and the
    sockets alone.
``echo``
    ``python -m bench.clients echo``: pymavlink decodes ODOMETRY, a fixed SET_ATTITUDE_TARGET goes back: the floor
    of a Python/pymavlink/asyncio stack on this machine.
``offboard``
    the ``offboard run`` console script (``--arm --rate R --end hold``), flying its law in OFFBOARD; its own
    arrival → send latency (``controller.csv``) is read back too.
``mavsdk``
    ``python -m bench.clients mavsdk``: MAVSDK 4.x ``subscribe_odometry`` → the same law → ``set_attitude``.
"""

from __future__ import annotations

import asyncio
import csv
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from bench._common import NAN21, REPO, AcceptsCommands, free_udp_port
from bench.clients import id_from_thrust

CLIENTS = ("raw", "echo", "offboard", "mavsdk")
WARMUP_S = 1.0  # answers are measured from this long after the client first answered


def _service_reference():
    from offboard.config import load_config
    from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config

    return load_config(load_service_config(DEFAULT_SERVICE_CONFIG).controller_config).reference


class Stimulus(AcceptsCommands, asyncio.DatagramProtocol):
    """A PX4-looking peer that streams ODOMETRY and times the setpoints that answer it."""

    def __init__(self, dest: tuple[str, int], rate_hz: float, id_in_thrust: bool, reference) -> None:
        self.dest = dest
        self.rate_hz = rate_hz
        self.id_in_thrust = id_in_thrust
        self.reference = reference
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
        self.k = 0
        self.offboard_k: int | None = None  # the vehicle flies the reference from this sample on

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
        """Sample ``k``: the vehicle exactly on the reference (so the law runs in its normal regime)."""
        self.k = k
        t_s = (k - self.offboard_k) / self.rate_hz if self.offboard_k is not None else 0.0
        p, v = self.reference.sample(min(max(t_s, 0.0), 60.0))[:2]
        time_usec = int(round(k * 1e6 / self.rate_hz))
        msg = mavlink2.MAVLink_odometry_message(
            time_usec, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_NED, float(p[0]), float(p[1]),
            -float(p[2]), [1.0, 0.0, 0.0, 0.0], float(v[0]), float(v[1]), -float(v[2]), 0.0, 0.0, 0.0, NAN21,
            NAN21, 0, 0, 100)
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        time_ms = int(round(time_usec * 1e-3))
        key = time_ms % 1000 if self.id_in_thrust else time_ms
        assert self.transport is not None
        t = time.perf_counter()
        self.transport.sendto(buf, self.dest)
        if self.measuring:
            self.sent[key] = t

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        t = time.perf_counter()
        self.dest = addr
        for m in self.parser.parse_buffer(data) or []:
            mid = m.get_msgId()
            if mid == mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
                self.replies += 1
                key = id_from_thrust(m.thrust) if self.id_in_thrust else m.time_boot_ms
                sent = self.sent.pop(key, None)
                if sent is not None:
                    self.latency_us.append((t - sent) * 1e6)
            elif mid == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG:
                self.on_command(m)


@dataclass
class Row:
    """One client at one rate: the socket-to-socket round trips (µs), and what else was measured."""

    client: str
    rate_hz: float
    duration_s: float
    round_trip_us: list[float] = field(default_factory=list)
    internal_us: list[float] = field(default_factory=list)  # offboard run's own arrival → send (its CSV)
    sent: int = 0
    error: str | None = None

    def stats(self, which: str = "round_trip_us") -> dict[str, float]:
        return summarize(getattr(self, which))


def summarize(values: list[float]) -> dict[str, float]:
    """n, p50, p99 and max of latencies in µs (NaN when empty)."""
    if not values:
        return {"n": 0, "p50": math.nan, "p99": math.nan, "max": math.nan}
    a = np.asarray(values)
    return {"n": int(len(a)), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


async def _drive(stims: list[Stimulus], answering: Callable[[], bool], duration_s: float,
                 setup_timeout_s: float) -> None:
    """Stream every stimulus at its rate (absolute schedule; stimulus ``i`` of ``n`` ``i/n`` of a period after the
    first) until ``duration_s`` of measurement have passed, measuring all of them over the same seconds."""
    loop = asyncio.get_running_loop()
    rate_hz = stims[0].rate_hz
    t0 = loop.time()
    k = 0
    measure_from: float | None = None
    next_hb = t0
    while True:
        now = loop.time()
        if now >= next_hb:
            for stim in stims:
                stim.heartbeat()
            next_hb += 1.0
        for i, stim in enumerate(stims):
            if i:
                await asyncio.sleep(max(0.0, t0 + (k + i / len(stims)) / rate_hz - loop.time()))
            stim.odometry(k)
        k += 1
        if measure_from is None and answering():
            measure_from = now + WARMUP_S
        if measure_from is not None and now >= measure_from and not stims[0].measuring:
            for stim in stims:
                stim.measuring = True
        if measure_from is not None and now >= measure_from + duration_s:
            for stim in stims:
                stim.measuring = False
            return
        if measure_from is None and now - t0 > setup_timeout_s:
            raise RuntimeError(f"no answer within {setup_timeout_s:g} s")
        await asyncio.sleep(max(0.0, t0 + k / rate_hz - loop.time()))


def _stop(proc: subprocess.Popen, grace_s: float) -> None:
    """End ``proc`` (SIGTERM, then SIGKILL after ``grace_s``)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5.0)


def offboard_command() -> list[str]:
    """The ``offboard`` console script next to this interpreter (what a user runs), else ``-m offboard.cli``."""
    script = Path(sys.executable).with_name("offboard")
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    found = shutil.which("offboard")
    return [found] if found else [sys.executable, "-m", "offboard.cli"]


def _client_command(client: str, port: int, duration_s: float, setup_timeout_s: float,
                    rate_hz: float) -> tuple[list[str], Path | None]:
    """The client's command line, and the log directory of ``offboard run``."""
    if client in ("echo", "raw"):
        return [sys.executable, "-m", "bench.clients", client, str(port)], None
    if client == "mavsdk":
        return [sys.executable, "-m", "bench.clients", "mavsdk", str(port), str(duration_s + setup_timeout_s)], None
    if client == "offboard":
        log_dir = Path(tempfile.mkdtemp(prefix="bench_latency_"))
        return [*offboard_command(), "run", "--udp", f"127.0.0.1:{port}", "--arm", "--rate", f"{rate_hz:g}",
                "--end", "hold", "--log-dir", str(log_dir)], log_dir
    raise ValueError(f"unknown client {client!r}")


async def measure_together(clients: tuple[str, ...], rate_hz: float, duration_s: float,
                           setup_timeout_s: float = 90.0) -> list[Row]:
    """Run ``clients`` side by side, each with its own stimulus at ``rate_hz``, the streams ``1/n`` of a period
    apart, all measured over the same ``duration_s`` (so that a slower or busier moment of the machine is every
    client's)."""
    ports = [free_udp_port() for _ in clients]
    rows = [Row(client, rate_hz, duration_s) for client in clients]
    commands = [_client_command(c, p, duration_s, setup_timeout_s, rate_hz)
                for c, p in zip(clients, ports, strict=True)]
    procs = [subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
             for cmd, _ in commands]
    loop = asyncio.get_running_loop()
    stims: list[Stimulus] = []
    transports: list[asyncio.BaseTransport] = []
    error: str | None = None
    try:
        stim_ref = _service_reference()
        for client, port in zip(clients, ports, strict=True):
            transport, stim = await loop.create_datagram_endpoint(
                lambda c=client, p=port: Stimulus(("127.0.0.1", p), rate_hz, c == "mavsdk", stim_ref),
                local_addr=("127.0.0.1", 0))
            if client != "offboard":
                stim.offboard_k = 0  # no OFFBOARD handshake: the vehicle flies the reference from the first sample
            stims.append(stim)
            transports.append(transport)
        try:
            await _drive(stims, lambda: all(s.replies > 0 and s.offboard_k is not None for s in stims), duration_s,
                         setup_timeout_s)
        except RuntimeError as exc:
            error = str(exc)
        if "offboard" in clients:
            i = clients.index("offboard")
            procs[i].send_signal(signal.SIGTERM)
            end = loop.time() + 10.0
            while procs[i].poll() is None and loop.time() < end:  # keep answering its Hold command while it exits
                stims[i].odometry(stims[i].k + 1)
                await asyncio.sleep(0.05)
        for transport in transports:
            transport.close()
    finally:
        for proc in procs:
            _stop(proc, 15.0)
    for row, stim, proc, (_, log_dir) in zip(rows, stims, procs, commands, strict=False):
        row.round_trip_us = stim.latency_us
        row.sent = len(stim.latency_us) + len(stim.sent)
        if error is not None:
            row.error = error
            if stim.replies == 0 and proc.stderr is not None:
                tail = proc.stderr.read().decode(errors="replace").strip().splitlines()[-1:]
                if tail:
                    row.error += f"; {row.client}: {tail[0]}"
        if log_dir is not None:
            csv_path = log_dir / "controller.csv"
            if csv_path.is_file():
                with csv_path.open() as f:
                    row.internal_us = [float(r["latency_us"]) for r in csv.DictReader(f)
                                       if r["phase"] == "trajectory"]
    for _, log_dir in commands:
        if log_dir is not None:
            shutil.rmtree(log_dir, ignore_errors=True)
    return rows
