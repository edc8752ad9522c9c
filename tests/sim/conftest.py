"""Helpers for the emulator's tests."""

from __future__ import annotations

import socket
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge.config import SimConfig, load_sim_config
from sim_bridge.vehicle import Vehicle

GCS_SYSID, GCS_COMPID = 255, 190


def free_udp_port() -> int:
    """A currently free loopback UDP port (for clients that must listen first, like MAVSDK's udpin)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def from_gcs(msg: mav.MAVLink_message) -> mav.MAVLink_message:
    """Give a locally built message the header a decoded one from a ground station would have."""
    msg._header = mav.MAVLink_header(msg.id, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
    return msg


def command(v: Vehicle, cmd: int, *params: float, target: int = 1) -> list[mav.MAVLink_message]:
    p = [*params, *([0.0] * (7 - len(params)))]
    return v.handle(from_gcs(mav.MAVLink_command_long_message(target, 1, cmd, 0, *p)))


def ack_of(replies: list[mav.MAVLink_message], cmd: int) -> int:
    acks = [m for m in replies if m.get_type() == "COMMAND_ACK" and m.command == cmd]
    assert len(acks) == 1, [m.get_type() for m in replies]
    return acks[0].result


def texts(replies: list[mav.MAVLink_message]) -> list[str]:
    return [m.text for m in replies if m.get_type() == "STATUSTEXT"]


def attitude_sp(v: Vehicle, thrust: float, q=(1.0, 0.0, 0.0, 0.0), type_mask: int = 7,
                rates=(0.0, 0.0, 0.0)) -> list[mav.MAVLink_message]:
    return v.handle(from_gcs(mav.MAVLink_set_attitude_target_message(0, 1, 1, type_mask, list(q), *rates, thrust)))


def sim_config(**overrides: Any) -> SimConfig:
    return load_sim_config(None, overrides)


def run(v: Vehicle, seconds: float, each_step=None) -> None:
    for _ in range(round(seconds / v.dt_s)):
        if each_step is not None:
            each_step()
        v.step()


@pytest.fixture
def vehicle() -> Vehicle:
    """A rigid-body vehicle whose estimator has initialized (1.2 s after boot)."""
    v = Vehicle(sim_config())
    run(v, 1.2)
    v.poll()
    return v


@pytest.fixture
def flying(vehicle: Vehicle) -> Vehicle:
    """Armed, climbed in offboard at thrust 0.7 for 1 s, then in Hold, settled 8 s."""
    v = vehicle
    assert ack_of(command(v, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1), mav.MAV_CMD_COMPONENT_ARM_DISARM) == 0
    attitude_sp(v, 0.7)
    assert ack_of(command(v, mav.MAV_CMD_DO_SET_MODE, 1, 6, 0), mav.MAV_CMD_DO_SET_MODE) == 0
    run(v, 1.0, lambda: attitude_sp(v, 0.7))
    assert ack_of(command(v, mav.MAV_CMD_DO_SET_MODE, 1, 4, 3), mav.MAV_CMD_DO_SET_MODE) == 0
    run(v, 8.0)
    v.poll()
    return v


def async_test(fn):
    """Run an ``async def`` test in a fresh event loop, bounded by 120 s (no pytest-asyncio in the tree)."""
    import asyncio
    import functools

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        return asyncio.run(asyncio.wait_for(fn(*args, **kwargs), 120.0))

    return wrapper
