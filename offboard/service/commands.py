"""COMMAND_LONG with acknowledgement: retries with an incremented confirmation, IN_PROGRESS honoured."""

from __future__ import annotations

import asyncio
import math

from pymavlink.dialects.v20 import common as mavlink2

from offboard.link import Link
from offboard.service.autopilot import command_name


class CommandTimeoutError(TimeoutError):
    """No COMMAND_ACK after every retry."""


async def wait_future(fut: asyncio.Future, timeout_s: float | None):  # type: ignore[type-arg]
    """Await ``fut`` with a timeout (``asyncio.TimeoutError``), without ``wait_for``'s habit (Python < 3.12) of
    swallowing a cancellation that races with the result: a cancelled caller always sees CancelledError."""
    if timeout_s is None:
        return await fut
    loop = asyncio.get_running_loop()

    def expire() -> None:
        if not fut.done():
            fut.set_exception(asyncio.TimeoutError())

    handle = loop.call_later(timeout_s, expire)
    try:
        return await fut
    finally:
        handle.cancel()


class CommandClient:
    """Sends commands to one target and matches their COMMAND_ACK (one outstanding command per id)."""

    def __init__(self, link: Link, target_system: int, target_component: int) -> None:
        self.link = link
        self.target_system = target_system
        self.target_component = target_component
        self._pending: dict[int, asyncio.Future[int]] = {}
        self.acks = 0
        self.unexpected_acks = 0

    def on_ack(self, msg: mavlink2.MAVLink_command_ack_message) -> None:
        """Feed a COMMAND_ACK from the target."""
        fut = self._pending.get(msg.command)
        if fut is None or fut.done():
            self.unexpected_acks += 1
            return
        self.acks += 1
        if msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
            return
        fut.set_result(int(msg.result))

    def send_once(self, command: int, *params: float, confirmation: int = 0) -> asyncio.Future[int]:
        """Send COMMAND_LONG ``command`` once (up to 7 params, each finite or NaN: MAVLink's "not given, use the
        default", as MAVSDK sends NAV_TAKEOFF; unused are 0); the future gets its MAV_RESULT when the ACK comes.
        Call :meth:`discard` with it when no longer waiting."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if any(math.isinf(x) for x in p):
            raise ValueError(f"{command_name(command)}: parameters must be finite or NaN")
        fut: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        self._pending[command] = fut
        self.link.send(mavlink2.MAVLink_command_long_message(
            self.target_system, self.target_component, command, min(confirmation, 255), *p))
        return fut

    def discard(self, command: int, fut: asyncio.Future[int]) -> None:
        """Stop matching ACKs of ``command`` to ``fut`` (a later ACK counts as unexpected)."""
        if self._pending.get(command) is fut:
            del self._pending[command]

    async def send(self, command: int, *params: float, timeout_s: float = 1.5, retries: int = 3) -> int:
        """Send COMMAND_LONG ``command`` with up to 7 params (NaN-free: unused are 0); return its MAV_RESULT.

        Raises :class:`CommandTimeoutError` after ``retries`` unanswered attempts.
        """
        for attempt in range(retries):
            fut = self.send_once(command, *params, confirmation=attempt)
            try:
                return await wait_future(fut, timeout_s)
            except asyncio.TimeoutError:
                continue
            finally:
                self.discard(command, fut)
        raise CommandTimeoutError(f"{command_name(command)}: no COMMAND_ACK from {self.target_system}/"
                             f"{self.target_component} after {retries} tries of {timeout_s:g} s")
