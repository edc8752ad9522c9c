"""A minimal asyncio MAVLink ground station over UDP for the emulator's socket tests."""

from __future__ import annotations

import asyncio
import contextlib

from pymavlink.dialects.v20 import common as mav


class UdpGcs(asyncio.DatagramProtocol):
    """Sends encoded messages (or raw bytes) to the emulator and queues what it decodes."""

    def __init__(self) -> None:
        self.mav = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.inbox: asyncio.Queue[mav.MAVLink_message] = asyncio.Queue()
        self.transport: asyncio.DatagramTransport | None = None
        self.remote: tuple[str, int] | None = None

    @classmethod
    async def open(cls, remote: tuple[str, int] | None = None, local_port: int = 0) -> UdpGcs:
        loop = asyncio.get_running_loop()
        _, proto = await loop.create_datagram_endpoint(cls, local_addr=("127.0.0.1", local_port))
        proto.remote = remote
        return proto

    @property
    def port(self) -> int:
        return self.transport.get_extra_info("sockname")[1]

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        if self.remote is None:
            self.remote = addr
        for m in self.mav.parse_buffer(data) or []:
            if m.get_type() != "BAD_DATA":
                self.inbox.put_nowait(m)

    def send(self, msg: mav.MAVLink_message) -> None:
        # pack() does not advance the sequence number (pymavlink's send() does): without it two equal setpoints
        # would be byte-identical frames, which the lockstep clock takes for one duplicated datagram.
        self.transport.sendto(msg.pack(self.mav), self.remote)
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_bytes(self, data: bytes) -> None:
        self.transport.sendto(data, self.remote)

    async def recv(self, kind: str, timeout_s: float = 10.0, where=lambda m: True) -> mav.MAVLink_message:
        async def _get():
            while True:
                m = await self.inbox.get()
                if m.get_type() == kind and where(m):
                    return m
        return await asyncio.wait_for(_get(), timeout_s)

    def drain(self) -> list[mav.MAVLink_message]:
        out = []
        with contextlib.suppress(asyncio.QueueEmpty):
            while True:
                out.append(self.inbox.get_nowait())
        return out

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
