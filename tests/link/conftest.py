"""Helpers for the link tests: run a coroutine with a generous timeout, wait for a condition by events."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

TIMEOUT_S = 20.0


def run(coro: Coroutine[Any, Any, Any]) -> Any:
    """Run ``coro`` in a fresh loop, failing the test after TIMEOUT_S."""
    return asyncio.run(asyncio.wait_for(coro, TIMEOUT_S))


async def until(cond: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    """Yield to the loop until ``cond()`` holds (bounded); return its final value."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not cond() and loop.time() < deadline:
        await asyncio.sleep(0.005)
    return cond()


def heartbeat(custom_mode: int = 0) -> mavlink2.MAVLink_heartbeat_message:
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, custom_mode,
        mavlink2.MAV_STATE_ACTIVE, 3)


def frame(msg: mavlink2.MAVLink_message, system_id: int = 7, component_id: int = 8, seq: int = 0) -> bytes:
    """Encode ``msg`` as a standalone MAVLink 2 frame."""
    mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.seq = seq
    return bytes(msg.pack(mav))


@pytest.fixture
def received() -> list[mavlink2.MAVLink_message]:
    return []
