"""The benches' PX4-looking peers build their ODOMETRY stream from the service's reference (no sockets here)."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from bench.bench_load import Peer


class _Transport:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def sendto(self, data: bytes, dest: object) -> None:
        self.sent.append(data)


def test_the_load_peer_streams_odometry_along_the_reference_after_the_offboard_switch() -> None:
    peer = Peer(("127.0.0.1", 9))
    transport = _Transport()
    peer.transport = transport  # type: ignore[assignment]
    peer.offboard_k = 0
    peer.tick(5000, flood=False)  # 5 s into the reference
    parser = mavlink2.MAVLink(None)
    (msg,) = [parser.parse_char(b) for b in transport.sent]
    assert msg.get_type() == "ODOMETRY" and msg.time_usec == 5_000_000
    p = peer.reference.sample(5.0)[0]
    assert abs(msg.x - p[0]) < 1e-4 and abs(msg.y - p[1]) < 1e-4 and abs(msg.z + p[2]) < 1e-4  # float32 on the wire
