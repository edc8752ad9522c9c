"""The UDP peer lock (``Link.lock_peer``) over real loopback sockets: once the vehicle is known, frames that
claim its system id from another address are dropped and counted, and replies go to the vehicle only."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.link import Link, open_link

from .conftest import frame, heartbeat, run, until

VEHICLE = (1, 1)  # system, component of the vehicle in these tests
AUTO_LAND_MODE = (6 << 24) | (4 << 16)  # PX4 custom_mode: main AUTO, sub LAND
REJECTIONS = ("rx_bad_crc", "rx_bad_frames", "rx_garbage_bytes", "rx_unknown_id", "rx_bad_signature",
              "rx_callback_errors", "rx_foreign_address")


def _autopilot_heartbeat(custom_mode: int = 0) -> mavlink2.MAVLink_heartbeat_message:
    return mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 0,
                                              custom_mode, mavlink2.MAV_STATE_ACTIVE, 3)


def _odometry(x_m: float) -> mavlink2.MAVLink_odometry_message:
    return mavlink2.MAVLink_odometry_message(1, 1, 1, x_m, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                             0.0, 0.0, 0.0, [float("nan")] * 21, [float("nan")] * 21)


def _ack() -> mavlink2.MAVLink_command_ack_message:
    return mavlink2.MAVLink_command_ack_message(mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_RESULT_ACCEPTED)


class _Vehicle:
    """A loopback UDP socket that sends frames with the given ids and reads what comes back."""

    def __init__(self, ids: tuple[int, int] = VEHICLE) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.ids = ids
        self.seq = 0
        self.got: list[mavlink2.MAVLink_message] = []

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def send(self, link: Link, msg: mavlink2.MAVLink_message) -> None:
        self.sock.sendto(frame(msg, *self.ids, seq=self.seq % 256), link.local_address)
        self.seq += 1

    def received(self) -> list[mavlink2.MAVLink_message]:
        """Everything that arrived so far (non-blocking)."""
        out: list[mavlink2.MAVLink_message] = []
        parser = mavlink2.MAVLink(None)
        while True:
            try:
                data = self.sock.recv(4096)
            except BlockingIOError:
                return out
            out.extend(parser.parse_buffer(data) or [])

    def inbox(self, n: int) -> bool:
        """Collect what arrived into ``got``; True once it holds at least ``n`` messages."""
        self.got.extend(self.received())
        return len(self.got) >= n

    def close(self) -> None:
        self.sock.close()


class _Receiver:
    """``on_message`` of the link under test: records what is delivered, and locks on the vehicle's
    heartbeat the way the service does."""

    def __init__(self, silence_s: float | None) -> None:
        self.got: list[mavlink2.MAVLink_message] = []
        self.sources: list[object] = []
        self.said: list[str] = []
        self.silence_s = silence_s

    def __call__(self, msg: mavlink2.MAVLink_message, link: Link) -> None:
        self.got.append(msg)
        self.sources.append(link.source)
        if (self.silence_s is not None and msg.get_type() == "HEARTBEAT"
                and (msg.get_srcSystem(), msg.get_srcComponent()) == VEHICLE):
            link.lock_peer(self.silence_s, say=self.said.append)


@pytest.fixture
def sockets() -> Iterator[list[_Vehicle]]:
    made: list[_Vehicle] = []
    yield made
    for s in made:
        s.close()


async def _locked(sockets: list[_Vehicle], silence_s: float = 30.0) -> tuple[Link, _Receiver, _Vehicle]:
    """A udpin link locked onto a vehicle that sent one heartbeat."""
    rx = _Receiver(silence_s)
    link = await open_link("udpin://127.0.0.1:0", system_id=245, component_id=191, on_message=rx)
    vehicle = _Vehicle()
    sockets.append(vehicle)
    vehicle.send(link, _autopilot_heartbeat())
    assert await until(lambda: link.locked_peer is not None)
    return link, rx, vehicle


def test_vehicle_heartbeat_locks_the_link_to_its_address(sockets: list[_Vehicle]) -> None:
    async def main() -> None:
        link, rx, vehicle = await _locked(sockets)
        assert link.locked_peer == vehicle.address == link.peer
        assert rx.sources == [vehicle.address]
        assert link.source is None  # only while a message is being dispatched
        assert "rx_foreign_address" in link.stats.as_dict() and "peer_moves" in link.stats.as_dict()
        await link.close()

    run(main())


def test_spoofed_vehicle_frames_from_another_address_are_dropped_and_counted(sockets: list[_Vehicle]) -> None:
    async def main() -> None:
        link, rx, vehicle = await _locked(sockets)
        spoofer = _Vehicle()
        sockets.append(spoofer)
        for msg in (_autopilot_heartbeat(custom_mode=0xFF << 16), _ack(), _odometry(99.0),
                    _autopilot_heartbeat(custom_mode=AUTO_LAND_MODE)):
            spoofer.send(link, msg)
        vehicle.send(link, _odometry(1.0))  # after the spoofed frames: once it is in, they have been handled
        assert await until(lambda: len(rx.got) == 2)
        assert [m.get_type() for m in rx.got] == ["HEARTBEAT", "ODOMETRY"] and rx.got[1].x == 1.0
        assert link.stats.rx_foreign_address == 4
        assert link.peer == link.locked_peer == vehicle.address
        assert link.stats.rx_messages == 2 and link.stats.peer_moves == 0 and rx.said == []
        await link.close()

    run(main())


def test_replies_after_the_lock_go_to_the_vehicle_only(sockets: list[_Vehicle]) -> None:
    async def main() -> None:
        link, rx, vehicle = await _locked(sockets)
        spoofer = _Vehicle()
        gcs = _Vehicle(ids=(255, 190))
        sockets.extend([spoofer, gcs])
        spoofer.send(link, _autopilot_heartbeat(custom_mode=7))
        gcs.send(link, heartbeat())
        assert await until(lambda: link.stats.rx_foreign_address == 1 and len(rx.got) == 2)
        for i in range(3):
            link.send(mavlink2.MAVLink_attitude_message(i, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        assert await until(lambda: vehicle.inbox(3))
        assert [m.time_boot_ms for m in vehicle.got] == [0, 1, 2]
        # loopback delivers a datagram into the receiving socket at sendto(): anything sent elsewhere is there
        assert spoofer.received() == [] and gcs.received() == []
        await link.close()

    run(main())


def test_other_systems_from_other_addresses_are_delivered_without_moving_the_peer(
        sockets: list[_Vehicle]) -> None:
    async def main() -> None:
        link, rx, vehicle = await _locked(sockets)
        gcs = _Vehicle(ids=(255, 190))
        sockets.append(gcs)
        gcs.send(link, heartbeat(custom_mode=3))
        assert await until(lambda: len(rx.got) == 2)
        assert rx.got[1].get_srcSystem() == 255 and rx.sources[1] == gcs.address
        assert link.peer == vehicle.address and link.stats.rx_foreign_address == 0
        await link.close()

    run(main())


def test_before_the_lock_the_last_talker_is_the_peer_and_nothing_is_rejected(sockets: list[_Vehicle]) -> None:
    async def main() -> None:
        rx = _Receiver(silence_s=None)  # never locks: discovery as before any heartbeat is accepted
        link = await open_link("udpin://127.0.0.1:0", on_message=rx)
        first, second = _Vehicle(), _Vehicle()
        sockets.extend([first, second])
        first.send(link, _odometry(1.0))
        assert await until(lambda: len(rx.got) == 1)
        assert link.peer == first.address
        second.send(link, _odometry(2.0))
        second.send(link, _ack())
        assert await until(lambda: len(rx.got) == 3)
        assert link.peer == second.address and link.locked_peer is None
        stats = link.stats.as_dict()
        assert stats["rx_messages"] == 3 and all(stats[k] == 0 for k in REJECTIONS), stats
        await link.close()

    run(main())


def test_vehicle_moves_to_a_new_address_after_the_silence_with_a_log_line(sockets: list[_Vehicle]) -> None:
    async def main() -> None:
        link, rx, old = await _locked(sockets, silence_s=0.2)
        await asyncio.sleep(0.5)  # the locked address says nothing for longer than the silence
        new = _Vehicle()
        other_component = _Vehicle(ids=(1, 50))
        sockets.extend([new, other_component])
        new.send(link, _odometry(5.0))  # not a heartbeat: does not move the lock
        other_component.send(link, _autopilot_heartbeat())  # not the locked component: nor does this
        assert await until(lambda: link.stats.rx_foreign_address == 2)
        assert link.peer == old.address
        new.send(link, _autopilot_heartbeat(custom_mode=1))
        assert await until(lambda: link.stats.peer_moves == 1)
        assert link.peer == link.locked_peer == new.address
        assert rx.got[-1].get_type() == "HEARTBEAT" and rx.got[-1].custom_mode == 1
        assert len(rx.said) == 1
        line = rx.said[0]
        assert "moved" in line and f"{old.address[1]}" in line and f"{new.address[1]}" in line and "\n" not in line
        old.send(link, _autopilot_heartbeat(custom_mode=2))  # the old address is now the foreign one
        assert await until(lambda: link.stats.rx_foreign_address == 3)
        link.send(heartbeat())
        assert await until(lambda: new.inbox(1))
        assert old.received() == []
        await link.close()

    run(main())


def test_vehicle_does_not_move_while_its_address_keeps_talking(sockets: list[_Vehicle]) -> None:
    async def main() -> None:
        link, rx, vehicle = await _locked(sockets, silence_s=30.0)
        await asyncio.sleep(0.3)
        other = _Vehicle()
        sockets.append(other)
        for i in range(5):
            other.send(link, _autopilot_heartbeat(custom_mode=i))
            vehicle.send(link, _odometry(float(i)))
        assert await until(lambda: len(rx.got) == 6 and link.stats.rx_foreign_address == 5)
        assert link.peer == vehicle.address and link.stats.peer_moves == 0 and rx.said == []
        await link.close()

    run(main())


def test_lock_peer_outside_on_message_is_refused() -> None:
    async def main() -> None:
        link = await open_link("udpin://127.0.0.1:0")
        with pytest.raises(RuntimeError, match="on_message"):
            link.lock_peer(1.0)
        with pytest.raises(ValueError, match="silence_s"):
            link.lock_peer(float("nan"))
        await link.close()

    run(main())


def test_lock_peer_on_a_tcp_link_changes_nothing() -> None:
    async def main() -> None:
        rx = _Receiver(silence_s=1.0)
        server = await open_link("tcpin://127.0.0.1:0", on_message=rx)
        client = await open_link(f"tcp://127.0.0.1:{server.local_address[1]}", system_id=1, component_id=1)
        assert await client.wait_peer(5.0)
        client.send(_autopilot_heartbeat())
        client.send(_odometry(1.0))
        assert await until(lambda: len(rx.got) == 2)
        assert server.locked_peer is None and rx.sources == [None, None]
        assert server.stats.rx_foreign_address == 0
        await client.close()
        await server.close()

    run(main())


def test_lock_on_a_fixed_udpout_link_filters_but_keeps_its_remote(sockets: list[_Vehicle]) -> None:
    async def main() -> None:
        vehicle, spoofer = _Vehicle(), _Vehicle()
        sockets.extend([vehicle, spoofer])
        rx = _Receiver(silence_s=30.0)
        link = await open_link(f"udpout://127.0.0.1:{vehicle.address[1]}", on_message=rx)
        vehicle.send(link, _autopilot_heartbeat())
        assert await until(lambda: link.locked_peer == vehicle.address)
        spoofer.send(link, _autopilot_heartbeat(custom_mode=AUTO_LAND_MODE))
        assert await until(lambda: link.stats.rx_foreign_address == 1)
        assert len(rx.got) == 1 and link.peer == vehicle.address
        await link.close()

    run(main())


def test_a_datagram_hook_that_raises_leaves_the_datagram_to_the_decoded_path(sockets: list[_Vehicle]) -> None:
    """An exception in the fast path (``set_on_datagram``) is counted and the datagram is decoded and delivered to
    ``on_message`` as if no hook were set: nothing is dropped because the fast path failed."""
    async def main() -> None:
        link, rx, vehicle = await _locked(sockets)

        def broken(data: bytes, _link: Link) -> bool:
            raise OverflowError("a fast path that fails")

        link.set_on_datagram(broken)
        vehicle.send(link, _odometry(1.5))
        assert await until(lambda: any(m.get_type() == "ODOMETRY" for m in rx.got))
        odometry = [m for m in rx.got if m.get_type() == "ODOMETRY"]
        assert len(odometry) == 1 and odometry[0].x == 1.5
        assert link.stats.rx_callback_errors == 1
        await link.close()

    run(main())
