"""Telemetry streams the service asks for (SET_MESSAGE_INTERVAL), and putting them back on exit.

PX4 keeps stream rates per MAVLink instance; what the service changes on its link stays changed after it exits
unless it is put back, and a MAVSDK script started next on the same port would get no position. Every interval
the service sets is recorded, and :meth:`StreamRequests.restore` sets each back to interval 0 (the autopilot's
default rate for that link).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable

from pymavlink.dialects.v20 import common as mavlink2

from offboard.service.autopilot import result_name

_ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
_SET_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
ODOMETRY_IDS = (mavlink2.MAVLINK_MSG_ID_ODOMETRY,)
LOCAL_POSITION_IDS = (mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)
EXTENDED_STATE_ID = mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
EXTENDED_STATE_INTERVAL_US = 2e5
# Streams the service does not read, turned off on its link with loop.quiet_streams.
UNUSED_STREAM_IDS = (
    mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS,
)

# send(command, *params) -> MAV_RESULT; raises on no answer after its retries.
SendCommand = Callable[..., Awaitable[int]]
# send_once(command, *params) -> a future of the MAV_RESULT (fire, then wait a bounded time).
SendOnce = Callable[..., "asyncio.Future[int]"]


def message_name(msg_id: int) -> str:
    cls = mavlink2.mavlink_map.get(msg_id)
    return cls.msgname if cls is not None else str(msg_id)


class StreamRequests:
    """The intervals the service set on this link (message id → µs; −1 = off)."""

    def __init__(self) -> None:
        self.changed: dict[int, float] = {}

    async def set(self, send: SendCommand, msg_id: int, interval_us: float) -> int:
        """SET_MESSAGE_INTERVAL and record it (recorded even when refused: a lost ACK may hide a change)."""
        self.changed[msg_id] = interval_us
        return await send(_SET_INTERVAL, float(msg_id), float(interval_us))

    async def request(self, send: SendCommand, state_source: str, rate_hz: float, quiet: bool,
                      say: Callable[[str], None], errors: tuple[type[Exception], ...]) -> None:
        """The state stream at ``rate_hz`` (ODOMETRY, or LOCAL_POSITION_NED + ATTITUDE_QUATERNION),
        EXTENDED_SYS_STATE at 5 Hz, and (``quiet``) the unused streams off. ``errors``: what ``send`` raises
        when a command goes unanswered (the extended state and quieting are best effort)."""
        interval_us = 1e6 / rate_hz
        wanted = LOCAL_POSITION_IDS if state_source == "local_position" else ODOMETRY_IDS
        for mid in wanted:
            result = await self.set(send, mid, interval_us)
            if result == _ACCEPTED:
                continue
            if state_source == "auto" and mid == ODOMETRY_IDS[0]:
                say(f"ODOMETRY stream refused ({result_name(result)}): using LOCAL_POSITION_NED + "
                    "ATTITUDE_QUATERNION")
                for alt in LOCAL_POSITION_IDS:
                    r = await self.set(send, alt, interval_us)
                    if r != _ACCEPTED:
                        say(f"stream {message_name(alt)} refused ({result_name(r)}); using what the vehicle sends")
            else:
                say(f"stream {message_name(mid)} refused ({result_name(result)}); using what the vehicle sends")
        try:
            await self.set(send, EXTENDED_STATE_ID, EXTENDED_STATE_INTERVAL_US)
        except errors:
            pass
        if not quiet:
            return
        # Streams the service does not read, off on this link only (PX4 keeps per-link streams): less to decode
        # per control step, and room on slow links.
        unused = list(UNUSED_STREAM_IDS)
        if wanted == ODOMETRY_IDS and state_source == "auto":
            unused += LOCAL_POSITION_IDS
        refused = 0
        for mid in unused:
            try:
                refused += await self.set(send, mid, -1.0) != _ACCEPTED
            except errors:
                refused += 1
        if refused:
            say(f"{refused} of {len(unused)} unused streams could not be turned off (harmless)")

    async def restore(self, send_once: SendOnce, discard: Callable[[int, asyncio.Future[int]], None],
                      timeout_s: float) -> tuple[int, int]:
        """Every changed stream back to interval 0 (the autopilot's default), one command after the other
        (ACKs are matched by command id), within ``timeout_s`` in all. Returns ``(acknowledged, changed)``."""
        ids = list(self.changed)
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        ok = 0
        for mid in ids:
            remaining = deadline - loop.time()
            if remaining <= 0.0:
                break
            ack = send_once(_SET_INTERVAL, float(mid), 0.0)
            try:
                await asyncio.wait((ack,), timeout=remaining)
            finally:
                discard(_SET_INTERVAL, ack)
            if ack.done() and not ack.cancelled() and ack.exception() is None and ack.result() == _ACCEPTED:
                ok += 1
                del self.changed[mid]
        return ok, len(ids)
