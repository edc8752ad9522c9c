"""Telemetry log writer in the ``.tlog`` format read by pymavlink (mavlogdump, ``mavutil.mavlink_connection``)
and ground stations: for each message, an 8-byte big-endian Unix timestamp in microseconds, then the raw
frame.
"""

from __future__ import annotations

import asyncio
import logging
import struct
import time
from pathlib import Path

_log = logging.getLogger("offboard.link")
_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Write frames to a .tlog file, flushed to the OS at least every ``flush_period_s``.

    One file per run: an existing file at ``path`` is replaced when the writer opens (a log that mixed runs
    would show one flight's frames after another's, with time going backwards). ``append=True`` keeps and
    extends it instead.

    Writes go to an in-process buffer (no system call per frame); a loop timer (when a loop runs) and every
    write older than the period flush it, so a crash loses at most the last ``flush_period_s``.
    """

    def __init__(self, path: str | Path, flush_period_s: float = 0.5, *, append: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "ab" if append else "wb", buffering=1 << 16)  # closed in close()
        self._period_s = flush_period_s
        self._last_flush = time.monotonic()
        self._timer: asyncio.TimerHandle | None = None
        self.frames = 0
        self.failed = False
        try:
            self._loop: asyncio.AbstractEventLoop | None = asyncio.get_running_loop()
        except RuntimeError:
            self._loop = None
        self._arm_timer()

    def _arm_timer(self) -> None:
        if self._loop is not None and not self._file.closed:
            self._timer = self._loop.call_later(self._period_s, self._on_timer)

    def _on_timer(self) -> None:
        self.flush()
        self._arm_timer()

    def write(self, frame: bytes, t_unix_s: float | None = None) -> None:
        """Append one raw frame stamped ``t_unix_s`` (now by default)."""
        if self._file.closed or self.failed:
            return
        t = time.time() if t_unix_s is None else t_unix_s
        try:
            self._file.write(_STAMP.pack(int(t * 1e6)))
            self._file.write(frame)
        except OSError as exc:
            self.failed = True
            _log.error("tlog %s: write failed (%s); telemetry logging stopped", self.path, exc)
            return
        self.frames += 1
        if time.monotonic() - self._last_flush > self._period_s:
            self.flush()

    def flush(self) -> None:
        """Hand buffered frames to the OS."""
        if self._file.closed or self.failed:
            return
        try:
            self._file.flush()
        except OSError as exc:
            self.failed = True
            _log.error("tlog %s: flush failed (%s); telemetry logging stopped", self.path, exc)
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if not self._file.closed:
            self.flush()
            self._file.close()
