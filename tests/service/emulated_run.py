"""``offboard run`` in a subprocess (the installed console script) against an in-process lockstep emulator."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from sim_bridge import Emulator, load_sim_config

CLI_DATA = Path(__file__).resolve().parents[1] / "cli" / "data"
OFFBOARD = str(Path(sys.executable).parent / "offboard")


@dataclass
class Flight:
    """What one run did: the CLI's exit status and output, and the vehicle's true history (NED, m)."""

    rc: int
    out: str
    modes: set[Any] = field(default_factory=set)
    up_m: list[float] = field(default_factory=list)
    north_m: list[float] = field(default_factory=list)
    final_mode: Any = None
    armed: bool = False
    after: Any = None

    def received(self, tlog: Path) -> list[mav.MAVLink_message]:
        """Everything the emulator received from the service (component 191), in order."""
        log = mavutil.mavlink_connection(str(tlog))
        msgs = []
        while (m := log.recv_match()) is not None:
            if m.get_srcComponent() == 191:
                msgs.append(m)
        return msgs


async def fly(tmp_path: Path, *flags: str, config: Path = CLI_DATA / "service.yaml",
              airborne_altitude_m: float | None = None, stop_after_s: float | None = None, stop_on: str | None = None,
              stop_delay_s: float = 0.0,
              timeout_s: float = 120.0, after: Callable[[Emulator], Awaitable[Any]] | None = None) -> Flight:
    """The emulator (``tests/cli/data/sim.yaml``, lockstep, its .tlog in ``tmp_path/emulator.tlog``) and
    ``offboard run --udp-out ... --config CONFIG --log-dir tmp_path/logs FLAGS``; SIGINT after ``stop_after_s``
    or ``stop_delay_s`` after a line of its output contains ``stop_on``; ``after(emulator)`` is awaited once the
    CLI has exited, with the emulator still running."""
    sim = load_sim_config(CLI_DATA / "sim.yaml")
    flight = Flight(rc=-1, out="")
    async with Emulator(sim, link_url="udpin://127.0.0.1:0", clock="lockstep", tlog_path=tmp_path / "emulator.tlog",
                        airborne_altitude_m=airborne_altitude_m) as emu:

        def track(v: Any) -> None:
            flight.modes.add(v.mode)
            p = v.true_state().position_ned_m
            flight.up_m.append(-float(p[2]))
            flight.north_m.append(float(p[0]))

        emu.on_step(track)
        _, port = emu.local_address
        proc = await asyncio.create_subprocess_exec(
            OFFBOARD, "run", "--udp-out", f"127.0.0.1:{port}", "--config", str(config),
            "--log-dir", str(tmp_path / "logs"), *flags,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})
        lines: list[bytes] = []

        def interrupt() -> None:
            if proc.returncode is None:
                proc.send_signal(signal.SIGINT)

        async def read() -> None:
            assert proc.stdout is not None
            while line := await proc.stdout.readline():
                lines.append(line)
                if stop_on is not None and stop_on.encode() in line:
                    asyncio.get_running_loop().call_later(stop_delay_s, interrupt)

        reader = asyncio.get_running_loop().create_task(read())
        try:
            if stop_after_s is not None:
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(asyncio.shield(proc.wait()), stop_after_s)
                if proc.returncode is None:
                    proc.send_signal(signal.SIGINT)
            await asyncio.wait_for(asyncio.gather(reader, proc.wait()), timeout_s)
        finally:
            reader.cancel()
            if proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()
        out = b"".join(lines)
        flight.rc = int(proc.returncode if proc.returncode is not None else -1)
        flight.out = out.decode(errors="replace")
        if after is not None:
            flight.after = await after(emu)
        flight.final_mode = emu.vehicle.mode
        flight.armed = bool(emu.vehicle.armed)
    return flight
