"""On exit the service puts back every telemetry stream it changed: a ground station or MAVSDK script that comes
next on the same link gets position again (PX4 keeps stream rates per link, and the service turns off the
streams it does not read)."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from tests.service.emulated_run import fly

pytestmark = pytest.mark.sitl

_COUNTED = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE")


async def _listen_as_a_ground_station(emu, listen_s: float = 3.0) -> dict[str, int]:
    """A mavutil client on the emulator's port after the service left: what it receives in ``listen_s``."""
    _, port = emu.local_address

    def listen() -> dict[str, int]:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        counts = dict.fromkeys(_COUNTED, 0)
        try:
            loop_deadline = time.monotonic() + listen_s
            next_hb = 0.0
            while (now := time.monotonic()) < loop_deadline:
                if now >= next_hb:  # the emulator answers whoever talks to it: say hello like a GCS
                    conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    next_hb = now + 0.5
                m = conn.recv_match(blocking=True, timeout=0.1)
                if m is not None and m.get_type() in counts:
                    counts[m.get_type()] += 1
        finally:
            conn.close()
        return counts

    return await asyncio.to_thread(listen)


@pytest.mark.parametrize("how", ["flight complete", "ctrl-c"])
def test_position_telemetry_is_back_after_the_service_exits(tmp_path: Path, how: str) -> None:
    flags = ["--arm"]
    f = asyncio.run(fly(tmp_path, *flags, stop_on="trajectory started" if how == "ctrl-c" else None,
                        after=_listen_as_a_ground_station))
    assert ("stopped by the user" in f.out) == (how == "ctrl-c"), f.out
    assert "telemetry streams restored to the vehicle's defaults" in f.out, f.out
    assert all(n > 0 for n in f.after.values()), f.after
