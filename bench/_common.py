"""What the loopback benches share: the repository root, PX4's OFFBOARD custom mode, a free UDP port."""

from __future__ import annotations

import math
import socket
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
NAN21 = [math.nan] * 21  # ODOMETRY's unknown covariance
OFFBOARD_MODE = 6 << 16  # PX4 custom mode: main mode OFFBOARD (6) << 16


def free_udp_port() -> int:
    """A loopback UDP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
