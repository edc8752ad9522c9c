"""Telemetry scheduling: which stream is due when (PX4's per-link stream rates and SET_MESSAGE_INTERVAL).

:class:`Streams` knows the intervals and the next due times; what a message contains comes from the
``build(name)`` function its owner passes in (None: nothing valid to say yet).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

Message = mav.MAVLink_message

STREAM_IDS: dict[str, int] = {name: getattr(mav, f"MAVLINK_MSG_ID_{name}") for name in (
    "HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
    "ODOMETRY", "HIGHRES_IMU", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "HOME_POSITION", "BATTERY_STATUS",
    "ATTITUDE_TARGET")}
STREAM_NAMES = {v: k for k, v in STREAM_IDS.items()}


@dataclass
class Stream:
    """One stream's schedule (s of simulated time; interval 0 = off)."""

    default_interval_s: float
    interval_s: float
    next_due_s: float


def interval_of(rate_hz: float) -> float:
    """Stream rate (Hz) → interval (s); 0 (off) for a rate of 0."""
    return 1.0 / rate_hz if rate_hz > 0.0 else 0.0


class Streams:
    """The link's streams: rates from ``rates_hz`` (name → Hz), changed by SET_MESSAGE_INTERVAL."""

    def __init__(self, rates_hz: dict[str, float], build: Callable[[str], Message | None],
                 version: Callable[[str], int | None] | None = None) -> None:
        self.streams = {name: Stream(interval_of(hz), interval_of(hz), 0.0) for name, hz in rates_hz.items()}
        self._build = build
        # A due stream is sent only if it has something new (PX4's streams send on a topic update): ``version``
        # (e.g. the estimator's sample count for a state stream, None for a stream always worth sending) must
        # have moved since this link last sent it. Forced messages are built regardless.
        self._version = version if version is not None else _no_version
        self._sent_version: dict[str, int] = {}
        # poll(): the earliest time a stream not in the last ``force`` is due (-inf: recompute)
        self._poll_force: tuple[str, ...] = ()
        self._next_due_s = -math.inf

    def __iter__(self) -> Iterator[str]:
        """The stream names, in publishing order."""
        return iter(self.streams)

    def set_interval(self, name: str, interval_us: float, now_s: float) -> None:
        """PX4's SET_MESSAGE_INTERVAL: < 0 off, 0 the link's default, > 0 that interval (µs)."""
        s = self.streams.setdefault(name, Stream(0.0, 0.0, now_s))
        if interval_us < -1e-5:
            s.interval_s = 0.0
        elif interval_us > 1e-5:
            s.interval_s = interval_us * 1e-6
        else:
            s.interval_s = s.default_interval_s
        s.next_due_s = now_s
        self._next_due_s = -math.inf  # poll() walks every stream again

    def interval_us(self, name: str) -> int:
        """GET_MESSAGE_INTERVAL's answer: the interval in µs, -1 when off."""
        s = self.streams.get(name)
        return -1 if s is None or s.interval_s <= 0.0 else round(float(s.interval_s * 1e6))

    def poll(self, now: float, force: tuple[str, ...] = ()) -> list[Message]:
        """Every stream due at ``now`` (and the ``force``d ones, e.g. ODOMETRY), in a fixed order."""
        out: list[Message] = []
        if force == self._poll_force and now < self._next_due_s - 1e-9:
            # Nothing but the forced messages (lockstep's per-step ODOMETRY): no walk over every stream.
            for name in force:
                s = self.streams.get(name)
                if s is not None and s.interval_s > 0.0 and now >= s.next_due_s - 1e-9:
                    s.next_due_s += s.interval_s
                    if s.next_due_s <= now:
                        s.next_due_s = now + s.interval_s
                msg = self._build(name)
                if msg is not None:
                    out.append(msg)
            return out
        next_due_s = math.inf  # the earliest time a stream not forced is due again (after this poll)
        for name, s in self.streams.items():
            on = s.interval_s > 0.0
            due = on and now >= s.next_due_s - 1e-9
            forced = name in force
            if due or forced:
                version = self._version(name) if due else None
                if (due and (version is None or self._sent_version.get(name) != version)) or forced:
                    if version is not None:
                        self._sent_version[name] = version
                    msg = self._build(name)
                    if msg is not None:
                        out.append(msg)
                    if due:  # a due stream with nothing new stays due: it goes out with the next news
                        s.next_due_s += s.interval_s
                        if s.next_due_s <= now:
                            s.next_due_s = now + s.interval_s
            if on and not forced and s.next_due_s < next_due_s:
                next_due_s = s.next_due_s
        for name in force:
            if name not in self.streams:
                msg = self._build(name)
                if msg is not None:
                    out.append(msg)
        self._poll_force = force
        self._next_due_s = next_due_s
        return out


def _no_version(name: str) -> int | None:
    return None
