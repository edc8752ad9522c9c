"""The fast path of the codec (ODOMETRY and SET_ATTITUDE_TARGET, both ways) against pymavlink, on fuzzed input.

pymavlink is the codec of record: every message the fast path builds must be the one pymavlink builds from the
same bytes (fields, header, buffers, CRC), every frame it encodes the bytes pymavlink packs, and every datagram
must leave the same messages and the same counters with the fast path as without it.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from offboard.link import FrameParser, LinkStats, new_codec, open_link
from offboard.link.codec import decode_fast, encode, encode_fast, encode_set_attitude_target

from .conftest import run, until

KEY = bytes(range(32))

f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
u8 = st.integers(0, 255)


def _same_value(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b) or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def assert_same_message(fast: mavlink2.MAVLink_message, ref: mavlink2.MAVLink_message) -> None:
    """Same type, fields, header, buffers and CRC (what any consumer of the message can see)."""
    assert type(fast) is type(ref)
    fa, ra = vars(fast), vars(ref)
    assert set(fa) == set(ra)
    for key in ra:
        if key == "_header":
            assert vars(fa[key]) == vars(ra[key])
        else:
            assert _same_value(fa[key], ra[key]), key
    assert fast.get_msgbuf() == ref.get_msgbuf() and type(fast.get_msgbuf()) is type(ref.get_msgbuf())


@st.composite
def odometry(draw: st.DrawFn) -> mavlink2.MAVLink_odometry_message:
    return mavlink2.MAVLink_odometry_message(
        draw(st.integers(0, 2**64 - 1)), draw(u8), draw(u8), draw(f32), draw(f32), draw(f32),
        draw(st.lists(f32, min_size=4, max_size=4)), draw(f32), draw(f32), draw(f32), draw(f32), draw(f32),
        draw(f32), draw(st.lists(f32, min_size=21, max_size=21)), draw(st.lists(f32, min_size=21, max_size=21)),
        draw(u8), draw(u8), draw(st.integers(-128, 127)))


@st.composite
def attitude_target(draw: st.DrawFn) -> mavlink2.MAVLink_set_attitude_target_message:
    return mavlink2.MAVLink_set_attitude_target_message(
        draw(st.integers(0, 2**32 - 1)), draw(u8), draw(u8), draw(u8), draw(st.lists(f32, min_size=4, max_size=4)),
        draw(f32), draw(f32), draw(f32), draw(f32))


def _pack(msg: mavlink2.MAVLink_message, system_id: int, component_id: int, seq: int) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.seq = seq
    return bytes(msg.pack(mav))


def _reference_decode(frame: bytes) -> mavlink2.MAVLink_message:
    mav = mavlink2.MAVLink(None)
    msgs = mav.parse_buffer(frame)
    assert msgs is not None and len(msgs) == 1
    return msgs[0]


def _copy(msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    """A fresh message of the same type and fields (nothing packed on it yet)."""
    return type(msg)(*[list(getattr(msg, name)) if isinstance(getattr(msg, name), list) else getattr(msg, name)
                       for name in msg.fieldnames])


@settings(max_examples=300, deadline=None)
@given(st.one_of(odometry(), attitude_target()), st.integers(1, 255), u8, u8)
def test_fast_decode_builds_the_message_pymavlink_builds(msg, system_id, component_id, seq) -> None:
    frame = _pack(msg, system_id, component_id, seq)
    fast = decode_fast(frame)
    assert fast is not None  # an unsigned ODOMETRY or SET_ATTITUDE_TARGET datagram takes the fast path
    assert_same_message(fast, _reference_decode(frame))


@settings(max_examples=300, deadline=None)
@given(st.one_of(attitude_target(), odometry()), st.integers(1, 255), u8, u8)
def test_fast_encode_packs_the_bytes_pymavlink_packs(msg, system_id, component_id, seq) -> None:
    ours = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    ours.seq = seq
    ref_msg = _copy(msg)
    fast = encode_fast(ours, msg)
    ref = _pack(ref_msg, system_id, component_id, seq)
    assert fast == ref
    assert_same_message(msg, ref_msg)  # the same _header, _payload, _msgbuf, _crc left on the message


def _fields(msg: mavlink2.MAVLink_set_attitude_target_message) -> tuple:
    return (msg.time_boot_ms, msg.target_system, msg.target_component, msg.type_mask, list(msg.q),
            msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust)


@settings(max_examples=300, deadline=None)
@given(attitude_target(), st.integers(1, 255), u8, u8)
def test_set_attitude_target_packed_from_its_numbers_is_the_frame_pymavlink_packs(msg, system_id, component_id,
                                                                                   seq) -> None:
    ours = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    ours.seq = seq
    frame = encode_set_attitude_target(ours, *_fields(msg))
    assert frame == _pack(msg, system_id, component_id, seq)
    assert ours.seq == (seq + 1) % 256  # the sequence advances as encode() advances it


def test_set_attitude_target_from_numbers_is_left_to_pymavlink_on_a_signing_link() -> None:
    mav = new_codec(255, 190, KEY)
    seq = mav.seq
    fields = (5, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)
    assert encode_set_attitude_target(mav, *fields) is None
    assert mav.seq == seq


def test_link_sends_set_attitude_target_from_numbers_as_it_sends_the_message(tmp_path: Path) -> None:
    fields = (1234, 1, 1, 7, [0.9, 0.1, -0.3, 0.2], 0.0, 0.0, 0.0, 0.61)
    frames: dict[str, list[bytes]] = {}

    async def main() -> None:
        for how in ("message", "numbers"):
            got: list[bytes] = []
            sink = await open_link("udpin://127.0.0.1:0", system_id=1, component_id=1,
                                   on_message=lambda m, _link, got=got: got.append(bytes(m.get_msgbuf())))
            link = await open_link(f"udpout://127.0.0.1:{sink.local_address[1]}", system_id=255, component_id=190,
                                   tlog_path=tmp_path / f"{how}.tlog")
            for _ in range(2):
                if how == "message":
                    link.send(mavlink2.MAVLink_set_attitude_target_message(*fields))
                else:
                    link.send_set_attitude_target(*fields)
            assert await until(lambda got=got: len(got) == 2)
            frames[how] = got
            assert (link.stats.tx_messages, link.stats.tx_bytes) == (2, sum(len(f) for f in got))
            await link.close()
            await sink.close()

    run(main())
    assert frames["numbers"] == frames["message"]
    log = mavutil.mavlink_connection(str(tmp_path / "numbers.tlog"))
    logged = []
    while (m := log.recv_match()) is not None:
        logged.append(bytes(m.get_msgbuf()))
    log.close()
    assert logged == frames["message"]


@st.composite
def datagrams(draw: st.DrawFn) -> bytes:
    """Valid ODOMETRY and SET_ATTITUDE_TARGET frames, cut, extended, corrupted, glued to others or to garbage."""
    msg = draw(st.one_of(odometry(), attitude_target()))
    frame = bytearray(_pack(msg, draw(st.integers(1, 255)), draw(u8), draw(u8)))
    kind = draw(st.sampled_from(["whole", "flip", "cut", "extend", "two", "garbage", "random", "signed_flag",
                                 "length"]))
    if kind == "flip":
        i = draw(st.integers(0, len(frame) - 1))
        frame[i] ^= draw(st.integers(1, 255))
    elif kind == "cut":
        frame = frame[:draw(st.integers(0, len(frame) - 1))]
    elif kind == "extend":
        frame += draw(st.binary(min_size=1, max_size=20))
    elif kind == "two":
        frame += _pack(mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3), 1, 1, 0)
    elif kind == "garbage":
        frame = bytearray(draw(st.binary(min_size=1, max_size=8))) + frame
    elif kind == "random":
        frame = bytearray(draw(st.binary(max_size=300)))
    elif kind == "signed_flag":
        frame[2] |= mavlink2.MAVLINK_IFLAG_SIGNED
    elif kind == "length":
        frame[1] = draw(u8)
    return bytes(frame)


def _parse_all(parser: FrameParser, data: list[bytes]) -> list[mavlink2.MAVLink_message]:
    out: list[mavlink2.MAVLink_message] = []
    for d in data:
        out.extend(parser.feed_datagram(d))
    return out


@settings(max_examples=400, deadline=None)
@given(st.lists(datagrams(), min_size=1, max_size=4))
def test_fuzzed_datagrams_give_the_same_messages_and_counters_with_and_without_the_fast_path(data) -> None:
    fast_stats, ref_stats = LinkStats(), LinkStats()
    fast_mav, ref_mav = new_codec(255, 190), new_codec(255, 190)
    fast = _parse_all(FrameParser(fast_mav, fast_stats), data)
    ref = _parse_all(FrameParser(ref_mav, ref_stats, fast=False), data)
    assert len(fast) == len(ref)
    for a, b in zip(fast, ref, strict=True):
        assert_same_message(a, b)
    assert fast_stats == ref_stats
    assert fast_mav.signatures == ref_mav.signatures
    assert (fast_mav.total_packets_received, fast_mav.total_bytes_received) == (
        ref_mav.total_packets_received, ref_mav.total_bytes_received)


def test_signed_odometry_takes_pymavlink_and_is_checked_on_a_signing_link() -> None:
    sender = new_codec(1, 1, KEY)
    msg = mavlink2.MAVLink_odometry_message(1000, 1, 1, 1.0, 2.0, 3.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0,
                                            0.0, 0.0, [math.nan] * 21, [math.nan] * 21, 0, 0, 100)
    signed = encode(sender, msg)
    assert signed[2] & mavlink2.MAVLINK_IFLAG_SIGNED and decode_fast(signed) is None
    unsigned = _pack(msg, 1, 1, 0)
    stats = LinkStats()
    receiver = new_codec(255, 190, KEY)
    parser = FrameParser(receiver, stats)
    got = parser.feed_datagram(signed)
    assert [m.get_type() for m in got] == ["ODOMETRY"] and got[0]._signed
    assert parser.feed_datagram(unsigned) == []  # unsigned on a signing link: refused, as pymavlink refuses it
    assert stats.rx_bad_signature == 1 and receiver.signatures.unsigned[1] == 1
    # a link without a key accepts the signed frame unchecked, through pymavlink, and counts it
    plain = new_codec(255, 190)
    assert len(FrameParser(plain, LinkStats()).feed_datagram(signed)) == 1
    assert plain.signatures.unchecked[1] == 1


def test_a_signing_link_signs_setpoints() -> None:
    mav = new_codec(255, 190, KEY)
    sp = mavlink2.MAVLink_set_attitude_target_message(5, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)
    frame = encode(mav, sp)
    assert frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED and len(frame) == 12 + frame[1] + 13
    checker = new_codec(1, 1, KEY)
    got = FrameParser(checker, LinkStats()).feed_datagram(frame)
    assert len(got) == 1 and got[0]._signed and got[0].thrust == 0.5


def test_received_frame_is_logged_after_its_callback_and_before_the_answer_it_caused(tmp_path: Path) -> None:
    path = tmp_path / "link.tlog"
    frames_at_callback: list[int] = []

    async def main() -> None:
        def answer(m: mavlink2.MAVLink_message, link) -> None:
            assert link._tlog is not None
            frames_at_callback.append(link._tlog.frames)
            link.send(mavlink2.MAVLink_set_attitude_target_message(
                int(m.time_usec // 1000), 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5))

        server = await open_link("udpin://127.0.0.1:0", system_id=255, component_id=190, on_message=answer,
                                 tlog_path=path)
        got: list[mavlink2.MAVLink_message] = []
        client = await open_link(f"udpout://127.0.0.1:{server.local_address[1]}", system_id=1, component_id=1,
                                 on_message=lambda m, _link: got.append(m))
        for k in range(3):
            client.send(mavlink2.MAVLink_odometry_message(
                (k + 1) * 4000, 1, 1, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                [math.nan] * 21, [math.nan] * 21, 0, 0, 100))
            assert await until(lambda k=k: len(got) == k + 1)
        await client.close()
        await server.close()

    run(main())
    assert frames_at_callback == [0, 2, 4]  # nothing of a state sample is logged before its answer is sent
    log = mavutil.mavlink_connection(str(path))
    kinds = []
    while (m := log.recv_match()) is not None:
        kinds.append(m.get_type())
    log.close()
    assert kinds == ["ODOMETRY", "SET_ATTITUDE_TARGET"] * 3  # in the file, each sample before its answer


def test_received_s_is_the_datagrams_receipt() -> None:
    seen: list[tuple[float, float]] = []

    async def main() -> None:
        import time

        def stamp(_m: mavlink2.MAVLink_message, link) -> None:
            seen.append((link.received_s, time.perf_counter()))

        server = await open_link("udpin://127.0.0.1:0", system_id=255, component_id=190, on_message=stamp)
        client = await open_link(f"udpout://127.0.0.1:{server.local_address[1]}", system_id=1, component_id=1)
        before = time.perf_counter()
        client.send(mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
        assert await until(lambda: len(seen) == 1)
        assert before <= seen[0][0] <= seen[0][1]
        await client.close()
        await server.close()

    run(main())
