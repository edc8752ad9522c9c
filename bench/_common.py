"""What the benches share: the repository root, the machine's description, one figure's record, PX4's OFFBOARD
custom mode, a free UDP port."""

from __future__ import annotations

import contextlib
import math
import os
import platform
import socket
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

REPO = Path(__file__).resolve().parents[1]
NAN21 = [math.nan] * 21  # ODOMETRY's unknown covariance
OFFBOARD_MODE = 6 << 16  # PX4 custom mode: main mode OFFBOARD (6) << 16


def machine() -> dict[str, object]:
    """What the figures were measured on: CPU model, cores, Python, the 1-minute load average now."""
    model = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {"cores": os.cpu_count(), "cpu": model, "python": platform.python_version(),
            "load_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan}


def figure(name: str, measured: str, target: str, met: bool | None) -> dict[str, object]:
    """One row of the README's benchmark table: what was measured, the figure, its target, whether it is met
    (``None``: no target). Each bench's ``main()`` returns a list of them; ``python -m bench`` collects them."""
    return {"figure": name, "measured": measured, "target": target, "met": met}


def free_udp_port() -> int:
    """A loopback UDP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class AcceptsCommands:
    """A bench's PX4-looking peer answering the service's commands: ARM_DISARM and DO_SET_MODE are obeyed and
    acknowledged, everything else acknowledged; ``offboard_k`` is the sample index after which OFFBOARD came.
    Needs ``armed``, ``mode``, ``offboard_k``, ``k`` and the methods ``_send(msg)`` and ``heartbeat()``."""

    armed: bool
    mode: int
    offboard_k: int | None
    k: int

    def _send(self, msg: Any) -> None: ...

    def heartbeat(self) -> None: ...

    def on_command(self, m: Any) -> None:
        if m.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = m.param1 == 1.0
        elif m.command == mavlink2.MAV_CMD_DO_SET_MODE:
            self.mode = (int(m.param2) << 16) | (int(m.param3) << 24)
            if self.mode == OFFBOARD_MODE and self.offboard_k is None:
                self.offboard_k = self.k + 1
        self._send(mavlink2.MAVLink_command_ack_message(m.command, mavlink2.MAV_RESULT_ACCEPTED, 0, 0,
                                                        m.get_srcSystem(), m.get_srcComponent()))
        self.heartbeat()
