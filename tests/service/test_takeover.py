"""Taking over a vehicle that is already flying, through the installed ``offboard run`` console script.

The emulator starts armed and hovering 5 m up in Position mode (as if a pilot had taken off); ``offboard run``
runs in a subprocess as a user runs it. What the vehicle received is read back from the emulator's own .tlog.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge.vehicle import Mode
from tests.service.emulated_run import fly

pytestmark = pytest.mark.sitl

START_ALTITUDE_M = 5.0


def test_armed_vehicle_is_left_alone_without_takeover(tmp_path: Path) -> None:
    # once it says it is waiting, give it 3 s to misbehave, then Ctrl-C
    f = asyncio.run(fly(tmp_path, airborne_altitude_m=START_ALTITUDE_M, stop_on="not taking it over",
                        stop_delay_s=3.0))
    assert "not taking it over without --takeover" in f.out, f.out
    assert Mode.OFFBOARD not in f.modes and f.final_mode is Mode.POSCTL and f.armed
    received = f.received(tmp_path / "emulator.tlog")
    modes = [m for m in received if m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_DO_SET_MODE]
    assert modes == [], "the service asked for a mode change on a vehicle it was not allowed to take"
    assert abs(f.up_m[-1] - START_ALTITUDE_M) < 0.3


def test_takeover_flies_an_airborne_vehicle_without_a_thrust_drop(tmp_path: Path) -> None:
    f = asyncio.run(fly(tmp_path, "--takeover", airborne_altitude_m=START_ALTITUDE_M))
    assert f.rc == 0, f.out
    assert "taking it over" in f.out and "flight complete" in f.out
    assert Mode.OFFBOARD in f.modes
    received = f.received(tmp_path / "emulator.tlog")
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
    assert min(f.up_m) > START_ALTITUDE_M - 0.3, min(f.up_m)
    assert abs(f.up_m[-1] - (START_ALTITUDE_M + 1.0)) < 0.3, f.up_m[-1]


def test_config_keys_takeover_and_end_tolerance_reach_the_flight(tmp_path: Path) -> None:
    """``mission.takeover: true`` in the file takes the airborne vehicle over without the flag;
    ``mission.end_tolerance_m: 0.001`` makes the same flight a failure (exit 1) naming the key."""
    import yaml

    from tests.service.emulated_run import CLI_DATA

    cfg = yaml.safe_load((CLI_DATA / "service.yaml").read_text())
    cfg["controller_config"] = str(CLI_DATA / "scenario.yaml")
    cfg["mission"].update(takeover=True, end_tolerance_m=0.001)
    path = tmp_path / "service.yaml"
    path.write_text(yaml.safe_dump(cfg))
    f = asyncio.run(fly(tmp_path, config=path, airborne_altitude_m=START_ALTITUDE_M))
    assert "taking it over" in f.out and Mode.OFFBOARD in f.modes, f.out
    assert f.rc == 1 and "from the end point (mission.end_tolerance_m = 0.001)" in f.out, f.out
    assert f.up_m[-1] > START_ALTITUDE_M + 0.5, f.out  # it flew the leg (+1 m up) before being judged
