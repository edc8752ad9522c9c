"""Taking over a vehicle that is already flying, through the installed ``offboard run`` console script.

The emulator starts armed and hovering 5 m up in Position mode (as if a pilot had taken off); ``offboard run``
runs in a subprocess as a user runs it. What the vehicle received is read back from the emulator's own .tlog.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from sim_bridge import Emulator, load_sim_config
from sim_bridge.vehicle import Mode

pytestmark = pytest.mark.sitl

DATA = Path(__file__).resolve().parents[1] / "cli" / "data"
OFFBOARD = str(Path(sys.executable).parent / "offboard")
START_ALTITUDE_M = 5.0
OFFBOARD_MODE = 6 << 16


def _received(tlog: Path) -> list[mav.MAVLink_message]:
    """Everything the emulator received from the service (system 1, component 191), in order."""
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match()) is not None:
        if m.get_srcComponent() == 191:
            out.append(m)
    return out


async def _fly(tmp_path: Path, *flags: str, stop_after_s: float | None = None) -> tuple[int, str, dict]:
    """Emulator airborne (lockstep) + ``offboard run`` against it; returns (rc, output, what the vehicle did)."""
    sim = load_sim_config(DATA / "sim.yaml")
    seen = {"min_up_m": float("inf"), "modes": set(), "steps": 0}
    tlog = tmp_path / "emulator.tlog"
    async with Emulator(sim, link_url="udpin://127.0.0.1:0", clock="lockstep", tlog_path=tlog,
                        airborne_altitude_m=START_ALTITUDE_M) as emu:

        def track(v) -> None:
            seen["steps"] += 1
            seen["modes"].add(v.mode)
            up = -float(v.true_state().position_ned_m[2])
            seen["min_up_m"] = min(seen["min_up_m"], up)

        emu.on_step(track)
        _, port = emu.local_address
        proc = await asyncio.create_subprocess_exec(
            OFFBOARD, "run", "--udp-out", f"127.0.0.1:{port}", "--config", str(DATA / "service.yaml"),
            "--log-dir", str(tmp_path / "logs"), *flags,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})
        try:
            if stop_after_s is not None:
                await asyncio.sleep(stop_after_s)
                proc.send_signal(signal.SIGINT)
            out, _ = await asyncio.wait_for(proc.communicate(), 120.0)
        finally:
            if proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()
        seen["final_mode"] = emu.vehicle.mode
        seen["armed"] = emu.vehicle.armed
        seen["final_up_m"] = -float(emu.true_state().position_ned_m[2])
    return proc.returncode, out.decode(errors="replace"), seen


def test_armed_vehicle_is_left_alone_without_takeover(tmp_path: Path) -> None:
    rc, out, seen = asyncio.run(_fly(tmp_path, stop_after_s=6.0))
    assert "not taking it over without --takeover" in out, out
    assert Mode.OFFBOARD not in seen["modes"] and seen["final_mode"] is Mode.POSCTL and seen["armed"]
    received = _received(tmp_path / "emulator.tlog")
    modes = [m for m in received if m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_DO_SET_MODE]
    assert modes == [], "the service asked for a mode change on a vehicle it was not allowed to take"
    assert abs(seen["final_up_m"] - START_ALTITUDE_M) < 0.3
    assert rc != 0 or "stopped by the user" in out


def test_takeover_flies_an_airborne_vehicle_without_a_thrust_drop(tmp_path: Path) -> None:
    rc, out, seen = asyncio.run(_fly(tmp_path, "--takeover"))
    assert rc == 0, out
    assert "taking it over" in out and "flight complete" in out
    assert Mode.OFFBOARD in seen["modes"]
    received = _received(tmp_path / "emulator.tlog")
    i_mode = next(i for i, m in enumerate(received) if m.get_type() == "COMMAND_LONG"
                  and m.command == mav.MAV_CMD_DO_SET_MODE and int(m.param2) == 6)
    setpoints = [m for m in received if m.get_type() == "SET_ATTITUDE_TARGET"]
    before = [m for m in received[:i_mode] if m.get_type() == "SET_ATTITUDE_TARGET"]
    # every setpoint a flying vehicle got carries thrust near hover (never the idle 0 of a grounded vehicle)
    assert setpoints and min(m.thrust for m in setpoints) > 0.2, min(m.thrust for m in setpoints)
    assert before and before[-1].thrust > 0.2
    # the law was on the wire before the mode command: its log has ENGAGING rows (the law flying a hover)
    rows = (tmp_path / "logs" / "controller.csv").read_text().splitlines()
    assert any(",engaging," in r for r in rows)
    # no drop at the switch; the leg (+1 m up) flown from where the vehicle was
    assert seen["min_up_m"] > START_ALTITUDE_M - 0.3, seen["min_up_m"]
    assert abs(seen["final_up_m"] - (START_ALTITUDE_M + 1.0)) < 0.3, seen["final_up_m"]
