"""The thin asyncio wrapper: a :class:`~sim_bridge.vehicle.Vehicle` on an ``offboard.link`` socket, with a clock.

Clocks
------
realtime
    Simulated time follows the wall clock times ``speed``; the vehicle steps at its fixed ``dt_s`` and
    telemetry goes out on its simulated-time schedule. If the process falls behind by more than a second
    (a busy machine), the clock is re-anchored rather than running a burst of catch-up steps.
lockstep
    Simulated time advances exactly one step per accepted setpoint (SET_ATTITUDE_TARGET,
    SET_POSITION_TARGET_LOCAL_NED, SET_ACTUATOR_CONTROL_TARGET), applied over that step; without one for
    ``lockstep_timeout_s`` of wall time, it steps anyway. After every step ODOMETRY (``time_usec`` = simulated
    time) and whatever streams are due go out. Deterministic for a given sequence of received messages.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from offboard.link import Link, open_link
from sim_bridge.config import SimConfig, load_sim_config
from sim_bridge.faults import DOWNLINK, UPLINK, FaultInjector
from sim_bridge.plants import TrueState
from sim_bridge.vehicle import Message, Vehicle

log = logging.getLogger("sim_bridge")

# PX4 SITL's offboard link: send to 127.0.0.1:14540 from local port 14580, answer whoever talks to it.
DEFAULT_LINK_URL = "udpout://127.0.0.1:14540?local=0.0.0.0:14580&follow=1"
_MAX_CATCH_UP_S = 1.0
_RECENT_SETPOINTS = 64  # lockstep: a setpoint frame equal to one of these is a duplicated datagram
_TIMER_SLACK_S = 1e-4  # a lockstep timeout may fire this early (the loop runs timers within its resolution)


class Emulator:
    """A running emulated vehicle; see ``sim_bridge.__init__`` for the API and an example."""

    def __init__(self, config: SimConfig | str | Path | None = None, *, link_url: str = DEFAULT_LINK_URL,
                 clock: str | None = None, speed: float | None = None, lockstep_timeout_s: float | None = None,
                 tlog_path: str | Path | None = None, faults: bool = True, signing_key: bytes | None = None,
                 airborne_altitude_m: float | None = None) -> None:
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
        self.link_url = link_url
        self.tlog_path = tlog_path
        self._signing_key = signing_key  # MAVLink 2 signing: unsigned / badly signed / replayed frames rejected
        self.vehicle = Vehicle(self.config)
        fc = self.config.faults
        self.uplink_faults = (FaultInjector(fc.uplink, fc.seed, UPLINK, self._sim_time)
                              if faults and fc.uplink.active else None)
        self.downlink_faults = (FaultInjector(fc.downlink, fc.seed, DOWNLINK, self._sim_time)
                                if faults and fc.downlink.active else None)
        self.link: Link | None = None
        self._task: asyncio.Task[None] | None = None
        self._timer: asyncio.TimerHandle | None = None
        self._deadline = 0.0  # lockstep: loop time of the step the silence forces
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopped = asyncio.Event()
        self._step_listeners: list[Callable[[Vehicle], None]] = []
        self._recent_setpoints: deque[bytes] = deque()  # the last _RECENT_SETPOINTS frames, oldest first
        self._recent_set: set[bytes] = set()
        self._peer: Any = None  # the sender of the last message
        self._greeted: deque[Any] = deque(maxlen=16)  # peers that have had a HEARTBEAT (bounded: hostile senders)

    # ------------------------------------------------------------------------------------------ lifecycle

    async def start(self) -> Emulator:
        """Open the link and start the clock (returns self)."""
        self.link = await open_link(
            self.link_url, system_id=self.vehicle.system_id, component_id=self.vehicle.component_id,
            on_message=self._on_message, tlog_path=self.tlog_path, tx_filter=self.downlink_faults,
            rx_filter=self.uplink_faults, signing_key=self._signing_key)
        loop = self._loop = asyncio.get_running_loop()
        if self.link.peer is not None:  # udpout: the boot HEARTBEAT below goes to it
            self._peer = self.link.peer
            self._greeted.append(self.link.peer)
        if self.clock == "lockstep":
            self._send(self.vehicle.poll(force=("ODOMETRY",)))
            self._arm_timer()
        else:
            self._task = loop.create_task(self._run_realtime(), name="sim_bridge.realtime")
        log.info("sim_bridge: %s vehicle (%s plant, dt %.4g s) on %s, local %s", self.clock,
                 self.config.plant.model, self.vehicle.dt_s, self.link_url, self.local_address)
        return self

    async def stop(self) -> None:
        """Stop the clock and close the link (flushes the tlog). Idempotent."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        if self.link is not None:
            await self.link.close()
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
        """The bound (host, port) of the emulator's socket, e.g. after ``udpin://127.0.0.1:0``."""
        return None if self.link is None else self.link.local_address

    @property
    def time_s(self) -> float:
        """Simulated time (s since boot)."""
        return self.vehicle.time_s

    def true_state(self) -> TrueState:
        """The plant's true state in NED/FRD (what tests compare against)."""
        return self.vehicle.true_state()

    def counters(self) -> dict[str, Any]:
        """Every counter: the link's (``link.*``), the vehicle's and the fault injectors' (``uplink.*``...)."""
        out: dict[str, Any] = dict(self.vehicle.counters)
        if self.link is not None:
            out.update({f"link.{k}": v for k, v in vars(self.link.stats).items()})
        for prefix, inj in (("uplink", self.uplink_faults), ("downlink", self.downlink_faults)):
            if inj is not None:
                out.update({f"{prefix}.{k}": v for k, v in inj.counters.items()})
        return out

    def on_step(self, callback: Callable[[Vehicle], None]) -> None:
        """Call ``callback(vehicle)`` after every step (e.g. to record the true state)."""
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

    # ------------------------------------------------------------------------------------------ internals

    def _sim_time(self) -> float:
        return self.vehicle.time_s

    def _send(self, msgs: list[Message]) -> None:
        if self.link is None:
            return
        for m in msgs:
            self.link.send(m)

    def _on_message(self, msg: Message, link: Link) -> None:
        v = self.vehicle
        peer = link.peer
        if peer != self._peer:
            self._peer = peer
            if peer is not None and peer not in self._greeted:
                # The boot HEARTBEAT had nobody to go to (udpin) or went elsewhere (follow): greet the new peer at
                # once rather than on the next 1 Hz slot, which an idle lockstep clock reaches only after seconds.
                self._greeted.append(peer)
                self._send([v.heartbeat()])
        before = v.counters["rx_setpoints"]
        self._send(v.handle(msg))
        if self.clock == "lockstep" and v.counters["rx_setpoints"] != before:
            # A duplicated datagram (same bytes, sequence number included) is still a setpoint for the vehicle,
            # but not a new step: otherwise every duplicate adds a setpoint in flight for good, and the loop's
            # delay grows by one step per duplicate.
            frame = bytes(msg.get_msgbuf())
            if frame in self._recent_set:
                self.vehicle.counters["rx_duplicate_setpoints"] += 1
                return
            self._recent_set.add(frame)
            self._recent_setpoints.append(frame)
            if len(self._recent_setpoints) > _RECENT_SETPOINTS:
                self._recent_set.discard(self._recent_setpoints.popleft())
            self._lockstep_step()

    def _after_step(self) -> None:
        for cb in self._step_listeners:
            cb(self.vehicle)

    def _lockstep_step(self) -> None:
        self.vehicle.step()
        self._after_step()
        self._send(self.vehicle.poll(force=("ODOMETRY",)))
        self._arm_timer()

    def _arm_timer(self) -> None:
        # Moving a deadline instead of cancelling and scheduling a timer on every step (a heap push and a
        # cancelled handle per step); the one pending timer checks the deadline when it fires.
        loop = self._loop
        assert loop is not None
        self._deadline = loop.time() + self.lockstep_timeout_s
        if self._timer is None:
            self._timer = loop.call_at(self._deadline, self._on_lockstep_timeout)

    def _on_lockstep_timeout(self) -> None:
        self._timer = None
        if self.link is None or self.link.closed:
            return
        loop = self._loop
        assert loop is not None
        if loop.time() < self._deadline - _TIMER_SLACK_S:  # stepped since this timer was set: wait on
            self._timer = loop.call_at(self._deadline, self._on_lockstep_timeout)
            return
        self._lockstep_step()

    async def _run_realtime(self) -> None:
        loop = asyncio.get_running_loop()
        v = self.vehicle
        t0 = loop.time() - v.time_s / self.speed
        self._send(v.poll())
        while True:
            target = (loop.time() - t0) * self.speed
            if target - v.time_s > _MAX_CATCH_UP_S * self.speed:
                log.warning("sim_bridge: %.2f s behind the wall clock; re-anchoring", target - v.time_s)
                t0 = loop.time() - v.time_s / self.speed
                target = v.time_s
            while v.time_s + v.dt_s <= target + 1e-9:
                v.step()
                self._after_step()
                self._send(v.poll())
            next_wall = t0 + (v.time_s + v.dt_s) / self.speed
            await asyncio.sleep(max(0.0, next_wall - loop.time()))


async def run_emulator(config: SimConfig | str | Path | None = None, duration_s: float | None = None,
                       **kwargs: Any) -> dict[str, Any]:
    """Run until cancelled (or ``duration_s`` of simulated time); returns the final counters."""
    async with Emulator(config, **kwargs) as emu:
        if duration_s is None:
            await emu.wait_stopped()
        else:
            await emu.wait_for(lambda v: v.time_s >= duration_s, timeout_s=float("inf"))
        return emu.counters()
