"""Helpers of the command-line tests: the installed ``offboard`` console script in subprocesses, short flights
against ``offboard sim --lockstep`` over loopback UDP, and what the vehicle's .tlog says it did.

Every process started here is ended by its pid in a ``finally``; every wait is bounded.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml

OFFBOARD = Path(sys.executable).with_name("offboard")
DATA = Path(__file__).resolve().parent / "data"
REPO = DATA.parents[2]
SERVICE_YAML = DATA / "service.yaml"
SCENARIO_YAML = DATA / "scenario.yaml"
SIM_YAML = DATA / "sim.yaml"
FLIGHT_TIMEOUT_S = 150.0  # one short flight, start-up included (a first run also compiles the kernels)
QUICK_TIMEOUT_S = 60.0    # a command that fails on its input, or prints help
PX4_HOLD = (4, 3)         # AUTO.LOITER (main, sub)
PX4_LAND = (4, 6)         # AUTO.LAND
PX4_OFFBOARD_MAIN = 6
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_LANDED_STATE_ON_GROUND = 1


def free_udp_port() -> int:
    """A loopback UDP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def offboard(*args: object, timeout_s: float = QUICK_TIMEOUT_S, cwd: Path | None = None,
             stdin: int | None = subprocess.DEVNULL) -> subprocess.CompletedProcess[str]:
    """Run the installed console script ``offboard ARGS`` to completion (text output captured)."""
    return subprocess.run([str(OFFBOARD), *map(str, args)], capture_output=True, text=True, timeout=timeout_s,
                          cwd=cwd, stdin=stdin)


def one_line_error(proc: subprocess.CompletedProcess[str]) -> str:
    """The single stderr line of a command that failed on its input (exit status 2, no traceback)."""
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in err and err.count("\n") == 0, err
    return err


class Process:
    """A console-script process started with Popen, its output in files, ended by pid (``stop``)."""

    def __init__(self, args: Sequence[object], log_dir: Path, name: str) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self.out_path, self.err_path = log_dir / f"{name}.out", log_dir / f"{name}.err"
        self._out, self._err = open(self.out_path, "w"), open(self.err_path, "w")
        self.proc = subprocess.Popen([str(OFFBOARD), *map(str, args)], stdout=self._out, stderr=self._err,
                                     stdin=subprocess.DEVNULL, text=True)

    def wait_for_output(self, text: str, timeout_s: float) -> bool:
        """Wait (bounded) until ``text`` is in the stdout, or the process ends."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.out_path.read_text():
                return True
            if self.proc.poll() is not None:
                return text in self.out_path.read_text()
            time.sleep(0.1)
        return False

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 20.0) -> int:
        """Send ``sig`` to the process (by pid) and wait; kill it if it does not end in time."""
        if self.proc.poll() is None:
            os.kill(self.proc.pid, sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout_s)
        self._out.close()
        self._err.close()
        return int(self.proc.returncode)

    @property
    def stdout(self) -> str:
        return self.out_path.read_text()

    @property
    def stderr(self) -> str:
        return self.err_path.read_text()


@dataclass
class Flight:
    """What one ``offboard run`` against ``offboard sim --lockstep`` left behind."""

    run: subprocess.CompletedProcess[str]
    sim_stdout: str
    sim_rc: int
    log_dir: Path
    sim_tlog: Path

    @property
    def output(self) -> str:
        return self.run.stdout + self.run.stderr


def fly(tmp_path: Path, run_args: Sequence[object], *, sim_args: Sequence[object] = (),
        sim_config: Path = SIM_YAML, link: str = "udp", config: Path | None = SERVICE_YAML,
        timeout_s: float = FLIGHT_TIMEOUT_S) -> Flight:
    """Fly ``offboard run RUN_ARGS`` against ``offboard sim --lockstep`` over loopback.

    ``link``: ``"udp"`` (the service listens, ``--udp``; the emulator sends to it, PX4 SITL's way) or
    ``"udp-out"`` (the emulator listens, ``--udp-in`` alone; the service sends, ``--udp-out``), or ``"none"``
    (the caller's ``run_args`` name the link; the emulator listens on ``tmp_path/sim_port``).
    """
    run_port, sim_port = free_udp_port(), free_udp_port()
    (tmp_path / "sim_port").write_text(str(sim_port))
    log_dir, tlog = tmp_path / "logs", tmp_path / "emulator.tlog"
    sim_cmd: list[object] = ["sim", "--lockstep", "--vehicle", sim_config, "--tlog", tlog, *sim_args]
    if link == "udp":
        sim_cmd += ["--udp-out", f"127.0.0.1:{run_port}", "--udp-in", f"127.0.0.1:{sim_port}"]
        link_args: list[object] = ["--udp", f"127.0.0.1:{run_port}"]
    else:
        sim_cmd += ["--udp-in", f"127.0.0.1:{sim_port}"]
        link_args = ["--udp-out", f"127.0.0.1:{sim_port}"] if link == "udp-out" else []
    config_args: list[object] = ["--config", config] if config is not None else []
    sim = Process(sim_cmd, tmp_path, "sim")
    try:
        assert sim.wait_for_output("Ctrl-C stops", FLIGHT_TIMEOUT_S), sim.stderr
        run = offboard("run", *link_args, *config_args, "--log-dir", log_dir, *run_args, timeout_s=timeout_s)
    finally:
        sim_rc = sim.stop()
    return Flight(run, sim.stdout, sim_rc, log_dir, tlog)


def service_config(tmp_path: Path, name: str = "service.yaml", **sections: dict[str, Any]) -> Path:
    """``data/service.yaml`` with ``sections`` merged in (``mission={"hold_s": 1}``), written into
    ``tmp_path`` with its file references made absolute."""
    data = yaml.safe_load(SERVICE_YAML.read_text())
    data["controller_config"] = str(SCENARIO_YAML)
    _merge(data, sections)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def scenario_config(tmp_path: Path, name: str = "scenario.yaml", **sections: dict[str, Any]) -> Path:
    """``data/scenario.yaml`` with ``sections`` merged in, written into ``tmp_path`` (weights made absolute)."""
    data = yaml.safe_load(SCENARIO_YAML.read_text())
    weights = data["controller"]["input_weights"]
    for key in ("v1_csv", "v2_csv"):
        weights[key] = str((DATA / weights[key]).resolve())
    _merge(data, sections)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def sim_config(tmp_path: Path, name: str = "sim.yaml", base: Path = SIM_YAML, **sections: dict[str, Any]) -> Path:
    """An emulator YAML: ``base`` with ``sections`` merged in, written into ``tmp_path``."""
    data = yaml.safe_load(base.read_text()) or {}
    _merge(data, sections)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _merge(into: dict[str, Any], changes: dict[str, Any]) -> None:
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


@dataclass
class VehicleLog:
    """What a vehicle's messages in a .tlog say: heartbeats (armed, PX4 mode), landed state, positions."""

    armed: list[bool] = field(default_factory=list)
    modes: list[tuple[int, int]] = field(default_factory=list)  # (main, sub) of each heartbeat
    landed_states: list[int] = field(default_factory=list)
    positions_ned_m: list[tuple[float, float, float]] = field(default_factory=list)
    received: dict[str, int] = field(default_factory=dict)  # message types the vehicle received, counted
    signed_received: int = 0

    @property
    def ever_armed(self) -> bool:
        return any(self.armed)


def vehicle_log(tlog: Path, system_id: int = 1, component_id: int = 1) -> VehicleLog:
    """Read an emulator's .tlog: what the vehicle (``system_id``/``component_id``) sent, and what it received
    from others (the service is component 191 of system 1)."""
    from pymavlink import mavutil

    out = VehicleLog()
    conn = mavutil.mavlink_connection(str(tlog), dialect="common")
    try:
        while True:
            m = conn.recv_match()
            if m is None:
                break
            kind = m.get_type()
            if kind == "BAD_DATA":
                continue
            if (m.get_srcSystem(), m.get_srcComponent()) != (system_id, component_id):
                out.received[kind] = out.received.get(kind, 0) + 1
                out.signed_received += bool(m._header.incompat_flags & 1)
            elif kind == "HEARTBEAT" and m.autopilot != 8:
                out.armed.append(bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED))
                out.modes.append(((m.custom_mode >> 16) & 0xFF, (m.custom_mode >> 24) & 0xFF))
            elif kind == "EXTENDED_SYS_STATE":
                out.landed_states.append(int(m.landed_state))
            elif kind == "ODOMETRY":
                out.positions_ned_m.append((float(m.x), float(m.y), float(m.z)))
    finally:
        conn.close()
    return out


def csv_rows(path: Path) -> list[dict[str, str]]:
    import csv

    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def key_file(path: Path, data: bytes = bytes(range(1, 33)), mode: int = 0o600) -> Path:
    """A signing key file with ``data`` and permission ``mode``."""
    path.write_bytes(data)
    os.chmod(path, mode)
    return path


# --------------------------------------------------------------------------------- stream <-> UDP relay


def split_frames(buf: bytearray) -> list[bytes]:
    """Remove the complete MAVLink frames at the start of ``buf`` and return them (garbage dropped)."""
    frames = []
    while buf:
        if buf[0] not in (0xFD, 0xFE):
            del buf[0]
            continue
        if len(buf) < 3:
            break
        size = (12 + buf[1] + (13 if buf[2] & 1 else 0)) if buf[0] == 0xFD else 8 + buf[1]
        if len(buf) < size:
            break
        frames.append(bytes(buf[:size]))
        del buf[:size]
    return frames


class StreamRelay(threading.Thread):
    """Carries MAVLink between a byte stream (a TCP client, or a pty's master side) and the emulator's UDP
    port: stream bytes are cut into frames and sent one datagram each; datagrams are written to the stream."""

    def __init__(self, sim_port: int, *, tcp_listener: socket.socket | None = None, fd: int | None = None) -> None:
        super().__init__(daemon=True)
        self.sim_addr = ("127.0.0.1", sim_port)
        self.listener, self.fd = tcp_listener, fd
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.stop_event = threading.Event()
        self.frames_to_vehicle = 0
        self.connections = 0

    def run(self) -> None:
        conn: socket.socket | None = None
        buf = bytearray()
        try:
            while not self.stop_event.is_set():
                watched: list[Any] = [self.udp]
                if self.fd is not None:
                    watched.append(self.fd)
                elif conn is None:
                    watched.append(self.listener)
                else:
                    watched.append(conn)
                ready, _, _ = select.select(watched, [], [], 0.1)
                for r in ready:
                    if r is self.listener:
                        conn, _ = self.listener.accept()
                        self.connections += 1
                    elif r is self.udp:
                        data = self.udp.recv(65536)
                        if self.fd is not None:
                            os.write(self.fd, data)
                        elif conn is not None:
                            conn.sendall(data)
                    else:
                        data = os.read(self.fd, 65536) if r == self.fd else conn.recv(65536)  # type: ignore[union-attr]
                        if not data:
                            conn.close()  # type: ignore[union-attr]
                            conn = None
                            continue
                        buf.extend(data)
                        for frame in split_frames(buf):
                            self.udp.sendto(frame, self.sim_addr)
                            self.frames_to_vehicle += 1
        except OSError:
            pass  # the stream went away (the test is ending)
        finally:
            if conn is not None:
                conn.close()
            self.udp.close()

    def close(self) -> None:
        self.stop_event.set()
        self.join(5.0)


@pytest.fixture(scope="session")
def compiled_kernels(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Compile (or load) the law's and the plants' kernels once, before the first flight: two processes
    compiling at once on a small machine would make the first flight's handshake time out."""
    tmp = tmp_path_factory.mktemp("warm")
    script = ("from offboard.config import load_config; from offboard.service.runner import controller_factory;"
              f"controller_factory(load_config({str(SCENARIO_YAML)!r}))")
    subprocess.run([sys.executable, "-c", script], check=True, timeout=600, capture_output=True)
    for cfg in (SIM_YAML, REPO / "configs" / "vehicles" / "paper.yaml"):
        proc = offboard("sim", "--lockstep", "--vehicle", cfg, "--udp-in", "127.0.0.1:0", "--duration", "0.05",
                        "--tlog", tmp / "warm.tlog", timeout_s=600)
        assert proc.returncode == 0, proc.stderr
    yield
