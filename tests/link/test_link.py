"""The link over real loopback sockets on ephemeral ports."""

from __future__ import annotations

import asyncio
import os
import socket
import struct
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from offboard.link import Link, LinkError, TlogWriter, open_link

from .conftest import frame, heartbeat, run, until


def _collector() -> tuple[list[mavlink2.MAVLink_message], object]:
    got: list[mavlink2.MAVLink_message] = []
    return got, lambda m, _link: got.append(m)


async def _pair(**server_kwargs) -> tuple[Link, Link, list, list]:
    """A udpin server on an ephemeral port and a udpout client sending to it."""
    srv_got, srv_cb = _collector()
    cli_got, cli_cb = _collector()
    server = await open_link("udpin://127.0.0.1:0", system_id=1, component_id=1, on_message=srv_cb,
                             **server_kwargs)
    port = server.local_address[1]
    client = await open_link(f"udpout://127.0.0.1:{port}", system_id=245, component_id=191, on_message=cli_cb)
    return server, client, srv_got, cli_got


def test_udp_round_trip_with_our_ids_and_sequence() -> None:
    async def main() -> None:
        server, client, srv_got, cli_got = await _pair()
        for mode in range(3):
            client.send(heartbeat(custom_mode=mode))
        assert await until(lambda: len(srv_got) == 3)
        assert [m.custom_mode for m in srv_got] == [0, 1, 2]
        assert [m.get_seq() for m in srv_got] == [0, 1, 2]
        assert {(m.get_srcSystem(), m.get_srcComponent()) for m in srv_got} == {(245, 191)}
        assert server.peer == client.local_address or server.peer[1] == client.local_address[1]
        server.send(mavlink2.MAVLink_attitude_message(1234, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0))
        assert await until(lambda: len(cli_got) == 1)
        att = cli_got[0]
        assert att.get_type() == "ATTITUDE" and att.time_boot_ms == 1234
        assert att.pitch == pytest.approx(-0.2) and att.get_srcSystem() == 1
        assert server.stats.rx_messages == 3 and client.stats.tx_messages == 3
        assert server.stats.rx_bad_crc == server.stats.rx_bad_frames == 0
        await client.close()
        await server.close()

    run(main())


def test_udpin_without_peer_counts_instead_of_sending() -> None:
    async def main() -> None:
        server = await open_link("udpin://127.0.0.1:0")
        server.send(heartbeat())
        assert server.peer is None
        assert server.stats.tx_no_peer == 1 and server.stats.tx_bytes == 0
        await server.close()

    run(main())


def test_udpout_from_fixed_local_port_follows_the_talker() -> None:
    async def main() -> None:
        first = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        first.bind(("127.0.0.1", 0))
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other.bind(("127.0.0.1", 0))
        local = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        local.bind(("127.0.0.1", 0))
        local_port = local.getsockname()[1]
        local.close()
        got, cb = _collector()
        link = await open_link(f"udpout://127.0.0.1:{first.getsockname()[1]}?local=127.0.0.1:{local_port}"
                               "&follow=1", on_message=cb)
        try:
            assert link.local_address[1] == local_port
            link.send(heartbeat(1))
            first.settimeout(5.0)
            data, addr = await asyncio.get_running_loop().run_in_executor(None, first.recvfrom, 1024)
            assert addr[1] == local_port and len(data) > 10
            other.sendto(frame(heartbeat(9)), ("127.0.0.1", local_port))
            assert await until(lambda: len(got) == 1)
            assert link.peer == other.getsockname()
            link.send(heartbeat(2))
            other.settimeout(5.0)
            data, _ = await asyncio.get_running_loop().run_in_executor(None, other.recvfrom, 1024)
            parsed = mavlink2.MAVLink(None).parse_buffer(data)
            assert parsed[0].custom_mode == 2
        finally:
            await link.close()
            first.close()
            other.close()

    run(main())


def test_udpout_without_follow_keeps_its_remote() -> None:
    async def main() -> None:
        target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        target.bind(("127.0.0.1", 0))
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        got, cb = _collector()
        link = await open_link(f"udpout://127.0.0.1:{target.getsockname()[1]}", on_message=cb)
        stranger.sendto(frame(heartbeat()), link.local_address)
        assert await until(lambda: len(got) == 1)
        assert link.peer == target.getsockname()
        await link.close()
        target.close()
        stranger.close()

    run(main())


def test_garbage_around_frames_is_counted_and_frames_survive() -> None:
    async def main() -> None:
        server, client, srv_got, _ = await _pair()
        garbage = bytes(range(1, 40))  # no 0xFD / 0xFE in it
        client.send_bytes(garbage + frame(heartbeat(5)) + garbage)
        assert await until(lambda: len(srv_got) == 1 and server.stats.rx_bad_frames >= 2)
        assert srv_got[0].custom_mode == 5
        assert server.stats.rx_garbage_bytes == 2 * len(garbage)
        await client.close()
        await server.close()

    run(main())


def test_bad_crc_is_counted_and_not_delivered() -> None:
    async def main() -> None:
        server, client, srv_got, _ = await _pair()
        bad = bytearray(frame(heartbeat(3)))
        bad[-1] ^= 0xFF
        client.send_bytes(bytes(bad))
        client.send_bytes(frame(heartbeat(4)))
        assert await until(lambda: len(srv_got) == 1)
        assert srv_got[0].custom_mode == 4
        assert server.stats.rx_bad_crc == 1
        await client.close()
        await server.close()

    run(main())


def test_stray_start_marker_does_not_swallow_the_next_frame() -> None:
    async def main() -> None:
        server, client, srv_got, _ = await _pair()
        # A fake v2 header claiming a 20-byte payload, then a genuine frame inside those bytes.
        fake = bytes([0xFD, 20, 0, 0, 0, 1, 1, 0, 0, 0])
        client.send_bytes(fake + frame(heartbeat(6)))
        assert await until(lambda: len(srv_got) == 1)
        assert srv_got[0].custom_mode == 6
        assert server.stats.rx_bad_crc + server.stats.rx_bad_frames >= 1
        await client.close()
        await server.close()

    run(main())


def test_unknown_message_id_is_counted() -> None:
    async def main() -> None:
        server, client, srv_got, _ = await _pair()
        payload = b"\x01\x02\x03"
        msgid = 59999
        header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 7, 8, msgid & 0xFFFF, msgid >> 16)
        client.send_bytes(header + payload + b"\x00\x00")
        client.send_bytes(frame(heartbeat(1)))
        assert await until(lambda: len(srv_got) == 1)
        assert server.stats.rx_unknown_id == 1
        await client.close()
        await server.close()

    run(main())


def test_truncated_datagram_is_counted() -> None:
    async def main() -> None:
        server, client, srv_got, _ = await _pair()
        client.send_bytes(frame(heartbeat())[:-4])
        client.send_bytes(frame(heartbeat(2)))
        assert await until(lambda: len(srv_got) == 1)
        assert srv_got[0].custom_mode == 2 and server.stats.rx_messages == 1
        assert server.stats.rx_bad_frames >= 1
        await client.close()
        await server.close()

    run(main())


def test_encode_error_is_counted_not_raised() -> None:
    async def main() -> None:
        server, client, _, _ = await _pair()
        client.send(mavlink2.MAVLink_heartbeat_message(999, 0, 0, 0, 0, 3))  # type is a uint8
        assert client.stats.tx_errors == 1 and client.stats.tx_messages == 0
        await client.close()
        await server.close()

    run(main())


def test_callback_exception_is_counted_and_link_keeps_running() -> None:
    async def main() -> None:
        calls: list[int] = []

        def cb(m, _link) -> None:
            calls.append(m.custom_mode)
            if m.custom_mode == 1:
                raise RuntimeError("boom")

        server = await open_link("udpin://127.0.0.1:0", on_message=cb)
        client = await open_link(f"udpout://127.0.0.1:{server.local_address[1]}")
        client.send(heartbeat(1))
        client.send(heartbeat(2))
        assert await until(lambda: len(calls) == 2)
        assert server.stats.rx_callback_errors == 1 and calls == [1, 2]
        await client.close()
        await server.close()

    run(main())


def test_port_in_use_is_a_one_line_link_error() -> None:
    async def main() -> None:
        server = await open_link("udpin://127.0.0.1:0")
        with pytest.raises(LinkError) as info:
            await open_link(f"udpin://127.0.0.1:{server.local_address[1]}")
        assert "cannot bind" in str(info.value) and "\n" not in str(info.value)
        await server.close()

    run(main())


def test_tlog_is_readable_by_mavutil(tmp_path: Path) -> None:
    path = tmp_path / "link.tlog"

    async def main() -> None:
        server, client, srv_got, cli_got = await _pair(tlog_path=path)
        for i in range(5):
            client.send(heartbeat(i))
        assert await until(lambda: len(srv_got) == 5)
        server.send(mavlink2.MAVLink_attitude_message(42, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0))
        assert await until(lambda: len(cli_got) == 1)
        await client.close()
        await server.close()

    run(main())
    log = mavutil.mavlink_connection(str(path))
    msgs = []
    while (m := log.recv_match()) is not None:
        msgs.append(m)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"] * 5 + ["ATTITUDE"]
    assert [m.custom_mode for m in msgs[:5]] == [0, 1, 2, 3, 4]
    assert msgs[5].roll == pytest.approx(0.5)
    assert all(abs(m._timestamp - time.time()) < 600 for m in msgs)


def _tlog_messages(path: Path) -> list[mavlink2.MAVLink_message]:
    log = mavutil.mavlink_connection(str(path))
    msgs = []
    while (m := log.recv_match()) is not None:
        msgs.append(m)
    log.close()
    return msgs


def test_tlog_of_a_second_run_into_the_same_path_replaces_the_first(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"

    async def one_run(modes: range) -> None:
        server, client, srv_got, _ = await _pair(tlog_path=path)
        for mode in modes:
            client.send(heartbeat(mode))
        assert await until(lambda: len(srv_got) == len(modes))
        await client.close()
        await server.close()

    run(one_run(range(0, 5)))
    assert [m.custom_mode for m in _tlog_messages(path)] == [0, 1, 2, 3, 4]
    run(one_run(range(10, 13)))
    assert [m.custom_mode for m in _tlog_messages(path)] == [10, 11, 12]


def test_tlog_writer_appends_only_when_asked(tmp_path: Path) -> None:
    path = tmp_path / "kept.tlog"
    for mode in (1, 2):
        writer = TlogWriter(path, append=True)
        writer.write(frame(heartbeat(mode)))
        writer.close()
    assert [m.custom_mode for m in _tlog_messages(path)] == [1, 2]
    writer = TlogWriter(path)
    writer.write(frame(heartbeat(3)))
    writer.close()
    assert [m.custom_mode for m in _tlog_messages(path)] == [3]


def test_tlog_is_flushed_while_the_link_is_open(tmp_path: Path) -> None:
    path = tmp_path / "open.tlog"

    async def main() -> None:
        server, client, srv_got, _ = await _pair(tlog_path=path)
        client.send(heartbeat(1))
        assert await until(lambda: len(srv_got) == 1)
        assert await until(lambda: path.stat().st_size > 8, timeout_s=5.0)
        await client.close()
        await server.close()

    run(main())


def test_tx_filter_can_drop_delay_and_duplicate() -> None:
    async def main() -> None:
        srv_got, srv_cb = _collector()
        server = await open_link("udpin://127.0.0.1:0", on_message=srv_cb)
        counter = iter(range(100))

        def tx_filter(data: bytes):
            i = next(counter)
            if i == 0:
                return []  # drop
            if i == 1:
                return [(0.05, data)]  # delay
            return [(0.0, data), (0.0, data)]  # duplicate

        client = await open_link(f"udpout://127.0.0.1:{server.local_address[1]}", tx_filter=tx_filter)
        for mode in (10, 11, 12):
            client.send(heartbeat(mode))
        assert await until(lambda: len(srv_got) == 3)
        assert [m.custom_mode for m in srv_got] == [12, 12, 11]
        await client.close()
        await server.close()

    run(main())


def test_rx_filter_sees_each_datagram() -> None:
    async def main() -> None:
        srv_got, srv_cb = _collector()
        seen: list[int] = []

        def rx_filter(data: bytes):
            seen.append(len(data))
            corrupted = bytearray(data)
            corrupted[-1] ^= 0x55
            return [(0.0, bytes(corrupted))]

        server = await open_link("udpin://127.0.0.1:0", on_message=srv_cb, rx_filter=rx_filter)
        client = await open_link(f"udpout://127.0.0.1:{server.local_address[1]}")
        client.send(heartbeat(1))
        assert await until(lambda: server.stats.rx_bad_crc == 1)
        assert srv_got == [] and len(seen) == 1
        await client.close()
        await server.close()

    run(main())


def test_tcp_round_trip_and_reconnect() -> None:
    async def main() -> None:
        srv_got, srv_cb = _collector()
        cli_got, cli_cb = _collector()
        server = await open_link("tcpin://127.0.0.1:0", on_message=srv_cb)
        port = server.local_address[1]
        client = await open_link(f"tcp://127.0.0.1:{port}", on_message=cli_cb, system_id=2)
        assert await client.wait_peer(10.0)
        client.send(heartbeat(1))
        assert await until(lambda: len(srv_got) == 1)
        server.send(heartbeat(2))
        assert await until(lambda: len(cli_got) == 1)
        # Drop the server side; the client reconnects by itself.
        await server.close()
        assert await until(lambda: client.peer is None)
        server = await open_link(f"tcpin://127.0.0.1:{port}", on_message=srv_cb)
        assert await client.wait_peer(10.0)
        client.send(heartbeat(3))
        assert await until(lambda: len(srv_got) == 2)
        assert srv_got[-1].custom_mode == 3 and client.stats.connections == 2
        await client.close()
        await server.close()

    run(main())


def test_tcp_stream_split_anywhere_parses() -> None:
    async def main() -> None:
        srv_got, srv_cb = _collector()
        server = await open_link("tcpin://127.0.0.1:0", on_message=srv_cb)
        sock = socket.create_connection(server.local_address, timeout=5.0)
        data = b"".join(frame(heartbeat(i), seq=i) for i in range(4))
        for i in range(0, len(data), 7):
            sock.sendall(data[i:i + 7])
            await asyncio.sleep(0.001)
        assert await until(lambda: len(srv_got) == 4)
        assert [m.custom_mode for m in srv_got] == [0, 1, 2, 3]
        sock.close()
        await server.close()

    run(main())


def test_tcpin_refuses_a_second_client() -> None:
    async def main() -> None:
        srv_got, srv_cb = _collector()
        server = await open_link("tcpin://127.0.0.1:0", on_message=srv_cb)
        a = socket.create_connection(server.local_address, timeout=5.0)
        assert await until(lambda: server.peer is not None)
        b = socket.create_connection(server.local_address, timeout=5.0)
        b.settimeout(5.0)
        closed = await asyncio.get_running_loop().run_in_executor(None, b.recv, 10)
        assert closed == b""
        a.sendall(frame(heartbeat(1)))
        assert await until(lambda: len(srv_got) == 1)
        a.close()
        b.close()
        await server.close()

    run(main())


def test_serial_over_a_pty() -> None:
    async def main() -> None:
        master, slave = os.openpty()
        path = os.ttyname(slave)
        got, cb = _collector()
        link = await open_link(f"serial://{path}?baud=115200", on_message=cb)
        try:
            os.write(master, b"\x00\x01" + frame(heartbeat(7)))
            assert await until(lambda: len(got) == 1)
            assert got[0].custom_mode == 7 and link.stats.rx_garbage_bytes == 2
            link.send(heartbeat(8))
            loop = asyncio.get_running_loop()
            data = await loop.run_in_executor(None, os.read, master, 1024)
            assert mavlink2.MAVLink(None).parse_buffer(data)[0].custom_mode == 8
        finally:
            await link.close()
            os.close(master)
            os.close(slave)

    run(main())


def test_missing_serial_device_is_a_link_error(tmp_path: Path) -> None:
    async def main() -> None:
        with pytest.raises(LinkError) as info:
            await open_link(f"serial://{tmp_path}/nope")
        assert "cannot open" in str(info.value)

    run(main())


def test_signed_link_rejects_unsigned_frames() -> None:
    key = bytes(range(32))

    async def main() -> None:
        srv_got, srv_cb = _collector()
        server = await open_link("udpin://127.0.0.1:0", on_message=srv_cb, signing_key=key)
        url = f"udpout://127.0.0.1:{server.local_address[1]}"
        signed = await open_link(url, signing_key=key, system_id=3)
        unsigned = await open_link(url, system_id=4)
        unsigned.send(heartbeat(1))
        signed.send(heartbeat(2))
        assert await until(lambda: len(srv_got) == 1 and server.stats.rx_bad_signature == 1)
        assert srv_got[0].get_srcSystem() == 3 and srv_got[0].get_signed()
        for link in (signed, unsigned, server):
            await link.close()

    run(main())
