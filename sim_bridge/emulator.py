"""The asyncio wrapper: a :class:`~sim_bridge.vehicle.Vehicle` on ``offboard.link`` sockets, with its own clock.

The vehicle owns virtual time: physics at its fixed step (``plant.dt_s``), state samples (ODOMETRY /
LOCAL_POSITION_NED) and telemetry at their intervals, PX4's timers (COM_OF_LOSS_T, auto-disarm, ...) all on
that clock. What comes in over the link takes effect when it arrives, on the same clock; a setpoint that is lost
leaves the last one in force. Link faults (``faults.uplink`` / ``faults.downlink``, :mod:`sim_bridge.fault_injection`)
are applied here, on the virtual clock: a delayed datagram is queued until virtual time reaches its arrival, so a
seeded fault run is reproducible.

Clocks
------
realtime
    Virtual time follows the wall clock times ``speed``. If the process falls behind by more than a second (a
    busy machine), the clock is re-anchored rather than running a burst of catch-up steps.
lockstep
    Virtual time advances by itself, as fast as the machine allows, and waits (in wall time) at each state sample
    it delivers on the offboard link for the controller's answer to that sample: a setpoint stamped with the
    sample's time (SET_ATTITUDE_TARGET.time_boot_ms, SET_ACTUATOR_CONTROL_TARGET.time_usec,
    SET_POSITION_TARGET_LOCAL_NED.time_boot_ms), or the fault injector's verdict that the sample or the answer
    was lost. The answer takes effect at the sample's delivery time + ``controller_latency_s`` + the uplink's
    delay. Without an answer within ``lockstep_timeout_s`` of wall time the vehicle goes on with the last setpoint
    (counted in ``clock.unanswered``). Everything else (commands, heartbeats, unstamped setpoints) takes effect
    at the virtual time it arrives. For a controller that answers every sample from the sample alone, the bytes
    the emulator sends are a function of the configuration and the seed (``Emulator.sent_digest``).

Ground station link
-------------------
Optionally (``gcs_link_url``) a second MAVLink link, as PX4 SITL's on UDP 14550: its own streams (PX4's
``normal`` mode rates, changed by SET_MESSAGE_INTERVAL on that link only), the vehicle's heartbeats and status
texts, command replies to whoever asked. No fault injection, no lockstep waits on it.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import heapq
import itertools
import logging
import struct
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mav

from offboard.link import Link, open_link
from sim_bridge.config import LINK_MODE_STREAMS_HZ, SimConfig, load_sim_config
from sim_bridge.fault_injection import DOWNLINK, LOOP, OTHER, UPLINK, FaultInjector
from sim_bridge.plants import TrueState
from sim_bridge.streams import Streams
from sim_bridge.vehicle import Message, PhysicsDivergedError, Vehicle

log = logging.getLogger("sim_bridge")

# PX4 SITL's offboard link: send to 127.0.0.1:14540 from local port 14580, answer whoever talks to it.
DEFAULT_LINK_URL = "udpout://127.0.0.1:14540?local=0.0.0.0:14580&follow=1"
# PX4 SITL's ground station link: QGroundControl listens on 14550 (the local port here is any free one).
DEFAULT_GCS_LINK_URL = "udpout://127.0.0.1:14550?local=0.0.0.0:0&follow=1"
_MAX_CATCH_UP_S = 1.0
_EPS_S = 1e-9
_YIELD_EVERY_STEPS = 50      # lockstep: steps run without a wait before the event loop gets a turn (I/O)
_SAMPLE_MEMORY = 256         # lockstep: delivered samples remembered for matching late answers
_CLOCK_RESOLUTION_S = time.get_clock_info("monotonic").resolution  # asyncio's tolerance on a due timer

_ID_ODOMETRY = mav.MAVLINK_MSG_ID_ODOMETRY
_ID_LPN = mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_ID_ATT = mav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
_ID_POS = mav.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
_ID_ACT = mav.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET
_ID_HEARTBEAT = mav.MAVLINK_MSG_ID_HEARTBEAT
_ID_STATUSTEXT = mav.MAVLINK_MSG_ID_STATUSTEXT
_SAMPLE_IDS = {_ID_ODOMETRY: "ODOMETRY", _ID_LPN: "LOCAL_POSITION_NED"}
_BROADCAST_IDS = (_ID_HEARTBEAT, _ID_STATUSTEXT)  # what every link gets, whichever link caused it
# event kinds on the virtual-time queue
_RX, _TX = 0, 1


def sample_stamp_ms(msg: Message) -> int | None:
    """The vehicle time (ms) a state sample is stamped with: ODOMETRY.time_usec, LOCAL_POSITION_NED.time_boot_ms."""
    mid = msg.get_msgId()
    if mid == _ID_ODOMETRY:
        return round(msg.time_usec / 1000)
    if mid == _ID_LPN:
        return int(msg.time_boot_ms)
    return None


def answer_stamp_ms(msg: Message) -> int | None:
    """The sample time (ms) a setpoint answers, as the service stamps it (None for other messages)."""
    mid = msg.get_msgId()
    if mid == _ID_ATT or mid == _ID_POS:
        return int(msg.time_boot_ms)
    if mid == _ID_ACT:
        return round(msg.time_usec / 1000)
    return None


def answer_stamps_in_frames(data: bytes) -> list[int]:
    """The sample times (ms) the setpoints in raw MAVLink 2 frames answer, read from the bytes (no CRC check):
    what a datagram the uplink lost would have answered. Stops at the first byte that does not start a frame."""
    out: list[int] = []
    i, n = 0, len(data)
    while i + 12 <= n and data[i] == 0xFD:
        plen, incompat = data[i + 1], data[i + 2]
        msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        payload = bytes(data[i + 10:i + 10 + plen]).ljust(8, b"\0")  # MAVLink 2 trims trailing zeros
        if msg_id in (_ID_ATT, _ID_POS):
            out.append(struct.unpack_from("<I", payload)[0])
        elif msg_id == _ID_ACT:
            out.append(round(struct.unpack_from("<Q", payload)[0] / 1000))
        i += 12 + plen + (13 if incompat & 1 else 0)
    return out


class Emulator:
    """A running emulated vehicle; see ``sim_bridge.__init__`` for the API and an example."""

    def __init__(self, config: SimConfig | str | Path | None = None, *, link_url: str = DEFAULT_LINK_URL,
                 clock: str | None = None, speed: float | None = None, lockstep_timeout_s: float | None = None,
                 controller_latency_s: float | None = None, tlog_path: str | Path | None = None,
                 faults: bool = True, signing_key: bytes | None = None, airborne_altitude_m: float | None = None,
                 gcs_link_url: str | None = None) -> None:
        self.config = config if isinstance(config, SimConfig) else load_sim_config(config)
        if airborne_altitude_m is not None:  # armed, hovering that high in vehicle.start_mode (ValueError if not)
            self.config = self.config.with_airborne_start(airborne_altitude_m)
        c = self.config.clock
        self.clock = clock or c.mode
        if self.clock not in ("realtime", "lockstep"):
            raise ValueError(f"clock must be 'realtime' or 'lockstep', got {self.clock!r}")
        self.speed = float(speed if speed is not None else c.speed)
        if not self.speed > 0.0:
            raise ValueError(f"speed must be > 0, got {self.speed}")
        self.lockstep_timeout_s = float(lockstep_timeout_s if lockstep_timeout_s is not None
                                        else c.lockstep_timeout_s)
        self.controller_latency_s = float(controller_latency_s if controller_latency_s is not None
                                          else c.controller_latency_s)
        if not (self.lockstep_timeout_s > 0.0 and self.controller_latency_s >= 0.0):
            raise ValueError("lockstep_timeout_s must be > 0 and controller_latency_s >= 0")
        self.link_url = link_url
        self.gcs_link_url = gcs_link_url
        self.tlog_path = tlog_path
        self._signing_key = signing_key  # MAVLink 2 signing: unsigned / badly signed / replayed frames rejected
        self.vehicle = Vehicle(self.config)
        self.diverged: str | None = None  # why the clock stopped, when the vehicle's physics diverged
        fc = self.config.faults
        self.uplink_faults = (FaultInjector(fc.uplink, fc.seed, UPLINK, self._sim_time)
                              if faults and fc.uplink.active else None)
        self.downlink_faults = (FaultInjector(fc.downlink, fc.seed, DOWNLINK, self._sim_time)
                                if faults and fc.downlink.active else None)
        self.link: Link | None = None
        self.gcs_link: Link | None = None
        self.clock_counters: Counter[str] = Counter()
        self._gcs_streams = Streams({k: v for k, v in LINK_MODE_STREAMS_HZ["normal"].items() if k != "HEARTBEAT"},
                                    self._build_for_gcs)
        self._task: asyncio.Task[None] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopped = asyncio.Event()
        self._step_listeners: list[Callable[[Vehicle], None]] = []
        self._peer: Any = None  # the sender of the last message
        self._greeted: deque[Any] = deque(maxlen=16)  # peers that have had a HEARTBEAT (bounded: hostile senders)
        # the virtual-time queue: (due_s, seq, kind, payload, (stamp ms, sample kind) of a state sample or None);
        # a message takes effect at its due time (``Vehicle.handle(msg, due_s)``), in the physics from the next step
        self._events: list[tuple[float, int, int, Any, Any]] = []
        self._seq = itertools.count()
        self._rx_delays: tuple[float, ...] = (0.0,)  # the uplink's delays for the datagram being parsed
        self._tx_sample: tuple[int | None, str] | None = None  # (stamp ms, kind) of the state sample being sent
        self._releasing = False                      # a queued downlink datagram on its way to the socket
        self._digest = hashlib.sha256()
        # lockstep: delivered samples (stamp ms -> delivery time, sample kind), the one waited for, its answer
        self._delivered: dict[int, tuple[float, set[str]]] = {}
        self._odometry_delivered = False
        self._delivered_order: deque[int] = deque()
        self._newest_delivered = -1
        self._last_waited = -1
        self._answered_kinds: set[str] = set()
        self._awaited: int | None = None
        self._answer: asyncio.Future[bool] | None = None
        self._wait_deadline = 0.0  # loop time at which the wait in progress times out
        self._wait_timer: asyncio.TimerHandle | None = None

    # ------------------------------------------------------------------------------------------ lifecycle

    async def start(self) -> Emulator:
        """Compile (or load) the vehicle's kernels, then open the link(s) and start the clock (returns self).

        The compilation comes first so that no kernel compiles once the clock runs: on a cold Numba cache a
        first compilation mid-flight stalls virtual time for seconds (``sim_bridge.warm.warm_up_emulator``).
        """
        from sim_bridge.warm import warm_up_emulator

        warm_up_emulator(self.config, say=None)
        tx = self._tx_filter  # also without faults: the digest and the lockstep's sample deliveries
        rx = self._rx_filter if self.uplink_faults is not None else None
        self.link = await open_link(
            self.link_url, system_id=self.vehicle.system_id, component_id=self.vehicle.component_id,
            on_message=self._on_message, tlog_path=self.tlog_path, tx_filter=tx, rx_filter=rx,
            signing_key=self._signing_key)
        if self.gcs_link_url is not None:
            try:
                self.gcs_link = await open_link(
                    self.gcs_link_url, system_id=self.vehicle.system_id, component_id=self.vehicle.component_id,
                    on_message=self._on_gcs_message, signing_key=self._signing_key)
            except BaseException:
                await self.link.close()
                raise
        loop = self._loop = asyncio.get_running_loop()
        if self.link.peer is not None:  # udpout: the boot HEARTBEAT below goes to it
            self._peer = self.link.peer
            self._greeted.append(self.link.peer)
        runner = self._run_lockstep if self.clock == "lockstep" else self._run_realtime
        self._task = loop.create_task(runner(), name=f"sim_bridge.{self.clock}")
        log.info("sim_bridge: %s vehicle (%s plant, dt %.4g s) on %s, local %s%s", self.clock,
                 self.config.plant.model, self.vehicle.dt_s, self.link_url, self.local_address,
                 f"; ground station link {self.gcs_link_url}" if self.gcs_link_url else "")
        return self

    async def stop(self) -> None:
        """Stop the clock and close the link(s) (flushes the tlog). Idempotent."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        if self._wait_timer is not None:
            self._wait_timer.cancel()
            self._wait_timer = None
        for link in (self.link, self.gcs_link):
            if link is not None:
                await link.close()
        self._stopped.set()

    async def __aenter__(self) -> Emulator:
        return await self.start()

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def wait_stopped(self) -> None:
        await self._stopped.wait()

    # ------------------------------------------------------------------------------------------ access

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound (host, port) of the emulator's offboard socket, e.g. after ``udpin://127.0.0.1:0``."""
        return None if self.link is None else self.link.local_address

    @property
    def gcs_local_address(self) -> tuple[str, int] | None:
        """The bound (host, port) of the ground station link's socket (None without one)."""
        return None if self.gcs_link is None else self.gcs_link.local_address

    @property
    def time_s(self) -> float:
        """Virtual time (s since boot)."""
        return self.vehicle.time_s

    def true_state(self) -> TrueState:
        """The plant's true state in NED/FRD (what tests compare against)."""
        return self.vehicle.true_state()

    def sent_digest(self) -> str:
        """SHA-256 (hex) of every byte written to the offboard socket so far, in order (after the faults)."""
        return self._digest.hexdigest()

    def counters(self) -> dict[str, Any]:
        """Every counter: the link's (``link.*``, ``gcs_link.*``), the vehicle's, the clock's (``clock.*``) and
        the fault injectors' (``uplink.*``, ``downlink.*``)."""
        out: dict[str, Any] = dict(self.vehicle.counters)
        for prefix, link in (("link", self.link), ("gcs_link", self.gcs_link)):
            if link is not None:
                out.update({f"{prefix}.{k}": v for k, v in vars(link.stats).items()})
        out.update({f"clock.{k}": v for k, v in self.clock_counters.items()})
        for prefix, inj in (("uplink", self.uplink_faults), ("downlink", self.downlink_faults)):
            if inj is not None:
                out.update({f"{prefix}.{k}": v for k, v in inj.counters.items()})
        return out

    def on_step(self, callback: Callable[[Vehicle], None]) -> None:
        """Call ``callback(vehicle)`` after every physics step (e.g. to record the true state)."""
        self._step_listeners.append(callback)

    async def wait_for(self, predicate: Callable[[Vehicle], bool], timeout_s: float) -> bool:
        """Wait (wall clock) until ``predicate(vehicle)`` holds; False on timeout."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not predicate(self.vehicle):
            if loop.time() >= deadline:
                return False
            await asyncio.sleep(0.01)
        return True

    # ------------------------------------------------------------------------------------------ clocks

    def _sim_time(self) -> float:
        return self.vehicle.time_s

    def _step(self) -> None:
        v = self.vehicle
        v.step()
        for cb in self._step_listeners:
            cb(v)
        self._send(v.poll())
        if self.gcs_link is not None:
            self._send_gcs(self._gcs_streams.poll(v.time_s))

    async def _run_lockstep(self) -> None:
        try:
            await self._lockstep_loop()
        except PhysicsDivergedError as exc:
            self._diverged(exc)

    def _diverged(self, exc: PhysicsDivergedError) -> None:
        """The vehicle is lost: say so once (log and a CRITICAL STATUSTEXT), stop the clock, keep the link open."""
        self.diverged = str(exc)
        log.error("sim_bridge: %s", exc)
        self._send([mav.MAVLink_statustext_message(mav.MAV_SEVERITY_CRITICAL, b"Physics diverged: vehicle lost")])

    async def _lockstep_loop(self) -> None:
        v = self.vehicle
        self._send(v.poll())
        if self.gcs_link is not None:
            self._send_gcs(self._gcs_streams.poll(v.time_s))
        free_steps = 0
        while True:
            self._deliver_due()
            if self._awaited is not None:
                await self._wait_for_answer()
                free_steps = 0
                self._deliver_due()
            elif free_steps >= _YIELD_EVERY_STEPS:
                free_steps = 0
                await asyncio.sleep(0)  # commands and heartbeats get in; virtual time does not wait for them
                self._deliver_due()
            self._step()
            free_steps += 1

    async def _wait_for_answer(self) -> None:
        loop = self._loop
        assert loop is not None
        fut: asyncio.Future[bool] = loop.create_future()
        self._answer = fut
        self._wait_deadline = loop.time() + self.lockstep_timeout_s
        if self._wait_timer is None:  # one timer at a time, re-armed when it fires (not one per sample)
            self._wait_timer = loop.call_at(self._wait_deadline, self._on_wait_timer)
        try:
            answered = await fut
        finally:
            self._answer = None
            self._awaited = None
        if not answered:
            self.clock_counters["unanswered"] += 1

    def _on_wait_timer(self) -> None:
        """The wait timer fired: the wait in progress times out if its deadline has come (asyncio's own test of
        a due timer), or the timer is re-armed for it (it was set for an earlier wait that was answered)."""
        self._wait_timer = None
        fut, loop = self._answer, self._loop
        if fut is None or fut.done() or loop is None:
            return  # no wait in progress: the next one arms the timer
        if self._wait_deadline <= loop.time() + _CLOCK_RESOLUTION_S:
            _resolve(fut, False)
        else:
            self._wait_timer = loop.call_at(self._wait_deadline, self._on_wait_timer)

    def _end_wait(self, key: int, how: str) -> None:
        if self._awaited == key:
            self.clock_counters[how] += 1
            self._awaited = None
            if self._answer is not None:
                _resolve(self._answer, True)

    async def _run_realtime(self) -> None:
        try:
            await self._realtime_loop()
        except PhysicsDivergedError as exc:
            self._diverged(exc)

    async def _realtime_loop(self) -> None:
        loop = asyncio.get_running_loop()
        v = self.vehicle
        t0 = loop.time() - v.time_s / self.speed
        self._send(v.poll())
        if self.gcs_link is not None:
            self._send_gcs(self._gcs_streams.poll(v.time_s))
        while True:
            target = (loop.time() - t0) * self.speed
            if target - v.time_s > _MAX_CATCH_UP_S * self.speed:
                log.warning("sim_bridge: %.2f s behind the wall clock; re-anchoring", target - v.time_s)
                t0 = loop.time() - v.time_s / self.speed
                target = v.time_s
            while v.time_s + v.dt_s <= target + _EPS_S:
                self._deliver_due()
                self._step()
            self._deliver_due()
            next_wall = t0 + (v.time_s + v.dt_s) / self.speed
            await asyncio.sleep(max(0.0, next_wall - loop.time()))

    # ------------------------------------------------------------------------------------------ the queue

    def _push(self, due_s: float, kind: int, payload: Any, sample: tuple[int | None, str] | None = None) -> None:
        heapq.heappush(self._events, (due_s, next(self._seq), kind, payload, sample))

    def _deliver_due(self) -> None:
        events = self._events
        if not events:
            return
        now = self.vehicle.time_s
        while events and events[0][0] <= now + _EPS_S:
            due_s, _, kind, payload, sample = heapq.heappop(events)
            if kind == _RX:
                self._apply(payload, due_s)
            else:
                self._release(payload, sample)

    def _apply(self, msg: Message, at_s: float) -> None:
        self._send(self.vehicle.handle(msg, at_s))

    # ------------------------------------------------------------------------------------------ downlink

    def _send(self, msgs: Iterable[Message]) -> None:
        """Send on the offboard link (through the downlink faults), and what every link gets to the GCS link."""
        link = self.link
        if link is None:
            return
        gcs = self.gcs_link
        for m in msgs:
            mid = m.get_msgId()
            kind = _SAMPLE_IDS.get(mid)
            if kind is not None:
                self._tx_sample = (sample_stamp_ms(m), kind)
                link.send(m)
                self._tx_sample = None
            else:
                link.send(m)
                if gcs is not None and mid in _BROADCAST_IDS:
                    gcs.send(m)

    def _tx_filter(self, data: bytes) -> list[tuple[float, bytes]]:
        """The offboard link's tx filter: downlink faults, the delays queued on the virtual clock."""
        if self._releasing:
            return [(0.0, data)]
        sample = self._tx_sample
        inj = self.downlink_faults
        if inj is None:
            self._digest.update(data)
            if sample is not None:
                self._delivered_now(*sample)
            return [(0.0, data)]
        now = self.vehicle.time_s
        for delay_s, chunk in inj(data, OTHER if sample is None else LOOP):
            intact = sample if chunk == data else None  # a corrupted sample never reaches the controller as one
            if delay_s <= 0.0:
                self._release(chunk, intact)
            else:
                self._push(now + delay_s, _TX, chunk, intact)
        return []

    def _release(self, chunk: bytes, sample: tuple[int | None, str] | None) -> None:
        """A downlink datagram reaches the socket now (virtual time)."""
        link = self.link
        if link is None or link.closed:
            return
        self._releasing = True
        try:
            link.send_bytes(chunk)
        finally:
            self._releasing = False
        self._digest.update(chunk)
        if sample is not None:
            self._delivered_now(*sample)

    def _delivered_now(self, key: int | None, kind: str) -> None:
        """A state sample stamped ``key`` (ms) reaches the controller now: in lockstep, wait for its answer."""
        if key is None or self.clock != "lockstep":
            return
        known = self._delivered.get(key)
        if known is None:
            known = self._delivered[key] = (self.vehicle.time_s, {kind})
            self._delivered_order.append(key)
            if len(self._delivered_order) > _SAMPLE_MEMORY:
                self._delivered.pop(self._delivered_order.popleft(), None)
        else:
            known[1].add(kind)  # the same instant in both kinds (ODOMETRY and LOCAL_POSITION_NED)
        if kind == "ODOMETRY":
            self._odometry_delivered = True
        if key < self._newest_delivered or key == self._last_waited:  # older than one the controller has, or
            return                                                    # a second copy of one waited for
        self._newest_delivered = key
        # Wait for the kinds the controller answers (learned from its answers); until known, ODOMETRY (the
        # service's default), or LOCAL_POSITION_NED of a vehicle that sends no ODOMETRY.
        learned = self._answered_kinds
        wanted = (not learned.isdisjoint(known[1])) if learned else ("ODOMETRY" in known[1]
                                                                     or not self._odometry_delivered)
        if not wanted:
            return
        if self.link is None or self.link.peer is None:
            self.clock_counters["undelivered"] += 1  # nobody to send it to: paced by the timeout all the same
        self._awaited = self._last_waited = key
        self.clock_counters["samples"] += 1

    # ------------------------------------------------------------------------------------------ uplink

    def _rx_filter(self, data: bytes) -> list[tuple[float, bytes]]:
        """The offboard link's rx filter: uplink faults; the delays are applied in ``_on_message``."""
        inj = self.uplink_faults
        assert inj is not None
        answers = answer_stamps_in_frames(data)
        chunks = inj(data, LOOP if answers else OTHER)
        if not chunks or chunks[0][1] != data:  # dropped, or corrupted beyond use: answers in it are lost
            for key in answers:
                self._end_wait(key, "answers_lost")
        if not chunks:
            return []
        self._rx_delays = tuple(d for d, _ in chunks)
        return [(0.0, chunks[0][1])]

    def _on_message(self, msg: Message, link: Link) -> None:
        v = self.vehicle
        peer = link.peer
        if peer != self._peer:
            self._peer = peer
            if peer is not None and peer not in self._greeted:
                # The boot HEARTBEAT had nobody to go to (udpin) or went elsewhere (follow): greet the new peer at
                # once rather than on the next 1 Hz slot.
                self._greeted.append(peer)
                self._send([v.heartbeat()])
        delays = self._rx_delays  # the uplink's delays for this datagram (every message in it)
        now = v.time_s
        base = now
        key = answer_stamp_ms(msg)
        if key is not None and self.clock == "lockstep":
            known = self._delivered.get(key)
            if known is not None:
                base = max(now, known[0] + self.controller_latency_s)
                if len(known[1]) == 1:
                    self._answered_kinds.update(known[1])
                self._end_wait(key, "answers")
        for d in delays:
            due = base + d
            if due <= now + _EPS_S:
                self._apply(msg, now)
            else:
                self._push(due, _RX, msg)

    # ------------------------------------------------------------------------------------------ GCS link

    def _build_for_gcs(self, name: str) -> Message | None:
        return self.vehicle.build_message(name)

    def _send_gcs(self, msgs: Iterable[Message]) -> None:
        gcs = self.gcs_link
        if gcs is not None:
            for m in msgs:
                gcs.send(m)

    def _on_gcs_message(self, msg: Message, link: Link) -> None:
        """A message on the ground station link: applied now; replies go back on that link; stream changes
        (SET_MESSAGE_INTERVAL) change that link's streams only."""
        v = self.vehicle
        offboard_streams, v.streams = v.streams, self._gcs_streams
        try:
            replies = v.handle(msg, v.time_s)
        finally:
            v.streams = offboard_streams
        out = self.link
        for m in replies:
            link.send(m)
            if out is not None and m.get_msgId() in _BROADCAST_IDS:
                out.send(m)


def _resolve(fut: asyncio.Future[bool], value: bool) -> None:
    if not fut.done():
        fut.set_result(value)


async def run_emulator(config: SimConfig | str | Path | None = None, duration_s: float | None = None,
                       **kwargs: Any) -> dict[str, Any]:
    """Run until cancelled (or ``duration_s`` of simulated time); returns the final counters."""
    async with Emulator(config, **kwargs) as emu:
        if duration_s is None:
            await emu.wait_stopped()
        else:
            await emu.wait_for(lambda v: v.time_s >= duration_s, timeout_s=float("inf"))
        return emu.counters()
