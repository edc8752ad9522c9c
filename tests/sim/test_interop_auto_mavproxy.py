"""MAVProxy's commands against ``offboard sim`` in a subprocess: first the exact messages MAVProxy 1.8 sends for
``arm throttle``, ``takeoff 5``, ``guided`` (flytoframe AMSL), ``land`` and ``long DO_SET_MODE 1 4 5``, sent with
pymavlink; then MAVProxy itself, when it is installed (skipped otherwise). What the vehicle did is read from its
telemetry (a second pymavlink link on the emulator's ground station port for the MAVProxy run)."""

from __future__ import annotations

import math
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pymavlink import mavutil

from offboard.px4.modes import split_custom_mode
from sim_bridge.px4 import Mode

from .conftest import free_udp_port
from .sim_process import offboard_sim, stop_by_pid

pytestmark = pytest.mark.interop

mav = mavutil.mavlink
EARTH_RADIUS_M = 6_378_137.0
HOME_LAT, HOME_LON = 47.397742, 8.545594  # the emulator's default home
SPEED = 2.0


class Watcher:
    """A pymavlink ground station that keeps the vehicle's latest state: mode, armed, position, landed state,
    status texts and command acks."""

    def __init__(self, port: int, source_component: int = 230) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=source_component)
        self.mode: Mode | None = None
        self.armed = False
        self.position: tuple[float, float, float] | None = None  # north, east (m from home), height (m)
        self.home_amsl_m: float | None = None
        self.landed_state = mav.MAV_LANDED_STATE_UNDEFINED
        self.landed_states: list[int] = []
        self.heights: list[float] = []
        self.modes: list[Mode] = []
        self.texts: list[str] = []
        self.acks: dict[int, int] = {}
        self.sys_status = None

    def pump(self, seconds: float = 0.05) -> None:
        deadline = time.monotonic() + seconds
        while True:
            m = self.conn.recv_match(blocking=True, timeout=max(0.0, deadline - time.monotonic()))
            if m is None:
                return
            self._take(m)

    def _take(self, m) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            main, sub = split_custom_mode(m.custom_mode)
            self.mode = next((md for md in Mode if md.value == (main, sub)), None)
            self.modes.append(self.mode)
            self.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "GLOBAL_POSITION_INT":
            north = math.radians(m.lat / 1e7 - HOME_LAT) * EARTH_RADIUS_M
            east = math.radians(m.lon / 1e7 - HOME_LON) * EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT))
            self.position = (north, east, m.relative_alt / 1e3)
            self.heights.append(m.relative_alt / 1e3)
        elif kind == "HOME_POSITION":
            self.home_amsl_m = m.altitude / 1e3
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = m.landed_state
            self.landed_states.append(m.landed_state)
        elif kind == "STATUSTEXT":
            self.texts.append(m.text)
        elif kind == "COMMAND_ACK":
            self.acks[m.command] = m.result
        elif kind == "SYS_STATUS":
            self.sys_status = m

    def until(self, predicate: Callable[[Watcher], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate(self):
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            self.pump(0.05)

    def ack(self, command: int, timeout_s: float = 10.0) -> int:
        self.acks.pop(command, None)
        self.until(lambda w: command in w.acks, timeout_s, f"the ack of command {command}")
        return self.acks[command]

    def distance_to(self, north_m: float, east_m: float) -> float:
        assert self.position is not None
        return math.hypot(self.position[0] - north_m, self.position[1] - east_m)

    def close(self) -> None:
        self.conn.close()


def _latlon(north_m: float, east_m: float) -> tuple[float, float]:
    return (HOME_LAT + math.degrees(north_m / EARTH_RADIUS_M),
            HOME_LON + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT)))))


def test_mavproxys_own_messages_arm_take_off_go_guided_and_return_as_px4_answers_them(tmp_path):
    port = free_udp_port()
    with offboard_sim(port, tmp_path / "sim.log", speed=SPEED) as sim:
        w = Watcher(port)
        try:
            w.conn.wait_heartbeat(timeout=60)
            w.until(lambda w: w.sys_status is not None and w.sys_status.onboard_control_sensors_health
                    & mav.MAV_SYS_STATUS_PREARM_CHECK and w.home_amsl_m is not None, 60.0, "a position estimate")
            assert w.sys_status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_GEOFENCE  # no "fence breach"
            send = w.conn.mav
            # arm throttle
            send.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            assert w.ack(mav.MAV_CMD_COMPONENT_ARM_DISARM) == mav.MAV_RESULT_ACCEPTED
            w.until(lambda w: w.armed, 10.0, "armed")
            # takeoff 5: p7 is AMSL on PX4, so 5 m is below the ground: the minimum takeoff altitude
            send.command_long_send(1, 1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 5)
            assert w.ack(mav.MAV_CMD_NAV_TAKEOFF) == mav.MAV_RESULT_ACCEPTED
            w.until(lambda w: w.mode is Mode.AUTO_LOITER and w.position[2] > 2.3, 60.0, "Hold after the takeoff")
            assert "Using minimum takeoff altitude: 2.50 m" in w.texts
            w.pump(2.0)
            assert w.position[2] == pytest.approx(2.5, abs=0.15)
            # set flytoframe AMSL; guided LAT LON ALT: DO_REPOSITION as COMMAND_INT, frame GLOBAL, p1 -1, p4 0
            lat, lon = _latlon(0.0, 6.0)
            send.command_int_send(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                                  mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, 0, int(lat * 1e7), int(lon * 1e7),
                                  w.home_amsl_m + 2.5)
            assert w.ack(mav.MAV_CMD_DO_REPOSITION) == mav.MAV_RESULT_ACCEPTED
            w.until(lambda w: w.distance_to(0.0, 6.0) < 0.3, 60.0, "the guided point")
            w.pump(2.0)
            guided_error_m = w.distance_to(0.0, 6.0)
            assert guided_error_m < 0.2 and w.position[2] == pytest.approx(2.5, abs=0.15)
            # land: DO_LAND_START (to component 0), which needs a mission
            send.command_long_send(1, 0, mav.MAV_CMD_DO_LAND_START, 0, 0, 0, 0, 0, 0, 0, 0)
            assert w.ack(mav.MAV_CMD_DO_LAND_START) == mav.MAV_RESULT_UNSUPPORTED
            w.pump(1.0)
            assert any("no mission" in t for t in w.texts) and w.mode is Mode.AUTO_LOITER
            # long DO_SET_MODE 1 4 5
            n_heights = len(w.heights)
            send.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 5, 0, 0, 0, 0)
            assert w.ack(mav.MAV_CMD_DO_SET_MODE) == mav.MAV_RESULT_ACCEPTED
            w.until(lambda w: Mode.AUTO_RTL in w.modes, 10.0, "Return")
            w.until(lambda w: not w.armed, 120.0, "the disarm after the return")
            assert max(w.heights[n_heights:]) == pytest.approx(6.0, abs=0.5)  # the cone at 6 m from home
            assert mav.MAV_LANDED_STATE_LANDING in w.landed_states
            assert w.distance_to(0.0, 0.0) < 0.5 and abs(w.position[2]) < 0.2
            assert "Disarmed by landing" in w.texts
        finally:
            w.close()
    assert "Disarmed by landing" in sim.status_texts()


# ---------------------------------------------------------------------------------------------- MAVProxy itself


def _mavproxy() -> str | None:
    """MAVProxy's script: $MAVPROXY, else ``mavproxy.py`` beside this interpreter or on PATH."""
    env = os.environ.get("MAVPROXY")
    if env:
        return env if Path(env).exists() else None
    beside = Path(sys.executable).with_name("mavproxy.py")
    return str(beside) if beside.exists() else shutil.which("mavproxy.py")


class MavProxy:
    """MAVProxy in interactive mode with its stdin on a pipe (``--cmd`` runs before any vehicle is connected), its
    output read by a thread."""

    def __init__(self, script: str, port: int, home_dir: Path) -> None:
        env = {**os.environ, "HOME": str(home_dir), "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen([script, f"--master=udpin:127.0.0.1:{port}", "--no-state"], cwd=home_dir,
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines: queue.Queue[tuple[float, str]] = queue.Queue()
        self.log: list[tuple[float, str]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put((time.monotonic(), line.rstrip()))

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def wait_for(self, text: str, timeout_s: float) -> tuple[float, str]:
        """Wait for a line containing ``text``; returns when it was printed (monotonic time) and the line."""
        for t, line in self.log:
            if text in line:
                return t, line
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                t, line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"MAVProxy did not print {text!r}; it printed:\n" +
                                     "\n".join(x for _, x in self.log[-40:])) from None
            self.log.append((t, line))
            if text in line:
                return t, line

    def output(self) -> str:
        while not self.lines.empty():
            self.log.append(self.lines.get())
        return "\n".join(x for _, x in self.log)

    def stop(self) -> None:
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            self.proc.stdin.close()  # EOF: MAVProxy unloads its modules and exits
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            stop_by_pid(self.proc)  # type: ignore[arg-type]


MAVPROXY = _mavproxy()


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (pip install MAVProxy, or set MAVPROXY to "
                    "its mavproxy.py): it pulls in opencv and vtk, too heavy for the dev extra")
def test_mavproxy_sees_no_fence_breach_gets_the_parameters_at_once_and_flies_a_return(tmp_path):
    mp_port, gcs_port = free_udp_port(), free_udp_port()
    w = Watcher(gcs_port, source_component=191)  # a second ground station on the emulator's GCS link
    try:
        with offboard_sim(mp_port, tmp_path / "sim.log", "--gcs-udp-out", f"127.0.0.1:{gcs_port}", speed=SPEED):
            home = tmp_path / "home"
            home.mkdir()
            assert MAVPROXY is not None
            mp = MavProxy(MAVPROXY, mp_port, home)
            try:
                detected, _ = mp.wait_for("Detected vehicle", 60.0)
                received, line = mp.wait_for(" parameters", 30.0)
                assert line.startswith("Received ")
                assert received - detected < 5.0  # the FTP NAK: MAVProxy's FTP timeout alone is about 11 s
                w.until(lambda w: w.position is not None, 30.0, "telemetry on the ground station link")
                mp.send("arm throttle")
                mp.wait_for("ARMED", 20.0)
                mp.send("takeoff 5")
                mp.wait_for("NAV_TAKEOFF: ACCEPTED", 20.0)
                w.until(lambda w: w.mode is Mode.AUTO_LOITER and w.position[2] > 2.3, 60.0, "Hold after the takeoff")
                mp.send("set flytoframe AMSL")
                lat, lon = _latlon(6.0, 0.0)
                mp.send(f"guided {lat:.7f} {lon:.7f} {w.home_amsl_m + 2.5:.2f}")
                mp.wait_for("DO_REPOSITION: ACCEPTED", 20.0)
                w.until(lambda w: w.distance_to(6.0, 0.0) < 0.3, 60.0, "the guided point")
                w.pump(2.0)
                n_heights = len(w.heights)
                mp.send("long DO_SET_MODE 1 4 5")
                mp.wait_for("DO_SET_MODE: ACCEPTED", 20.0)
                mp.wait_for("Mode RTL", 20.0)
                w.until(lambda w: not w.armed, 120.0, "the disarm after the return")
                mp.wait_for("DISARMED", 20.0)
                assert max(w.heights[n_heights:]) == pytest.approx(6.0, abs=0.5)  # climbed to the cone's 6 m
                assert w.distance_to(0.0, 0.0) < 0.5 and abs(w.position[2]) < 0.2  # came back and landed
                out = mp.output()
                assert "fence breach" not in out and "FTP: request timed out" not in out
                assert "AP: RTL: land at destination" in out
            finally:
                mp.stop()
    finally:
        w.close()
