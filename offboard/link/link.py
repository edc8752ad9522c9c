"""The asyncio MAVLink link: one endpoint, pymavlink's codec, counters, .tlog and fault-injection hooks.

Everything runs in the event loop through callbacks of asyncio transports (or ``loop.add_reader`` for serial):
no blocking call, no polling loop. A send never raises into the caller: errors are counted and logged once.

Peer lock (UDP)
---------------
Until :meth:`Link.lock_peer` is called, a ``udpin`` link (and ``udpout`` with ``follow=1``) replies to whoever
sent the last valid frame: that is how a vehicle is discovered. ``lock_peer``, called from ``on_message`` for
the frame being dispatched (the vehicle's heartbeat), pins the link to that frame's source address and system
id: from then on replies go only there, and frames that claim that system id from any other address are
dropped (not delivered, not logged, counted in ``rx_foreign_address``). Frames of other systems from other
addresses (a ground station on the same port) are still delivered, so the receiver's own filter sees and
counts them, but they never move the destination. The lock moves to a new address only when a HEARTBEAT of the
locked system and component arrives from it after the locked address has been silent (no frame of the locked
system) for longer than the lock's ``silence_s`` (the vehicle restarted); the move is reported in one line.
This is not authentication: unsigned MAVLink cannot tell a genuine frame from a forged one, and a sender that
talks first or on the vehicle's own address is believed. MAVLink 2 signing is the protection against that.
On stream transports (tcp, tcpin, serial) there is a single peer already and ``lock_peer`` does nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import os
import termios
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from offboard.link.codec import CodecStats, FrameParser, encode, encode_set_attitude_target, new_codec
from offboard.link.endpoint import Endpoint, parse_endpoint
from offboard.link.tlog import TlogWriter

_log = logging.getLogger("offboard.link")

Message = mavlink2.MAVLink_message
OnMessage = Callable[[Message, "Link"], None]
OnDatagram = Callable[[bytes, "Link"], bool]
Filter = Callable[[bytes], Iterable[tuple[float, bytes]]]
Address = Any  # (host, port) for sockets, device path for serial
Say = Callable[[str], None]

_WARN_PERIOD_S = 5.0
_TCP_BACKOFF_MIN_S = 0.1
_TCP_BACKOFF_MAX_S = 2.0
_SERIAL_TX_LIMIT_BYTES = 1 << 16


class LinkError(OSError):
    """The link could not be opened (bad endpoint, port in use, missing device); ``str()`` is one line."""


@dataclass
class LinkStats(CodecStats):
    """The codec's counters (:class:`offboard.link.codec.CodecStats`) and those of the peer lock. Every frame
    the link rejects lands in exactly one ``rx_*`` counter."""

    rx_foreign_address: int = 0   # frames claiming the locked vehicle's system id from another address (dropped)
    peer_moves: int = 0           # times the lock moved to a new address after the locked one fell silent


@dataclass
class _PeerLock:
    """The vehicle a UDP link is pinned to (see the module docstring)."""

    address: Address
    system_id: int
    component_id: int
    silence_s: float
    heard_at_s: float  # loop time of the last frame of ``system_id`` from ``address``
    say: Say | None


class Link:
    """A MAVLink connection over one endpoint. Create it with :func:`open_link`.

    Attributes
    ----------
    endpoint
        The parsed endpoint.
    stats
        :class:`LinkStats` counters.
    mav
        The pymavlink codec (our ids, sequence number, signing state).
    """

    def __init__(self, endpoint: Endpoint, *, system_id: int, component_id: int, on_message: OnMessage | None,
                 signing_key: bytes | None, tlog_path: str | Path | None, tx_filter: Filter | None,
                 rx_filter: Filter | None) -> None:
        self.endpoint = endpoint
        self.stats = LinkStats()
        self.mav = new_codec(system_id, component_id, signing_key)
        self._parser = FrameParser(self.mav, self.stats)
        self._on_message = on_message
        self._tx_filter = tx_filter
        self._rx_filter = rx_filter
        self._loop = asyncio.get_running_loop()
        self._tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        self._closed = False
        self._warned_at: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._source: Address | None = None  # sender of the message being dispatched (UDP), else None
        self._received_s = 0.0  # perf_counter() at the receipt of the data being dispatched
        self._tlog_pending: list[tuple[bytes, float]] = []  # frames sent during a dispatch, logged after it
        self._dispatching: Message | bytes | None = None
        self._on_datagram: OnDatagram | None = None
        self._lock: _PeerLock | None = None
        self._io: _Io = _make_io(endpoint, self)

    # ------------------------------------------------------------------------------------------ public API

    @property
    def peer(self) -> Address | None:
        """The current remote address (or serial device), None while nobody is known or connected."""
        return self._io.peer

    @property
    def local_address(self) -> Address | None:
        """The bound local address (useful after binding port 0)."""
        return self._io.local_address

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def source(self) -> Address | None:
        """The sender's address of the message being dispatched to ``on_message`` (UDP), None otherwise."""
        return self._source

    @property
    def received_s(self) -> float:
        """``time.perf_counter()`` when the datagram (or stream chunk) of the message being dispatched to
        ``on_message`` was received from the socket (for a chunk the rx filter delayed: when it was released)."""
        return self._received_s

    @property
    def locked_peer(self) -> Address | None:
        """The address the link is locked to (:meth:`lock_peer`), None before the lock or on stream links."""
        return None if self._lock is None else self._lock.address

    def lock_peer(self, silence_s: float, say: Say | None = None) -> None:
        """Talk only to the sender of the message being dispatched, and ignore its system id from elsewhere.

        Call it from ``on_message`` for the target vehicle's heartbeat. On UDP, the link locks to that frame's
        source address, system and component id: replies go only to that address (on ``udpin`` and
        ``udpout`` with ``follow=1``; a fixed ``udpout`` remote stays as it is), and frames claiming that
        system id from any other address are dropped and counted in ``stats.rx_foreign_address``. Calling it
        again for the locked vehicle only updates ``silence_s`` and ``say``. On tcp, tcpin and serial links
        (a single peer) it does nothing.

        Parameters
        ----------
        silence_s
            The vehicle may move to a new address (its HEARTBEAT from there is accepted, and the lock follows)
            only after the locked address has sent nothing of its system for longer than this (a restart).
        say
            Receives the one-line report of such a move (default: a warning on the ``offboard.link`` logger).

        Raises
        ------
        RuntimeError
            Called on a UDP link outside ``on_message``.
        ValueError
            ``silence_s`` is negative or not finite.
        """
        if not (0.0 <= silence_s < float("inf")):
            raise ValueError(f"silence_s must be a finite number >= 0, got {silence_s!r}")
        if not isinstance(self._io, _UdpIo):
            return
        msg, addr = self._dispatching, self._source
        if msg is None or addr is None:
            raise RuntimeError("lock_peer() locks to the sender of a message: call it from on_message")
        now = self._loop.time()
        lock = self._lock
        system_id, component_id = msg.get_srcSystem(), msg.get_srcComponent()
        if lock is not None and (lock.address, lock.system_id, lock.component_id) == (addr, system_id,
                                                                                     component_id):
            lock.silence_s, lock.say, lock.heard_at_s = silence_s, say, now
            return
        self._lock = _PeerLock(addr, system_id, component_id, silence_s, now, say)
        self._io.follow_lock(addr)

    def set_on_message(self, on_message: OnMessage | None) -> None:
        """Replace the receive callback."""
        self._on_message = on_message

    def set_on_datagram(self, on_datagram: OnDatagram | None) -> None:
        """A hook that may answer a datagram whole before it is decoded: ``on_datagram(data, link)`` returns True
        when it took the datagram (then it is counted as one received message and logged, not decoded or
        dispatched to ``on_message``), False to leave it to the parser; a hook that raises is counted
        (``rx_callback_errors``) and leaves it to the parser too. Called only on UDP links locked to a peer,
        for datagrams from that peer, while the parser would take them whole (unsigned, no partial frame)."""
        self._on_datagram = on_datagram

    def send_frame(self, buf: bytes) -> None:
        """Send a frame already encoded with this link's ids and sequence number (counted, logged; never raises)."""
        if not self._closed:
            self._send_frame(buf)

    def send(self, msg: Message) -> None:
        """Encode ``msg`` with our ids and sequence number and send it to the current peer (never raises)."""
        if self._closed:
            return
        try:
            buf = encode(self.mav, msg)
        except Exception as exc:  # a field out of its type's range: struct.error, OverflowError, ...
            self.stats.tx_errors += 1
            self._warn("encode", f"cannot encode {msg.get_type()}: {exc}")
            return
        self._send_frame(buf)

    def send_set_attitude_target(self, time_boot_ms: int, target_system: int, target_component: int, type_mask: int,
                                 q: list[float], body_roll_rate: float, body_pitch_rate: float, body_yaw_rate: float,
                                 thrust: float) -> None:
        """``send(MAVLink_set_attitude_target_message(<the same arguments>))``: the same frame on the wire, in the
        counters and in the tlog. On a link that does not sign, the frame is packed from the numbers without
        building the message (``offboard.link.codec.encode_set_attitude_target``). Never raises."""
        if self._closed:
            return
        try:
            buf = encode_set_attitude_target(self.mav, time_boot_ms, target_system, target_component, type_mask, q,
                                             body_roll_rate, body_pitch_rate, body_yaw_rate, thrust)
        except Exception as exc:  # a field out of its type's range: struct.error, OverflowError, ...
            self.stats.tx_errors += 1
            self._warn("encode", f"cannot encode SET_ATTITUDE_TARGET: {exc}")
            return
        if buf is None:  # a signing link: pymavlink's encoder
            self.send(mavlink2.MAVLink_set_attitude_target_message(
                time_boot_ms, target_system, target_component, type_mask, q, body_roll_rate, body_pitch_rate,
                body_yaw_rate, thrust))
            return
        self._send_frame(buf)

    def _send_frame(self, buf: bytes) -> None:
        """An encoded frame: counted, sent, then logged."""
        self.stats.tx_messages += 1
        self._transmit(buf)
        if self._tlog is not None:  # after the socket: the log is not on the latency path
            if self._dispatching is not None:  # logged after the received frame that caused it, in order
                self._tlog_pending.append((buf, time.time()))
            else:
                self._tlog.write(buf)

    def send_bytes(self, data: bytes) -> None:
        """Send raw bytes (fuzz tests, forwarding) through the tx filter to the peer (never raises)."""
        if not self._closed:
            self._transmit(bytes(data))

    async def wait_peer(self, timeout_s: float) -> bool:
        """Wait until a peer is known or connected; False on timeout."""
        deadline = self._loop.time() + timeout_s
        while self._io.peer is None and not self._closed:
            if self._loop.time() >= deadline:
                return False
            await self._io.peer_changed(deadline - self._loop.time())
        return self._io.peer is not None

    async def close(self) -> None:
        """Close the transport and flush and close the tlog (idempotent)."""
        if self._closed:
            return
        self._closed = True
        await self._io.close()
        if self._tlog is not None:
            self._tlog.close()

    # ------------------------------------------------------------------------------------------ transmit

    def _transmit(self, data: bytes) -> None:
        if self._tx_filter is None:
            self._write(data)
            return
        try:
            chunks = list(self._tx_filter(data))
        except Exception as exc:
            self.stats.tx_errors += 1
            self._warn("tx_filter", f"tx filter failed: {exc!r}")
            return
        for delay_s, chunk in chunks:
            if delay_s <= 0.0:
                self._write(chunk)
            else:
                self._loop.call_later(delay_s, self._write, chunk)

    def _write(self, data: bytes) -> None:
        if self._closed:
            return
        try:
            sent = self._io.write(data)
        except OSError as exc:
            self._tx_error(exc)
            return
        if sent:
            self.stats.tx_bytes += len(data)
        else:
            self.stats.tx_no_peer += 1

    def _tx_error(self, exc: BaseException) -> None:
        self.stats.tx_errors += 1
        self._warn("tx", f"send failed: {exc}")

    # ------------------------------------------------------------------------------------------ receive

    def _on_data(self, data: bytes, addr: Address | None, datagram: bool, received_s: float | None = None) -> None:
        if self._rx_filter is None:
            self._parse(data, addr, datagram, time.perf_counter() if received_s is None else received_s)
            return
        try:
            chunks = list(self._rx_filter(data))
        except Exception as exc:
            self._warn("rx_filter", f"rx filter failed: {exc!r}")
            return
        for delay_s, chunk in chunks:
            if delay_s <= 0.0:
                self._parse(chunk, addr, datagram, time.perf_counter() if received_s is None else received_s)
            else:
                self._loop.call_later(delay_s, self._parse, chunk, addr, datagram)

    def _parse(self, data: bytes, addr: Address | None, datagram: bool, received_s: float | None = None) -> None:
        if self._closed:
            return
        self._received_s = time.perf_counter() if received_s is None else received_s
        lock = self._lock
        if (self._on_datagram is not None and datagram and lock is not None and addr == lock.address
                and self._parser.takes_whole_datagrams() and self._hook(data, lock)):
            return
        msgs = self._parser.feed_datagram(data) if datagram else self._parser.feed(data)
        if not msgs:
            return
        if addr is not None and self._lock is None:
            self._io.saw_peer(addr)
        now = time.time()
        stats = self.stats
        tlog = self._tlog
        for m in msgs:
            lock = self._lock  # may be set by the callback of an earlier message of this datagram
            if lock is not None and addr is not None and m.get_srcSystem() == lock.system_id:
                if addr == lock.address:
                    lock.heard_at_s = self._loop.time()
                elif not self._moved(lock, m, addr):
                    stats.rx_foreign_address += 1
                    continue
            m._timestamp = now
            stats.rx_messages += 1
            callback = self._on_message
            if callback is not None:
                self._source, self._dispatching = addr, m
                try:
                    callback(m, self)
                except Exception:
                    stats.rx_callback_errors += 1
                    if self._may_warn("callback"):
                        _log.exception("%s: on_message raised on %s", self.endpoint.url, m.get_type())
                finally:
                    self._source = self._dispatching = None
            if tlog is not None:  # after the callback: the log is not on the path from a state to its answer
                tlog.write(m.get_msgbuf(), now)
                for frame, t in self._tlog_pending:
                    tlog.write(frame, t)
                self._tlog_pending.clear()

    def _hook(self, data: bytes, lock: _PeerLock) -> bool:
        """``data`` offered to the datagram hook; when it takes it, the bookkeeping of one received message."""
        assert self._on_datagram is not None
        now = time.time()
        self._dispatching = data  # frames sent meanwhile are logged after the one received
        try:
            if not self._on_datagram(data, self):
                return False
        except Exception:  # counted, and the datagram goes to the parser as if there were no hook: never dropped
            self.stats.rx_callback_errors += 1
            if self._may_warn("callback"):
                _log.exception("%s: on_datagram raised; the datagram is decoded instead", self.endpoint.url)
            return False
        finally:
            self._dispatching = None
        lock.heard_at_s = self._loop.time()
        self._parser.count_datagram(len(data))
        self.stats.rx_messages += 1
        tlog = self._tlog
        if tlog is not None:
            tlog.write(data, now)
            for frame, t in self._tlog_pending:
                tlog.write(frame, t)
            self._tlog_pending.clear()
        return True

    def _moved(self, lock: _PeerLock, msg: Message, addr: Address) -> bool:
        """``msg`` claims the locked system from ``addr``, another address: move the lock there when it is the
        locked vehicle's HEARTBEAT and the locked address has been silent long enough (True), else False."""
        now = self._loop.time()
        silent_s = now - lock.heard_at_s
        if (msg.get_msgId() != mavlink2.MAVLINK_MSG_ID_HEARTBEAT or msg.get_srcComponent() != lock.component_id
                or silent_s <= lock.silence_s):
            return False
        old = lock.address
        lock.address, lock.heard_at_s = addr, now
        self.stats.peer_moves += 1
        self._io.follow_lock(addr)
        text = (f"{self.endpoint.url}: vehicle {lock.system_id}:{lock.component_id} moved from {_show(old)} to "
                f"{_show(addr)} after {silent_s:.1f} s of silence (more than {lock.silence_s:g} s)")
        if lock.say is not None:
            lock.say(text)
        else:
            _log.warning("%s", text)
        return True

    def _reset_stream(self) -> None:
        self._parser.reset()

    # ------------------------------------------------------------------------------------------ logging

    def _may_warn(self, key: str) -> bool:
        now = time.monotonic()
        last = self._warned_at.get(key)
        if last is not None and now - last < _WARN_PERIOD_S:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return False
        self._warned_at[key] = now
        return True

    def _warn(self, key: str, text: str) -> None:
        if self._may_warn(key):
            more = self._suppressed.pop(key, 0)
            suffix = f" ({more} more since last report)" if more else ""
            _log.warning("%s: %s%s", self.endpoint.url, text, suffix)


# ---------------------------------------------------------------------------------------------- transports


class _Io:
    """What :class:`Link` needs of a transport."""

    peer: Address | None = None
    local_address: Address | None = None

    def __init__(self, link: Link) -> None:
        self.link = link
        self._peer_event = asyncio.Event()

    async def open(self) -> None:
        raise NotImplementedError

    def write(self, data: bytes) -> bool:
        """Send ``data``; False when there is nobody to send to. May raise OSError."""
        raise NotImplementedError

    def saw_peer(self, addr: Address) -> None:
        """A valid message arrived from ``addr`` (the link is not locked)."""

    def follow_lock(self, addr: Address) -> None:
        """The link locked (or moved its lock) to ``addr``."""

    def _set_peer(self, addr: Address | None) -> None:
        if addr != self.peer:
            self.peer = addr
            if addr is not None:
                self.link.stats.connections += 1
            self._peer_event.set()
            self._peer_event = asyncio.Event()

    async def peer_changed(self, timeout_s: float) -> None:
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(self._peer_event.wait(), max(0.0, timeout_s))

    async def close(self) -> None:
        raise NotImplementedError


class _UdpIo(_Io, asyncio.DatagramProtocol):
    """udpin (reply to whoever sent last, or to the locked peer) and udpout (fixed remote, or follow the talker
    or the locked peer)."""

    def __init__(self, link: Link, endpoint: Endpoint) -> None:
        _Io.__init__(self, link)
        self.endpoint = endpoint
        self.transport: asyncio.DatagramTransport | None = None
        if endpoint.scheme == "udpout":
            self.peer = (endpoint.host, endpoint.port)

    async def open(self) -> None:
        ep = self.endpoint
        if ep.scheme == "udpin":
            local = (ep.host, ep.port)
        else:
            local = (ep.local_host or "0.0.0.0", ep.local_port or 0)
        loop = asyncio.get_running_loop()
        try:
            transport, _ = await loop.create_datagram_endpoint(lambda: self, local_addr=local)
        except OSError as exc:
            raise LinkError(f"{ep.url}: cannot bind {local[0]}:{local[1]} ({exc.strerror or exc})") from None
        self.transport = transport  # type: ignore[assignment]
        self.local_address = transport.get_extra_info("sockname")

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.link._on_data(data, addr, True, time.perf_counter())

    def error_received(self, exc: Exception) -> None:
        self.link._tx_error(exc)

    def saw_peer(self, addr: Address) -> None:
        if self.endpoint.scheme == "udpin" or self.endpoint.follow:
            self._set_peer(addr)

    def follow_lock(self, addr: Address) -> None:
        self.saw_peer(addr)

    def write(self, data: bytes) -> bool:
        if self.peer is None or self.transport is None or self.transport.is_closing():
            return False
        self.transport.sendto(data, self.peer)
        return True

    async def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
            await asyncio.sleep(0)


class _StreamProtocol(asyncio.Protocol):
    """One TCP connection feeding a link."""

    def __init__(self, owner: _StreamIo) -> None:
        self.owner = owner
        self.transport: asyncio.Transport | None = None
        self.lost: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        self.owner.connected(self)

    def data_received(self, data: bytes) -> None:
        if self.owner.active is self:
            self.owner.link._on_data(data, None, False)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.lost.done():
            self.lost.set_result(None)
        self.owner.disconnected(self, exc)


class _StreamIo(_Io):
    """A TCP end: at most one active connection at a time, which all writes go to."""

    def __init__(self, link: Link, endpoint: Endpoint) -> None:
        super().__init__(link)
        self.endpoint = endpoint
        self.active: _StreamProtocol | None = None

    def write(self, data: bytes) -> bool:
        proto = self.active
        if proto is None or proto.transport is None or proto.transport.is_closing():
            return False
        proto.transport.write(data)
        return True



class _TcpClientIo(_StreamIo):
    """tcp://HOST:PORT — connect, and reconnect with exponential backoff when the connection drops."""

    def __init__(self, link: Link, endpoint: Endpoint) -> None:
        super().__init__(link, endpoint)
        self._task: asyncio.Task[None] | None = None

    async def open(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self._run())

    async def _run(self) -> None:
        ep = self.endpoint
        loop = asyncio.get_running_loop()
        backoff = _TCP_BACKOFF_MIN_S
        while True:
            try:
                _, proto = await loop.create_connection(lambda: _StreamProtocol(self), ep.host, ep.port)
            except OSError as exc:
                self.link._warn("connect", f"cannot connect ({exc.strerror or exc}); retrying every "
                                           f"{_TCP_BACKOFF_MAX_S:g} s at most")
                await asyncio.sleep(backoff)
                backoff = min(2.0 * backoff, _TCP_BACKOFF_MAX_S)
                continue
            backoff = _TCP_BACKOFF_MIN_S
            await proto.lost
            await asyncio.sleep(_TCP_BACKOFF_MIN_S)

    def connected(self, proto: _StreamProtocol) -> None:
        self.active = proto
        self.link._reset_stream()
        assert proto.transport is not None
        self._set_peer(proto.transport.get_extra_info("peername"))
        self.local_address = proto.transport.get_extra_info("sockname")

    def disconnected(self, proto: _StreamProtocol, exc: Exception | None) -> None:
        if self.active is proto:
            self.active = None
            self._set_peer(None)
            if not self.link.closed:
                self.link._warn("disconnect", f"connection lost ({exc or 'closed by peer'}); reconnecting")

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        if self.active is not None and self.active.transport is not None:
            self.active.transport.close()
            await asyncio.sleep(0)


class _TcpServerIo(_StreamIo):
    """tcpin://HOST:PORT — listen; one client at a time (a second one is closed at once)."""

    def __init__(self, link: Link, endpoint: Endpoint) -> None:
        super().__init__(link, endpoint)
        self.server: asyncio.AbstractServer | None = None
        self.refused_clients = 0

    async def open(self) -> None:
        ep = self.endpoint
        try:
            self.server = await asyncio.get_running_loop().create_server(
                lambda: _StreamProtocol(self), ep.host, ep.port)
        except OSError as exc:
            raise LinkError(f"{ep.url}: cannot listen ({exc.strerror or exc})") from None
        self.local_address = self.server.sockets[0].getsockname()

    def connected(self, proto: _StreamProtocol) -> None:
        assert proto.transport is not None
        if self.active is not None:
            self.refused_clients += 1
            self.link._warn("second_client", "a second client connected; closed it (one client at a time)")
            proto.transport.close()
            return
        self.active = proto
        self.link._reset_stream()
        self._set_peer(proto.transport.get_extra_info("peername"))

    def disconnected(self, proto: _StreamProtocol, exc: Exception | None) -> None:
        if self.active is proto:
            self.active = None
            self._set_peer(None)

    async def close(self) -> None:
        if self.active is not None and self.active.transport is not None:
            self.active.transport.close()
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()


class _SerialIo(_Io):
    """serial://DEVICE?baud=N — raw termios on a non-blocking fd, read through ``loop.add_reader``."""

    def __init__(self, link: Link, endpoint: Endpoint) -> None:
        super().__init__(link)
        self.endpoint = endpoint
        self.fd: int | None = None
        self._out = bytearray()
        self._loop = asyncio.get_running_loop()

    async def open(self) -> None:
        ep = self.endpoint
        speed = getattr(termios, f"B{ep.baud}", None)
        if speed is None:
            raise LinkError(f"{ep.url}: unsupported baud rate {ep.baud}")
        try:
            fd = os.open(ep.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise LinkError(f"{ep.url}: cannot open {ep.device} ({exc.strerror or exc})") from None
        try:
            _configure_raw(fd, speed)
        except termios.error as exc:
            os.close(fd)
            raise LinkError(f"{ep.url}: {ep.device} is not a serial port ({exc.args[-1]})") from None
        self.fd = fd
        self.local_address = ep.device
        self._set_peer(ep.device)
        self._loop.add_reader(fd, self._readable)

    def _readable(self) -> None:
        assert self.fd is not None
        try:
            data = os.read(self.fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._fail(exc)
            return
        if data:
            self.link._on_data(data, None, False)

    def _fail(self, exc: OSError) -> None:
        if self.fd is not None:
            self._loop.remove_reader(self.fd)
            self._loop.remove_writer(self.fd)
        self._set_peer(None)
        self.link._warn("serial", f"device error ({exc.strerror or exc}); link down")

    def write(self, data: bytes) -> bool:
        if self.fd is None or self.peer is None:
            return False
        if self._out:
            if len(self._out) + len(data) > _SERIAL_TX_LIMIT_BYTES:
                raise OSError(errno.ENOBUFS, "serial transmit buffer full, frame dropped")
            self._out += data
            return True
        try:
            n = os.write(self.fd, data)
        except (BlockingIOError, InterruptedError):
            n = 0
        if n < len(data):
            self._out += data[n:]
            self._loop.add_writer(self.fd, self._writable)
        return True

    def _writable(self) -> None:
        assert self.fd is not None
        try:
            n = os.write(self.fd, self._out)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._out.clear()
            self._fail(exc)
            return
        del self._out[:n]
        if not self._out:
            self._loop.remove_writer(self.fd)

    async def close(self) -> None:
        if self.fd is not None:
            self._loop.remove_reader(self.fd)
            self._loop.remove_writer(self.fd)
            os.close(self.fd)
            self.fd = None
            self._set_peer(None)


def _show(addr: Address) -> str:
    """``host:port`` of a socket address."""
    if isinstance(addr, tuple) and len(addr) >= 2:
        return f"{addr[0]}:{addr[1]}"
    return str(addr)


def _configure_raw(fd: int, speed: int) -> None:
    """8N1, raw, no flow control, at ``speed`` (a termios B* constant)."""
    iflag, oflag, cflag, lflag, _, _, cc = termios.tcgetattr(fd)
    iflag &= ~(termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP | termios.INLCR
               | termios.IGNCR | termios.ICRNL | termios.IXON | termios.IXOFF | termios.IXANY)
    oflag &= ~termios.OPOST
    lflag &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
    cflag &= ~(termios.CSIZE | termios.PARENB | termios.CSTOPB | getattr(termios, "CRTSCTS", 0))
    cflag |= termios.CS8 | termios.CREAD | termios.CLOCAL
    cc[termios.VMIN] = 1
    cc[termios.VTIME] = 0
    termios.tcsetattr(fd, termios.TCSANOW, [iflag, oflag, cflag, lflag, speed, speed, cc])


def _make_io(endpoint: Endpoint, link: Link) -> _Io:
    if endpoint.scheme in ("udpin", "udpout"):
        return _UdpIo(link, endpoint)
    if endpoint.scheme == "tcp":
        return _TcpClientIo(link, endpoint)
    if endpoint.scheme == "tcpin":
        return _TcpServerIo(link, endpoint)
    return _SerialIo(link, endpoint)


async def open_link(url: str | Endpoint, *, system_id: int = 1, component_id: int = 1,
                    on_message: OnMessage | None = None, signing_key: bytes | None = None,
                    tlog_path: str | Path | None = None, tx_filter: Filter | None = None,
                    rx_filter: Filter | None = None) -> Link:
    """Open a MAVLink link on ``url`` (see :mod:`offboard.link.endpoint`) in the running loop.

    Parameters
    ----------
    url
        Endpoint URL or parsed :class:`Endpoint`.
    system_id, component_id
        Our ids for what we send.
    on_message
        ``callback(msg, link)`` called in the loop for each valid received message.
    signing_key
        32-byte MAVLink 2 signing key: sign what we send and reject unsigned or badly signed frames.
    tlog_path
        Write every sent and received message to this .tlog; an existing file is replaced (one file per run).
    tx_filter, rx_filter
        ``f(data) -> iterable of (delay_s, bytes)`` applied to each outgoing / incoming datagram or chunk.

    Raises
    ------
    LinkError
        Bad URL, port in use, missing device (one-line message). A tcp:// peer that is not up yet is not an
        error: the link keeps retrying.
    """
    endpoint = parse_endpoint(url) if isinstance(url, str) else url
    try:
        if not (0 < system_id < 256 and 0 <= component_id < 256):
            raise ValueError(f"ids must be system 1..255, component 0..255, got {system_id}, {component_id}")
        link = Link(endpoint, system_id=system_id, component_id=component_id, on_message=on_message,
                    signing_key=signing_key, tlog_path=tlog_path, tx_filter=tx_filter, rx_filter=rx_filter)
    except (ValueError, OSError) as exc:
        raise LinkError(f"{endpoint.url}: {exc}") from None
    try:
        await link._io.open()
    except BaseException:
        if link._tlog is not None:
            link._tlog.close()
        raise
    return link
