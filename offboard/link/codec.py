"""MAVLink 2 codec on pymavlink's generated common dialect, with every rejection counted.

:class:`FrameParser` feeds bytes to pymavlink's incremental parser in robust mode (bad data comes back
as ``MAVLink_bad_data`` instead of raising) and sorts each rejection into a counter of :class:`CodecStats`.
After a frame fails its CRC, parsing resumes at the byte after that frame's start marker, so a stray 0xFD in
garbage does not swallow the genuine frame that follows it.

Fast path: the state stream's ODOMETRY and the setpoints' SET_ATTITUDE_TARGET, the two messages of the control
loop, are decoded and encoded by :func:`decode_fast` and :func:`encode_fast` (the service decodes ODOMETRY and
encodes SET_ATTITUDE_TARGET, the emulator the other way round), plain ``struct`` code planned once from pymavlink's own
message tables, which builds the very same message objects and bytes as pymavlink (checked on fuzzed input in
``tests/link/test_fast_codec.py``) in a fraction of the time. It takes only an unsigned MAVLink 2 frame that is
a whole datagram on a link that does not sign; anything else (signed frames, a signing link, several frames in a
datagram, a stream transport, a bad CRC, every other message) goes through pymavlink, the codec of record. The
service's setpoints skip the message object altogether: :func:`encode_set_attitude_target` packs the frame from the
setpoint's numbers (the same bytes as pymavlink's, checked there too).
"""

from __future__ import annotations

import hashlib
import operator
import struct
import time
import types
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.generator.mavcrc import mcrf4xx as _mcrf4xx
from pymavlink.generator.mavcrc import x25crc

# Seconds between the Unix epoch and the MAVLink signing epoch (2015-01-01T00:00:00Z).
_SIGNING_EPOCH_S = 1420070400


@dataclass
class SignatureCounts:
    """Frames of each source system (by system id) as the signature check saw them.

    Attributes
    ----------
    unsigned : Counter[int]
        Unsigned frames refused because this link signs (each also counted in ``CodecStats.rx_bad_signature``).
    other_key : Counter[int]
        Signed frames refused: the signature does not verify with our key (another key), or a replay.
    unchecked : Counter[int]
        Signed frames accepted without a check because this link has no key (the sender signs, we do not).
    """

    unsigned: Counter[int] = field(default_factory=Counter)
    other_key: Counter[int] = field(default_factory=Counter)
    unchecked: Counter[int] = field(default_factory=Counter)


@dataclass
class CodecStats:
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

# ---------------------------------------------------------------------------------------------- fast path

_HEADER_V2 = struct.Struct("<BBBBBBBHB")


_CRC = struct.Struct("<H")
_new = object.__new__  # an instance without its constructor call (its __dict__ filled directly)


def _crc16(data: bytes) -> int:
    """MAVLink's CRC-16/MCRF4XX of ``data``: pymavlink's (fastcrc's function when installed)."""
    return _mcrf4xx(data, 0xFFFF) if _mcrf4xx is not None else x25crc(data).crc
_MARKER_V2 = mavlink2.PROTOCOL_MARKER_V2


@dataclass(frozen=True)
class _Plan:
    """How one message type's payload maps to its constructor's arguments (from pymavlink's tables)."""

    msg_type: type
    unpacker: struct.Struct
    crc_extra: bytes
    fields: tuple[tuple[str, int, int], ...]  # (name, index in the unpacked tuple, array length or 0)
    scalar_names: tuple[str, ...]             # the scalar fields ...
    scalars: Callable[[tuple[Any, ...]], tuple[Any, ...]]  # ... picked from the unpacked tuple in that order
    arrays: tuple[tuple[str, int, int], ...]  # (name, start, stop) of each array field
    wire: tuple[tuple[str, int], ...]         # (field name, array length or 0) in wire order
    template: dict[str, Any]                  # what the constructor sets besides the fields


def _plan(msg_type: type) -> _Plan:
    if "char" in msg_type.fieldtypes:
        raise ValueError(f"{msg_type.msgname}: the fast path does not handle char fields")
    starts = [sum(msg_type.lengths[:i]) for i in range(len(msg_type.lengths))]
    fields = tuple((name, starts[order], 0 if msg_type.lengths[order] == 1 else msg_type.lengths[order])
                   for name, order in zip(msg_type.fieldnames, msg_type.orders, strict=True))
    wire = tuple(zip(msg_type.ordered_fieldnames, msg_type.array_lengths, strict=True))
    zero = msg_type.unpacker.unpack(bytes(msg_type.unpacker.size))
    sample = msg_type(*[zero[i] if n == 0 else list(zero[i:i + n]) for _, i, n in fields])
    template = {k: v for k, v in vars(sample).items() if k not in msg_type.fieldnames}
    scalar = [(name, i) for name, i, n in fields if n == 0]
    if len(scalar) < 2:
        raise ValueError(f"{msg_type.msgname}: the fast path needs at least two scalar fields")
    picker = operator.itemgetter(*[i for _, i in scalar])
    arrays = tuple((name, i, i + n) for name, i, n in fields if n)
    return _Plan(msg_type, msg_type.unpacker, bytes((msg_type.crc_extra,)), fields,
                 tuple(name for name, _ in scalar), picker, arrays, wire, template)


def _header(msg_id: int, incompat_flags: int, compat_flags: int, mlen: int, seq: int, system_id: int,
            component_id: int) -> mavlink2.MAVLink_header:
    """``MAVLink_header(...)`` without its constructor call."""
    h = _new(mavlink2.MAVLink_header)
    h.__dict__.update(mlen=mlen, seq=seq, srcSystem=system_id, srcComponent=component_id, msgId=msg_id,
                      incompat_flags=incompat_flags, compat_flags=compat_flags)
    return h


# The hot messages, decoded and encoded without pymavlink's generic code: the service's ODOMETRY in and
# SET_ATTITUDE_TARGET out, and their mirror on the emulator's side (SET_ATTITUDE_TARGET in, ODOMETRY out).
FAST_DECODE: dict[int, _Plan] = {
    mavlink2.MAVLINK_MSG_ID_ODOMETRY: _plan(mavlink2.MAVLink_odometry_message),
    mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: _plan(mavlink2.MAVLink_set_attitude_target_message)}
FAST_ENCODE: dict[type, _Plan] = {
    mavlink2.MAVLink_set_attitude_target_message: _plan(mavlink2.MAVLink_set_attitude_target_message),
    mavlink2.MAVLink_odometry_message: _plan(mavlink2.MAVLink_odometry_message)}


def decode_fast(frame: bytes) -> mavlink2.MAVLink_message | None:
    """``frame`` (exactly one unsigned MAVLink 2 frame of a hot message id) as pymavlink would decode it.

    Returns None whenever the frame is anything else (another id, signed, a length that does not match, a bad
    CRC): the caller then hands it to pymavlink, which decodes or rejects it and counts why.
    """
    n = len(frame)
    if n < 12 or frame[0] != _MARKER_V2 or frame[2] != 0 or frame[1] + 12 != n:
        return None
    plan = FAST_DECODE.get(frame[7] | frame[8] << 8 | frame[9] << 16)
    if plan is None:
        return None
    crc = frame[n - 2] | frame[n - 1] << 8
    if _crc16(frame[1:n - 2] + plan.crc_extra) != crc:
        return None
    size = plan.unpacker.size
    if n - 12 > size:
        return None
    t = plan.unpacker.unpack(frame[10:n - 2] + bytes(size + 12 - n))
    m = _new(plan.msg_type)
    d = dict(plan.template)
    d.update(zip(plan.scalar_names, plan.scalars(t), strict=True))
    for name, start, stop in plan.arrays:
        d[name] = list(t[start:stop])
    m.__dict__ = d
    msgbuf = bytearray(frame)
    d["_msgbuf"] = msgbuf
    d["_payload"] = msgbuf[6:n - 2]
    d["_crc"] = crc
    d["_header"] = _header(frame[7] | frame[8] << 8 | frame[9] << 16, 0, frame[3], frame[1], frame[4], frame[5],
                           frame[6])
    return m


def encode_fast(mav: mavlink2.MAVLink, msg: mavlink2.MAVLink_message) -> bytes | None:
    """``msg.pack(mav)`` for a hot message type on a link that does not sign (None otherwise): the same bytes,
    and the same ``_header``, ``_payload``, ``_msgbuf`` and ``_crc`` left on ``msg``."""
    plan = FAST_ENCODE.get(type(msg))
    if plan is None or mav.signing.sign_outgoing:
        return None
    values: list[Any] = []
    for name, length in plan.wire:
        if length:
            values.extend(getattr(msg, name)[:length])
        else:
            values.append(getattr(msg, name))
    payload = plan.unpacker.pack(*values)
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:
        plen -= 1
    payload = payload[:plen]
    msg_id = msg._header.msgId
    header = _HEADER_V2.pack(_MARKER_V2, plen, 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, msg_id & 0xFFFF,
                             msg_id >> 16)
    crc = _crc16(header[1:] + payload + plan.crc_extra)
    frame = header + payload + _CRC.pack(crc)
    msg._payload = payload
    msg._header = _header(msg_id, 0, 0, plen, mav.seq, mav.srcSystem, mav.srcComponent)
    msg._msgbuf = bytearray(frame)
    msg._crc = crc
    return frame


# SET_ATTITUDE_TARGET's payload in wire order (pymavlink's ``ordered_fieldnames``), packed from the setpoint's
# numbers without a message object; used only while pymavlink's layout is this one.
_SAT_TYPE = mavlink2.MAVLink_set_attitude_target_message
_SAT_WIRE = ["time_boot_ms", "q", "body_roll_rate", "body_pitch_rate", "body_yaw_rate", "thrust", "target_system",
             "target_component", "type_mask"]
_SAT_PLAN: _Plan | None = (FAST_ENCODE[_SAT_TYPE] if list(_SAT_TYPE.ordered_fieldnames) == _SAT_WIRE
                           and list(_SAT_TYPE.array_lengths) == [0, 4, 0, 0, 0, 0, 0, 0, 0] else None)
_SAT_ID = _SAT_TYPE.id


def encode_set_attitude_target(mav: mavlink2.MAVLink, time_boot_ms: int, target_system: int, target_component: int,
                               type_mask: int, q: list[float], body_roll_rate: float, body_pitch_rate: float,
                               body_yaw_rate: float, thrust: float) -> bytes | None:
    """The frame ``encode(mav, MAVLink_set_attitude_target_message(<the same arguments>))`` gives, packed straight
    from the numbers (no message object), and the codec's sequence number advanced as ``encode`` does.

    Returns None (nothing advanced) on a link that signs: the caller then builds the message and sends it through
    pymavlink. Raises ``struct.error`` for a value out of its field's range, as ``encode`` does.
    """
    plan = _SAT_PLAN
    if plan is None or mav.signing.sign_outgoing:
        return None
    payload = plan.unpacker.pack(time_boot_ms, q[0], q[1], q[2], q[3], body_roll_rate, body_pitch_rate, body_yaw_rate,
                                 thrust, target_system, target_component, type_mask)
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:
        plen -= 1
    payload = payload[:plen]
    seq = mav.seq
    header = _HEADER_V2.pack(_MARKER_V2, plen, 0, 0, seq, mav.srcSystem, mav.srcComponent, _SAT_ID & 0xFFFF,
                             _SAT_ID >> 16)
    frame = header + payload + _CRC.pack(_crc16(header[1:] + payload + plan.crc_extra))
    mav.seq = (seq + 1) % 256
    return frame


class FrameParser:
    """Incremental MAVLink parser over one byte stream (or one datagram at a time), counting rejections."""

    def __init__(self, mav: mavlink2.MAVLink, stats: CodecStats, fast: bool = True) -> None:
        self._mav = mav
        self._stats = stats
        self._fast = fast  # the fast path of feed_datagram (decode_fast); False: pymavlink for everything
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

    def feed_datagram(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        """Parse one whole datagram (``feed`` then ``end_datagram``). A datagram that is exactly one unsigned
        frame of a hot message, on a link that does not sign, is decoded by :func:`decode_fast` (the same
        message, the same counters)."""
        mav = self._mav
        if self._fast and mav.signing.secret_key is None and len(mav.buf) == mav.buf_index:
            m = decode_fast(data)
            if m is not None:
                self.count_datagram(len(data))
                return [m]
        out = self.feed(data)
        out.extend(self.end_datagram())
        return out

    def takes_whole_datagrams(self) -> bool:
        """The fast path may take the next datagram whole: it is on, the link does not sign, and no partial frame
        is pending (the state in which :meth:`feed_datagram` tries :func:`decode_fast`)."""
        mav = self._mav
        return self._fast and mav.signing.secret_key is None and len(mav.buf) == mav.buf_index

    def count_datagram(self, size: int) -> None:
        """Count one datagram of ``size`` bytes decoded outside the parser (one frame), as the fast path counts."""
        mav = self._mav
        self._stats.rx_bytes += size
        mav.total_bytes_received += size
        mav.total_packets_received += 1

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
    else:
        buf = encode_fast(mav, msg) or msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return bytes(buf)
