"""MAVLink 2 codec on pymavlink's generated common dialect, with every rejection counted.

:class:`FrameParser` feeds bytes to pymavlink's incremental parser in robust mode (bad data comes back
as ``MAVLink_bad_data`` instead of raising) and sorts each rejection into a counter of :class:`LinkStats`.
After a frame fails its CRC, parsing resumes at the byte after that frame's start marker, so a stray 0xFD in
garbage does not swallow the genuine frame that follows it.
"""

from __future__ import annotations

import hashlib
import struct
import time
import types
from collections import Counter
from dataclasses import asdict, dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

# Seconds between the Unix epoch and the MAVLink signing epoch (2015-01-01T00:00:00Z).
_SIGNING_EPOCH_S = 1420070400


@dataclass
class SignatureCounts:
    """Frames of each source system (by system id) as the signature check saw them.

    Attributes
    ----------
    unsigned : Counter[int]
        Unsigned frames refused because this link signs (each also counted in ``LinkStats.rx_bad_signature``).
    other_key : Counter[int]
        Signed frames refused: the signature does not verify with our key (another key), or a replay.
    unchecked : Counter[int]
        Signed frames accepted without a check because this link has no key (the sender signs, we do not).
    """

    unsigned: Counter[int] = field(default_factory=Counter)
    other_key: Counter[int] = field(default_factory=Counter)
    unchecked: Counter[int] = field(default_factory=Counter)


@dataclass
class LinkStats:
    """Counters of one link. Every byte or frame the link rejects lands in exactly one ``rx_*`` counter."""

    rx_messages: int = 0          # decoded, valid messages delivered to on_message
    rx_bytes: int = 0             # bytes handed to the parser (after the rx filter)
    rx_bad_crc: int = 0           # frames whose checksum failed
    rx_bad_frames: int = 0        # garbage runs, truncated frames, bad lengths or flags
    rx_garbage_bytes: int = 0     # bytes in garbage runs (outside any frame)
    rx_unknown_id: int = 0        # well-framed messages of an id outside the common dialect
    rx_bad_signature: int = 0     # unsigned or badly signed frames while signing is on
    rx_callback_errors: int = 0   # exceptions raised by on_message (logged, swallowed)
    tx_messages: int = 0          # messages handed to the transport
    tx_bytes: int = 0
    tx_errors: int = 0            # send errors of the transport (OSError, ICMP unreachable, ...)
    tx_no_peer: int = 0           # messages not sent because no peer is known or connected yet
    connections: int = 0          # transport (re)connections (tcp, tcpin) or peer changes (udp)

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict (for logs and metrics)."""
        return asdict(self)


class Codec(mavlink2.MAVLink):
    """pymavlink's MAVLink 2 codec, and what its signature check saw per source system (``signatures``)."""

    def __init__(self, system_id: int, component_id: int) -> None:
        super().__init__(None, srcSystem=system_id, srcComponent=component_id)
        self.signatures = SignatureCounts()


def new_codec(system_id: int, component_id: int, signing_key: bytes | None = None) -> Codec:
    """A pymavlink MAVLink 2 codec with our ids, in robust parsing mode, optionally signing."""
    mav = Codec(system_id, component_id)
    mav.robust_parsing = True
    if signing_key is not None:
        if len(signing_key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(signing_key)}")
        mav.signing.secret_key = bytes(signing_key)
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp()
        mav.check_signature = types.MethodType(_check_signature, mav)  # type: ignore[method-assign]
    return mav


def signing_timestamp() -> int:
    """Now in MAVLink signing units (10 µs since 2015-01-01)."""
    return int((time.time() - _SIGNING_EPOCH_S) * 1e5)


def _check_signature(mav: mavlink2.MAVLink, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """pymavlink's check, with the signature verified *before* the stream's timestamp moves: pymavlink stores
    the timestamp of any signed-looking frame first, so one forged frame with a far-future timestamp made every
    genuine frame after it an "old timestamp" replay (a denial of service by anyone on the link)."""
    signing = mav.signing
    h = hashlib.sha256()
    h.update(signing.secret_key)
    h.update(msgbuf[:-6])
    if h.digest()[:6] != bytes(msgbuf[-6:]):
        return False
    tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    timestamp = tlow + (thigh << 32)
    key = (msgbuf[-13], src_system, src_component)
    last = signing.stream_timestamps.get(key)
    if last is not None and timestamp <= last:
        return False  # replayed (or reordered past a newer frame of the same stream)
    if last is None and timestamp + 6_000_000 < signing.timestamp:
        return False  # a new stream more than a minute in the past
    signing.stream_timestamps[key] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


class FrameParser:
    """Incremental MAVLink parser over one byte stream (or one datagram at a time), counting rejections."""

    def __init__(self, mav: mavlink2.MAVLink, stats: LinkStats) -> None:
        self._mav = mav
        self._stats = stats
        # per-system signature counts: the codec's (new_codec), else a record of this parser's own
        self._signatures: SignatureCounts = getattr(mav, "signatures", None) or SignatureCounts()

    def _clear(self) -> None:
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2

    def reset(self) -> None:
        """Drop any partial frame, counting it as a bad frame (a dropped connection)."""
        mav = self._mav
        if len(mav.buf) - mav.buf_index > 0:
            self._stats.rx_bad_frames += 1
        self._clear()

    def end_datagram(self) -> list[mavlink2.MAVLink_message]:
        """End of a datagram: a partial frame left over is counted bad, and the bytes after its start marker
        are parsed again (a stray marker may hide complete frames). Returns the messages found that way."""
        mav = self._mav
        out: list[mavlink2.MAVLink_message] = []
        while len(mav.buf) - mav.buf_index > 0:
            self._stats.rx_bad_frames += 1
            rest = bytes(mav.buf[mav.buf_index + 1:])
            self._clear()
            out.extend(self._parse(rest))
        return out

    def feed(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        """Parse ``data``; return the valid messages in order. Rejections are counted, never raised."""
        self._stats.rx_bytes += len(data)
        return self._parse(data)

    def _parse(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        stats = self._stats
        mav = self._mav
        out: list[mavlink2.MAVLink_message] = []
        unchecked = mav.signing.secret_key is None
        m = mav.parse_char(data)
        while m is not None:
            mid = m.get_msgId()
            if mid >= 0:
                out.append(m)
                if unchecked and m._header.incompat_flags & mavlink2.MAVLINK_IFLAG_SIGNED:
                    self._signatures.unchecked[m._header.srcSystem] += 1
            elif mid == mavlink2.MAVLINK_MSG_ID_UNKNOWN:
                stats.rx_unknown_id += 1
            else:
                self._reject(m)
            m = mav.parse_char(b"")
        return out

    def _reject(self, bad: mavlink2.MAVLink_bad_data) -> None:
        stats = self._stats
        reason = str(bad.reason)
        if reason == "Bad prefix":
            stats.rx_bad_frames += 1
            stats.rx_garbage_bytes += len(bad.data)
            return
        if "signature" in reason.lower():
            stats.rx_bad_signature += 1
            frame = bytes(bad.data)
            if len(frame) > 5 and frame[0] == mavlink2.PROTOCOL_MARKER_V2:
                signed = bool(frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED)
                (self._signatures.other_key if signed else self._signatures.unsigned)[frame[5]] += 1
            elif len(frame) > 3:  # MAVLink 1: never signed
                self._signatures.unsigned[frame[3]] += 1
            return  # the frame itself was sound: nothing to resynchronize
        if "CRC" in reason:
            stats.rx_bad_crc += 1
        else:
            stats.rx_bad_frames += 1
        # Resume right after the rejected frame's start marker: its header may have been garbage.
        mav = self._mav
        mav.buf = bytearray(bad.data[1:]) + mav.buf[mav.buf_index:]
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2


def encode(mav: mavlink2.MAVLink, msg: mavlink2.MAVLink_message) -> bytes:
    """Pack ``msg`` with the codec's ids and next sequence number (and signature when signing)."""
    if mav.signing.sign_outgoing:
        # Follow the clock (pymavlink only adds 1 per frame): a peer that restarts judges new streams against
        # its own clock, and would refuse ours as a minute-old replay after a long flight.
        mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp())
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return bytes(buf)
