"""The offboard service: one vehicle, one link, one controller, and the PX4 offboard handshake.

Data flows one way: link → :mod:`offboard.service.state` → :func:`offboard.service.step.control_step` (the law
and the setpoint, no asyncio) → link. The service wires the units together:

- :mod:`~offboard.service.phases`: the phases of a flight and the transitions allowed between them;
- :mod:`~offboard.service.vehicle_view`: the vehicle as its heartbeats show it (mode, armed, in the air);
- :mod:`~offboard.service.failsafe`: the failsafe rules (stale state, a failing law, weight bounds, resumption);
- :mod:`~offboard.service.streams`: the telemetry streams asked for, and put back on exit;
- :mod:`~offboard.service.commands`: commands with their acknowledgements and retries;
- :mod:`~offboard.service.logs`: the CSV logs and loop statistics.

The control step runs in the link's receive callback, on each new state sample (capped at ``max_rate_hz`` in
*vehicle* time, so lockstep flights are deterministic); a watchdog timer takes over when samples stop (level hover
setpoint, learning frozen, then the failsafe action). The mission (:meth:`OffboardService.fly`) is a coroutine
that waits on conditions the step and the heartbeat handler resolve: it never polls.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard.control.types import Command
from offboard.link import Endpoint, Link, open_link
from offboard.link.signing import signature_problem
from offboard.references.core import ReferenceBase
from offboard.service.autopilot import Flavor, command_name, result_name
from offboard.service.commands import CommandClient, CommandTimeoutError, wait_future
from offboard.service.config import PX4_POSITION, ServiceConfig
from offboard.service.failsafe import FailsafeRules
from offboard.service.ground import (
    GroundSettings,
    LiftOffDetector,
    TouchdownDetector,
    ground_settings_for,
    lift_off_integral_force_n,
    ramp_done,
    takeoff_thrust,
)
from offboard.service.hot_path import (
    MIN_DATAGRAM,
    S_CONVERTED,
    S_IN_BODY,
    S_RAW,
    S_THRUST,
    S_TYPE_MASK,
    AttitudeHotPath,
    peek_time_s,
)
from offboard.service.logs import CsvLog, LoopStats
from offboard.service.mission import Mission
from offboard.service.outcome import FlightResult, ServiceError
from offboard.service.phases import FLYING_PHASES, GROUND_PHASES, LAW_PHASES, MISSION_PHASES, Phase, PhaseMachine
from offboard.service.setpoints import ActuatorControls, AttitudeTarget
from offboard.service.state import PairAssembler, RateGate, StateSample, sample_from_odometry
from offboard.service.step import (
    Controller,
    Setpoint,
    StepOutput,
    TrackingErrors,
    attitude_target_fields,
    control_step,
    ground_position_target,
    ground_setpoint,
    hover_setpoint,
    setpoint_message,
)
from offboard.service.streams import StreamRequests
from offboard.service.vehicle_view import VehicleView
from offboard.trajectory_table import TRAJECTORY_COLUMNS

_ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
_ID_HEARTBEAT = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
_ID_ODOMETRY = mavlink2.MAVLINK_MSG_ID_ODOMETRY
_ID_LPN = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_ID_AQ = mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
_ID_ACK = mavlink2.MAVLINK_MSG_ID_COMMAND_ACK
_ID_EXT = mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
_ID_TEXT = mavlink2.MAVLINK_MSG_ID_STATUSTEXT
_ID_PARAM = mavlink2.MAVLINK_MSG_ID_PARAM_VALUE
_PROGRESS_PERIOD_S = 5.0
# Phases in OFFBOARD, ours: the vehicle leaving OFFBOARD there is an offboard loss (LEFT_OFFBOARD).
LEAVABLE_PHASES = frozenset({Phase.GROUND, Phase.TAKEOFF, Phase.ENGAGING, Phase.TRAJECTORY, Phase.HOLD,
                             Phase.LANDING})
_RESTORE_STREAMS_TIMEOUT_S = 2.0
# The vehicle may move to another UDP address only after its locked one has been silent this long (a restart).
_PEER_SILENCE_S = 3.0

__all__ = ["Controller", "FlightResult", "OffboardService", "Phase", "ServiceError"]


@dataclass
class _Waiter:
    predicate: Callable[[], bool]
    future: asyncio.Future[None]


@dataclass(frozen=True)
class LiftOff:
    """The hand-over to the controller at lift-off (``offboard.service.ground.LiftOffDetector``), or at the ramp's
    end without one: when (vehicle s), at which normalized thrust, the upward acceleration (m/s²), and the vertical
    force (N) the law's integral starts with."""

    t_s: float
    thrust: float
    acceleration_up_m_s2: float
    integral_force_n: float
    lifted: bool = True  # False: the ramp ended with the vehicle still on the ground (too heavy for its thrust)


class OffboardService:
    """One vehicle, one link, one controller.

    Parameters
    ----------
    cfg
        Service settings.
    reference
        The reference as configured (``ScenarioConfig.reference``, any ``offboard.references`` reference); flown
        from the vehicle's position when ``cfg.trajectory_start == "current"``, after a join to its start when
        ``"config"`` (``offboard.service.mission``).
    make_controller
        Builds a fresh controller (``NeuroAdaptiveBackstepping.from_config(scenario, mode)``).
    log_dir
        Where ``flight.tlog`` and ``controller.csv`` go (None: no logs).
    say
        One-line progress and warnings for the user.
    """

    def __init__(self, cfg: ServiceConfig, reference: ReferenceBase, make_controller: Callable[[], Controller],
                 log_dir: Path | None = None, say: Callable[[str], None] = print) -> None:
        self.cfg = cfg
        self.reference_template = reference
        self.make_controller = make_controller
        self.log_dir = log_dir
        self.say = say
        self.link: Link | None = None
        self.signing_key: bytes | None = None  # MAVLink 2 signing (32 bytes, set before open(); never logged)
        self.commands: CommandClient | None = None
        self.stats = LoopStats(1.0 / cfg.max_rate_hz)
        self.phases = PhaseMachine()
        self.view = VehicleView(cfg.target_component)
        self.failsafe = FailsafeRules(cfg)
        self.streams = StreamRequests()
        self.tracking = TrackingErrors()  # the mission: trajectory and hold
        self.phase_tracking = {Phase.TAKEOFF: TrackingErrors(), Phase.LANDING: TrackingErrors()}
        self.last_text = ""
        self.last_text_s = -math.inf  # perf_counter() at the receipt of last_text
        self.ignored_other_system = 0
        self.ignored_other_component = 0
        self.before_heartbeat = 0  # the vehicle's own messages before its heartbeat was seen (not rejections)
        # state and control
        self._pair = PairAssembler()
        self._odometry_seen = False
        self.last_sample: StateSample | None = None
        self._gate = RateGate(cfg.max_rate_hz)
        self._last_step_t = -math.inf
        self._disarmed_after_arming = False  # the vehicle was seen armed, then disarmed
        self._last_step_wall = 0.0
        self._arrival = 0.0
        self.law_setpoints_sent = 0
        self.controller: Controller | None = None
        self.hot_path: AttitudeHotPath | None = None  # the fused step (offboard.service.hot_path), when it applies
        self._active_reference: ReferenceBase | None = None
        self._pending_reference: Callable[[StateSample], ReferenceBase] | None = None
        self._pending_on_start: Callable[[StateSample], None] | None = None
        self._reference_started: asyncio.Future[float] | None = None
        self.trajectory_end_t = math.inf
        # the ground phases (offboard.service.ground): the settings, the ground the vehicle stood on, the take-off
        # ramp's start (vehicle s), the lift-off and the touchdown
        self.ground_settings = GroundSettings(hover_thrust=cfg.vehicle.hover_thrust_normalized,
                                              thrust_max=cfg.thrust_max)
        self.ground_up_m = 0.0
        self._ramp_start_s: float | None = None
        self._ramp_started: asyncio.Future[float] | None = None
        self._liftoff_detector = LiftOffDetector()
        self._touchdown_detector = TouchdownDetector(self.ground_settings.land_speed_m_s)
        self.liftoff: LiftOff | None = None
        self.touchdown_s = math.nan
        self._ground_cfg: tuple[ServiceConfig, float, ServiceConfig] | None = None
        self.engaged = False
        self.offboard_lost = False
        # (wall s, vehicle s of the last step, mode name) when the vehicle last left OFFBOARD, and whether we did it
        self.left_offboard: tuple[float, float, str] | None = None
        self.left_by_us = False
        self.ending = False
        self.commanded_mode: tuple[int, str] | None = None  # (custom_mode, why) of the last mode we commanded
        self.resumes = 0
        self._waiters: list[_Waiter] = []
        self._watchdog: asyncio.TimerHandle | None = None
        self._heartbeat_timer: asyncio.TimerHandle | None = None
        self._status_timer: asyncio.TimerHandle | None = None
        self._failsafe_task: asyncio.Task[None] | None = None
        self._next_progress_t = -math.inf
        self._param_waiters: dict[str, asyncio.Future[float]] = {}
        # Parameters set on the vehicle (PARAM_SET) before the flight: {PX4 name: value} (px4-position's gains)
        self.vehicle_params: dict[str, float] = {}
        self.trajectory_timing: tuple[float, float] | None = None  # (vehicle s, wall s) from start to end
        self.csv: CsvLog | None = None
        self.trajectory_csv: CsvLog | None = None  # offboard plot's input (offboard.replicate's columns)
        self.trajectory_t0 = math.nan
        self._loop: asyncio.AbstractEventLoop | None = None
        self.result = FlightResult(False, "not flown")

    # ------------------------------------------------------------------------------------------ views

    @property
    def phase(self) -> Phase:
        return self.phases.phase

    @property
    def flavor(self) -> Flavor | None:
        return self.view.flavor

    @property
    def vehicle_component(self) -> int | None:
        return self.view.component

    @property
    def armed(self) -> bool:
        return self.view.armed

    @property
    def reference_pending(self) -> bool:
        """A reference was asked for (a mission phase or :meth:`fly`) and is not installed yet: it is built from
        the next state sample."""
        return self._pending_reference is not None

    @property
    def custom_mode(self) -> int | None:
        return self.view.custom_mode

    @property
    def landed_state(self) -> int:
        return self.view.landed_state

    @property
    def heartbeats(self) -> int:
        return self.view.heartbeats

    @property
    def stale(self) -> bool:
        return self.failsafe.stale

    def learning_allowed(self) -> bool:
        """Whether the networks learn at this step (derived: flying phase, fresh state, law working)."""
        return self.failsafe.learning_allowed(self.phase in FLYING_PHASES)

    def text_since(self, since_s: float) -> str:
        """The vehicle's last STATUSTEXT if it arrived at or after ``since_s`` (``time.perf_counter()``), else
        "": what a refusal or a failure may quote as the vehicle's reason (an older message is about something
        else)."""
        return self.last_text if self.last_text_s >= since_s else ""

    def airborne(self) -> bool:
        """The vehicle is armed and flying (EXTENDED_SYS_STATE, or armed and above its local origin)."""
        s = self.last_sample
        height_m = -float(s.position_ned_m[2]) if s is not None and s.valid else 0.0
        return self.view.airborne(height_m)

    # ------------------------------------------------------------------------------------------ lifecycle

    async def open(self, endpoint: str | Endpoint) -> None:
        """Open the link (and the logs) and start the heartbeat."""
        self._loop = asyncio.get_running_loop()
        tlog = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            if self.cfg.tlog:
                tlog = self.log_dir / "flight.tlog"
            if self.cfg.csv:
                self.csv = CsvLog(self.log_dir / "controller.csv")
                self.trajectory_csv = CsvLog(self.log_dir / "trajectory.csv", columns=TRAJECTORY_COLUMNS)
        self.link = await open_link(endpoint, system_id=self.cfg.system_id, component_id=self.cfg.component_id,
                                    on_message=self._on_message, tlog_path=tlog, signing_key=self.signing_key)
        self.commands = CommandClient(self.link, self.cfg.target_system, self.cfg.target_component)
        self.controller = self.make_controller()
        self.controller.freeze_learning = True
        if AttitudeHotPath.applies(self.cfg, self.controller) and self.signing_key is None:
            self.hot_path = AttitudeHotPath(self.cfg.system_id, self.cfg.component_id)
            self.link.set_on_datagram(self._on_datagram)
        self._send_heartbeat()
        if self.cfg.status_period_s > 0.0:
            self._status_timer = self._loop.call_later(self.cfg.status_period_s, self._send_status)

    def stop_timers(self) -> None:
        """Cancel the heartbeat, the state watchdog and the status line: nothing more is sent on a timer."""
        for timer in (self._heartbeat_timer, self._watchdog, self._status_timer):
            if timer is not None:
                timer.cancel()
        self._heartbeat_timer = self._watchdog = self._status_timer = None

    async def close(self) -> None:
        """Put the telemetry streams back, stop timers, close the link and the logs (flushed)."""
        if self._failsafe_task is not None and not self._failsafe_task.done():
            self._failsafe_task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._failsafe_task
        await self.restore_streams()
        self.stop_timers()
        if self.link is not None and self.cfg.status_period_s > 0.0:
            self.say(self.status_line())
        if self.link is not None:
            await self.link.close()
        for log in (self.csv, self.trajectory_csv):
            if log is not None:
                log.close()

    async def restore_streams(self) -> None:
        """Every stream interval the service changed back to the autopilot's default (interval 0)."""
        if self.link is None or self.commands is None or not self.streams.changed or self.link.closed:
            return
        try:
            ok, n = await self.streams.restore(self.commands.send_once, self.commands.discard,
                                               _RESTORE_STREAMS_TIMEOUT_S)
        except Exception as exc:  # the link may already be gone: exiting must go on
            self.say(f"telemetry streams not restored: {exc}")
            return
        if ok == n:
            self.say(f"telemetry streams restored to the vehicle's defaults ({n})")
        else:
            self.say(f"telemetry streams: {ok} of {n} restored to the vehicle's defaults (no answer for the rest)")

    def rejections(self) -> dict[str, int]:
        """Every input refused so far, by cause: the link's (framing, CRC, unknown id, signature), other
        systems and components, invalid and out-of-order state samples."""
        out = {"bad_crc": 0, "bad_frames": 0, "unknown_id": 0, "bad_signature": 0, "foreign_address": 0}
        if self.link is not None:
            ls = self.link.stats
            out.update(bad_crc=ls.rx_bad_crc, bad_frames=ls.rx_bad_frames, unknown_id=ls.rx_unknown_id,
                       bad_signature=ls.rx_bad_signature, foreign_address=ls.rx_foreign_address)
        out.update(other_system=self.ignored_other_system, other_component=self.ignored_other_component,
                   invalid_samples=self.stats.invalid_samples, out_of_order=self.stats.out_of_order)
        return out

    def status_line(self) -> str:
        """One line: phase, steps, and the rejection counters (the periodic status)."""
        r = self.rejections()
        t = self.vehicle_time()
        when = f"t={t:.1f} s" if math.isfinite(t) else "no state yet"
        rejected = sum(r.values())
        counts = (": " + " ".join(f"{k}={v}" for k, v in r.items() if v)) if rejected else ""
        return f"status: {when} {self.phase.value}, {self.stats.steps} steps; rejected {rejected}{counts}"

    def status_text(self) -> str:
        """The same counters in a STATUSTEXT's 50 characters (for the vehicle's GCS)."""
        r = self.rejections()
        text = (f"offb rej {sum(r.values())} crc{r['bad_crc']} frm{r['bad_frames']} id{r['unknown_id']} "
                f"sig{r['bad_signature']} adr{r['foreign_address']} sys{r['other_system']} cmp{r['other_component']} "
                f"st{r['invalid_samples'] + r['out_of_order']}")
        return text[:50]

    def _send_status(self) -> None:
        """Every ``log.status_period_s``: the status line to the log (``say``) and a STATUSTEXT on the link."""
        assert self.link is not None and self._loop is not None
        self.say(self.status_line())
        self.link.send(mavlink2.MAVLink_statustext_message(mavlink2.MAV_SEVERITY_INFO, self.status_text().encode()))
        self._status_timer = self._loop.call_later(self.cfg.status_period_s, self._send_status)

    def _send_heartbeat(self) -> None:
        assert self.link is not None and self._loop is not None
        self.link.send(mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink2.MAV_STATE_ACTIVE, 3))
        self._heartbeat_timer = self._loop.call_later(1.0 / self.cfg.heartbeat_rate_hz, self._send_heartbeat)

    # ------------------------------------------------------------------------------------------ receive

    def _on_datagram(self, data: bytes, link: Link) -> bool:
        """The hot case, answered before anything else is done: an ODOMETRY datagram while the law flies, turned
        into its SET_ATTITUDE_TARGET by one compiled call (``offboard.service.hot_path``) and sent; then the
        sample, the command and the step's records, as :meth:`_step` leaves them. False, with nothing changed,
        for any datagram the decoded path must take (another message, a state or step the fused call does not
        handle: not finite, stale, out of order, rate-limited, after a gap, a saturated setpoint, any other phase).
        """
        hot = self.hot_path
        if (hot is None or len(data) < MIN_DATAGRAM or self.phase not in LAW_PHASES or self.stale
                or self._pending_reference is not None or self.last_sample is None or self.view.component is None
                or not self._odometry_seen or self.cfg.state_source == "local_position"):
            return False
        t_s = peek_time_s(data)
        gap_s = t_s - self._last_step_t
        if not 0.0 < gap_s <= self.cfg.max_state_age_s or not self._gate.would_admit(t_s):
            return False
        learning = self.learning_allowed()
        controller = self.controller  # the mission builds a fresh one per flight
        if controller is None or not AttitudeHotPath.applies(self.cfg, controller):
            return False
        controller.freeze_learning = not learning
        mav = link.mav
        answer = hot.run(self.step_config(), controller, data, t_s, self.view.component, mav.seq)
        if answer is None:
            return False
        frame, state = answer
        mav.seq = (mav.seq + 1) % 256
        link.send_frame(frame)
        sent = time.perf_counter()
        # -- after the send: what the decoded path would have left
        arrival = link.received_s
        converted = state[S_CONVERTED:S_IN_BODY]
        s = StateSample(t_s, arrival, state[S_RAW:S_CONVERTED], converted, state.item(S_IN_BODY) != 0.0, True,
                        "odometry", converted[1:13])
        cmd = controller.finish_compiled_update(t_s)  # type: ignore[attr-defined]
        mask = int(state.item(S_TYPE_MASK))
        sp = AttitudeTarget(cmd.q_ned_frd, state.item(S_THRUST),
                              cmd.body_rates_desired_frd_rad_s if mask == 0 else np.zeros(3), mask, False, False)
        self._arrival = arrival
        self.last_sample = s
        self._gate.admit(t_s)
        self.failsafe.sample_gap(gap_s, arrival)
        self._after_send(s, StepOutput(sp, cmd, False, None), sent)
        return True

    def _on_message(self, msg: mavlink2.MAVLink_message, link: Link) -> None:
        arrival = link.received_s  # the datagram's receipt: decode and everything after it count in the latency
        if msg.get_srcSystem() != self.cfg.target_system:
            self.ignored_other_system += 1
            return
        mid = msg.get_msgId()
        comp = msg.get_srcComponent()
        if mid == _ID_HEARTBEAT:
            self._on_heartbeat(msg, comp)
            return
        if comp != self.view.component:
            if self.view.component is None and comp == self.cfg.target_component:
                self.before_heartbeat += 1  # the vehicle's telemetry before its first heartbeat: not a rejection
            else:
                self.ignored_other_component += 1
            return
        if mid == _ID_ODOMETRY:
            if self.cfg.state_source == "local_position":
                return
            self._odometry_seen = True
            sample = sample_from_odometry(msg, arrival)
            if sample is not None:
                self._arrival = arrival
                self._on_sample(sample)
        elif mid in (_ID_LPN, _ID_AQ):
            if self.cfg.state_source == "odometry" or (self.cfg.state_source == "auto" and self._odometry_seen):
                return
            sample = self._pair.add(msg, arrival)
            if sample is not None:
                self._arrival = arrival
                self._on_sample(sample)
        elif mid == _ID_ACK:
            if self.commands is not None and msg.target_system in (0, self.cfg.system_id):
                self.commands.on_ack(msg)
        elif mid == _ID_EXT:
            self.view.on_extended_state(msg)
            self._check_waiters()
        elif mid == _ID_TEXT:
            self.last_text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            self.last_text_s = arrival
            self.failsafe.note_vehicle_text(self.last_text, arrival)
            self.say(f"vehicle: {self.last_text}")
        elif mid == _ID_PARAM:
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
            fut = self._param_waiters.pop(name, None)
            if fut is not None and not fut.done():
                fut.set_result(float(msg.param_value))

    def _on_heartbeat(self, msg: mavlink2.MAVLink_heartbeat_message, comp: int) -> None:
        was_armed = self.view.armed
        event = self.view.on_heartbeat(msg, comp)
        if not event.accepted:
            self.ignored_other_component += 1
            return
        if was_armed and not self.view.armed:
            self._disarmed_after_arming = True
        if event.discovered:
            if self.commands is not None:
                self.commands.target_component = comp
            if self.link is not None:
                # From now on the link talks to this vehicle's address only (see offboard.link.link).
                self.link.lock_peer(_PEER_SILENCE_S, self.say)
        if event.mode_changed:
            # (the mode a vehicle takes once disarmed after its flight is not news: PX4 goes back to the last mode
            # it can arm in)
            if event.previous_mode is not None and (self.view.armed or not self._disarmed_after_arming):
                self.say(f"mode: {self.view.mode_name(event.previous_mode)} -> {self.view.mode_name()}")
            self._on_mode_change()
        self._check_waiters()

    def _on_mode_change(self) -> None:
        assert self.flavor is not None and self.custom_mode is not None
        in_offboard = self.view.in_mode(self.flavor.offboard)
        if self.ending:
            self.engaged = self.engaged and in_offboard
            return
        if self.engaged and not in_offboard and self.phase in LEAVABLE_PHASES:
            self.engaged = False
            self.offboard_lost = True
            commanded = self.commanded_mode
            self.left_offboard = (time.perf_counter(), self._last_step_t, self.view.mode_name())
            if commanded is not None and commanded[0] == self.custom_mode:
                why, self.left_by_us = commanded[1], True
            else:
                why, self.left_by_us = "not commanded by this service", False
            self.say(f"vehicle left {self.flavor.offboard.name} for {self.view.mode_name()} ({why}): "
                     "the law is paused, learning frozen")
            self.phases.to(Phase.LEFT_OFFBOARD)

    # ------------------------------------------------------------------------------------------ control step

    def _on_sample(self, s: StateSample) -> None:
        if not s.valid:
            self.stats.invalid_samples += 1
            self._enter_stale("NaN/Inf or degenerate state sample")
            return
        if s.t_s <= self._last_step_t:
            if s.t_s == self._last_step_t:
                self.stats.repeated_samples += 1
            else:
                self.stats.out_of_order += 1
            return
        first = self.last_sample is None
        self.last_sample = s
        if first:
            self._arm_watchdog(s.arrival_s + self.cfg.max_state_age_s)
            self._check_waiters()
        if self.stale:
            self._leave_stale(s)
        if not self._gate.admit(s.t_s):
            self.stats.skipped_rate += 1
            return
        gap_s = s.t_s - self._last_step_t
        if self._last_step_t > -math.inf:
            self.failsafe.sample_gap(gap_s, s.arrival_s)
        if gap_s > self.cfg.max_state_age_s and self._active_reference is not None and self.phase in FLYING_PHASES:
            self._restart_law(gap_s)
        self._step(s)

    def _restart_law(self, gap_s: float) -> None:
        """The vehicle's clock moved ``gap_s`` since the last step (a link outage it flew through, a vehicle
        restart): the law restarts on the same reference (clock and integrals afresh, since they would otherwise
        take the whole gap in one step; the learned weights kept)."""
        assert self._active_reference is not None and self.controller is not None
        self.stats.time_gaps += 1
        self.failsafe.note_trouble(time.perf_counter())
        self.controller.restart()
        self.controller.set_reference(self._active_reference)
        self.say(f"vehicle time jumped {gap_s:.2f} s since the last step: the law restarts on the same reference")

    def _step(self, s: StateSample) -> None:
        if self._pending_reference is not None:
            self._start_reference(s)
        phase = self.phase
        # whether the vehicle is in the air matters only before the law flies (the proof-of-life setpoint)
        airborne = False if phase in LAW_PHASES or phase in GROUND_PHASES else self.airborne()
        thrust = 0.0
        target = None
        if phase in GROUND_PHASES:
            g = self.ground_settings
            if phase is Phase.GROUND and self._ramp_start_s is not None:
                thrust = takeoff_thrust(g, s.t_s - self._ramp_start_s)
            if self.cfg.controller == PX4_POSITION and (phase is Phase.LANDED or self._ramp_start_s is not None):
                target = ground_position_target(phase, s, self.ground_up_m, g.takeoff_altitude_m, g.land_speed_m_s)
        out = control_step(phase, self.step_config(), s, self.controller, airborne=airborne,
                           learning=self.learning_allowed(), ground_thrust=thrust, ground_target=target)
        if out.law_error is not None:
            self.stats.failsafe_setpoints += 1
            self._law_error(out.law_error, s.t_s)
        self._send_setpoint(out.setpoint, s.t_s)
        self._after_send(s, out, time.perf_counter())

    def _after_send(self, s: StateSample, out: StepOutput, now: float) -> None:
        """The step's records once its setpoint is sent (at ``now``, perf_counter s): counters, latency and jitter,
        the failsafe's view of the command, the logs, the waiters."""
        if out.command is not None:
            self.law_setpoints_sent += 1
        latency_us = (now - self._arrival) * 1e6
        jitter = None
        if self._last_step_t > -math.inf:
            jitter = abs((now - self._last_step_wall) - (s.t_s - self._last_step_t)) * 1e6
        overrun = self.stats.record(latency_us, jitter)
        self._last_step_t, self._last_step_wall = s.t_s, now
        if out.saturated:
            self.stats.saturated_steps += 1
        if out.command is not None:
            self._after_command(s, out.command)
        if self.phase in (Phase.GROUND, Phase.LANDING):
            self._ground_step(s, float(getattr(out.setpoint, "thrust", 0.0)))
        if self.csv is not None:
            self._log_row(s, out, latency_us, jitter, overrun)
        if self._waiters:
            self._check_waiters()

    def _law_error(self, why: str, t_s: float) -> None:
        """The law gave no usable command: hover setpoint now; failsafe when it lasts (in vehicle time)."""
        self.stats.invalid_commands += 1
        self.failsafe.note_trouble(time.perf_counter())
        if self.failsafe.law_failed(t_s) and self.engaged:
            self.say(f"controller: {why}; level hover setpoint until it recovers, {self.cfg.failsafe_action} "
                     f"after {self.cfg.failsafe_after_s:g} s")
        if self.failsafe.law_action_due(t_s, self.engaged):
            self._start_failsafe(f"no usable command from the law for {self.cfg.failsafe_after_s:g} s")

    def _after_command(self, s: StateSample, cmd: Command) -> None:
        lasted = self.failsafe.law_recovered(s.t_s)
        if lasted is not None:
            self.say(f"controller: usable again after {lasted:.2f} s")
        if self.failsafe.weights_exceeded(cmd.w1_norm, cmd.w2_norm):
            self.say(f"network weights reached ‖W‖ = {max(cmd.w1_norm, cmd.w2_norm):.3g} > "
                     f"{self.cfg.weight_norm_max:g} (safety.weight_norm_max): learning frozen for this flight")
        flying = self.phase in FLYING_PHASES
        if self.trajectory_csv is not None and self.phase in MISSION_PHASES:
            x = s.paper_state.tolist()  # position, velocity, η, η̇: floats (faster to format than NumPy scalars)
            e = cmd.position_error_m.tolist()
            self.trajectory_csv.write([s.t_s - self.trajectory_t0, *x[:9], x[0] + e[0], x[1] + e[1], x[2] + e[2],
                                       cmd.thrust_n, *cmd.tau_generalized_nm.tolist()])
        if self.phase in MISSION_PHASES:
            self.tracking.add(cmd.position_error_m)
        elif self.phase in self.phase_tracking:
            self.phase_tracking[self.phase].add(cmd.position_error_m)
        if s.t_s >= self._next_progress_t and flying:
            self._next_progress_t = s.t_s + _PROGRESS_PERIOD_S
            p = s.position_m
            self.say(f"t={s.t_s:8.2f} s  {self.phase.value:10s} pos N,E,Up = ({p[0]:6.2f}, {p[1]:6.2f}, {p[2]:6.2f}) m"
                     f"  |e| = {float(np.linalg.norm(cmd.position_error_m)):.3g} m  ‖W1‖ = {cmd.w1_norm:.3g}"
                     f"  ‖W2‖ = {cmd.w2_norm:.3g}")

    def _send_setpoint(self, sp: Setpoint, t_s: float) -> None:
        link = self.link
        assert link is not None
        target_comp = self.view.component or self.cfg.target_component
        if type(sp) is AttitudeTarget:  # the control loop's message: packed from its numbers (the same frame)
            link.send_set_attitude_target(*attitude_target_fields(sp, t_s, self.cfg.target_system, target_comp))
        else:
            link.send(setpoint_message(sp, t_s, self.cfg.target_system, target_comp))

    def _log_row(self, s: StateSample, out: StepOutput, latency_us: float, jitter: float | None,
                 overrun: bool) -> None:
        # Arrays as lists of floats (one call each; floats format faster than NumPy scalars).
        nan3 = (math.nan, math.nan, math.nan)
        cmd, sp = out.command, out.setpoint
        x = s.paper_state.tolist()  # position, velocity, η, η̇
        if cmd is not None:
            e = cmd.position_error_m.tolist()
            law = (x[0] + e[0], x[1] + e[1], x[2] + e[2], *e, *cmd.r1.tolist(), *cmd.r2.tolist(), cmd.w1_norm,
                   cmd.w2_norm, cmd.thrust_n, *cmd.tau_generalized_nm.tolist(), *cmd.tau_body_frd_nm.tolist(),
                   *cmd.eta_desired_rad.tolist(), *cmd.force_desired_n.tolist())
        else:
            law = (*nan3, *nan3, *nan3, *nan3, math.nan, math.nan, math.nan, *nan3, *nan3, *nan3, *nan3)
        if isinstance(sp, AttitudeTarget):
            sent = (*sp.q_ned_frd.tolist(), sp.thrust, *nan3)
        elif isinstance(sp, ActuatorControls):
            sent = (math.nan, math.nan, math.nan, math.nan, sp.thrust, *sp.torque.tolist())
        else:  # a position target: attitude and thrust are the vehicle's
            sent = (math.nan, math.nan, math.nan, math.nan, math.nan, *nan3)
        assert self.csv is not None
        self.csv.write([s.t_s, self.phase.value, *x, *law, *sent, (time.perf_counter() - s.arrival_s) * 1e3, latency_us,
                        math.nan if jitter is None else jitter, overrun, self.stale,
                        not self.learning_allowed(), out.saturated])

    # ------------------------------------------------------------------------------------------ references

    def _start_reference(self, s: StateSample) -> None:
        build, on_start = self._pending_reference, self._pending_on_start
        assert build is not None
        self._pending_reference = self._pending_on_start = None
        ref = build(s)
        assert self.controller is not None
        if on_start is not None:
            on_start(s)
        self.controller.set_reference(ref)
        self._active_reference = ref
        if self.phase == Phase.TRAJECTORY and math.isnan(self.trajectory_t0):
            self.trajectory_t0 = s.t_s
        if self._reference_started is not None and not self._reference_started.done():
            self._reference_started.set_result(s.t_s)

    def taken_by_pilot(self) -> str | None:
        """After the vehicle left OFFBOARD without our command: the mode a pilot or a ground station switched
        it to when no outage explains the loss (setpoints were flowing and nothing failed); None when an outage
        explains it or we commanded it. Ask once a state sample newer than the mode change has arrived."""
        if self.left_offboard is None or self.left_by_us:
            return None
        left_wall, _, mode = self.left_offboard
        return None if self.failsafe.outage_explains_loss(left_wall) else mode

    def next_reference(self, build: Callable[[StateSample], ReferenceBase],
                       on_start: Callable[[StateSample], None] | None = None) -> asyncio.Future[float]:
        """Install ``build(sample)`` as the law's reference at the next state sample (after ``on_start(sample)``,
        before the law runs on it); the future gets that sample's time."""
        assert self._loop is not None
        self._reference_started = self._loop.create_future()
        self._pending_reference = build
        self._pending_on_start = on_start
        return self._reference_started

    def set_ground_settings(self, params: dict[str, float]) -> None:
        """The take-off and landing settings from the vehicle's parameters (PX4 names; PX4's defaults for the
        missing ones): ``offboard.service.ground.ground_settings_for``."""
        self.ground_settings = ground_settings_for(self.cfg, params)
        self._touchdown_detector = TouchdownDetector(self.ground_settings.land_speed_m_s)

    def start_takeoff_ramp(self) -> asyncio.Future[float]:
        """Start the spool-up and thrust ramp (phase GROUND) at the next state sample, there the ground the
        vehicle stands on; the future gets that sample's time."""
        assert self._loop is not None
        self._ramp_started = self._loop.create_future()
        self._ramp_start_s = None
        self.liftoff = None
        return self._ramp_started

    def step_config(self) -> ServiceConfig:
        """The settings of this phase's control step: the service's, with the tilt limited to MPC_TILTMAX_LND while
        the law climbs from the ground and descends to it (PX4's takeoff and Land)."""
        if self.phase not in (Phase.TAKEOFF, Phase.LANDING):
            return self.cfg
        limit = min(self.cfg.max_tilt_rad, self.ground_settings.tilt_max_rad)
        if self._ground_cfg is None or self._ground_cfg[0] is not self.cfg or self._ground_cfg[1] != limit:
            self._ground_cfg = (self.cfg, limit, self.cfg.with_overrides(max_tilt_rad=limit))
        return self._ground_cfg[2]

    def _thrust_to_newtons(self, thrust: float) -> float:
        """A normalized thrust as the law's newtons (the thrust model's, or the torque output's maximum)."""
        v = self.cfg.vehicle
        return thrust * v.max_thrust_n if self.cfg.output == "torque" else v.thrust_n(thrust)

    def _ground_step(self, s: StateSample, sent_thrust: float) -> None:
        """Per sample on the ground and at touchdown: the ramp's start, the lift-off (phase GROUND), the touchdown
        (phase LANDING: then phase LANDED, the thrust cut from the next sample on)."""
        phase = self.phase
        up, climb = float(s.position_m[2]), float(s.velocity_m_s[2])
        if phase is Phase.GROUND:
            if self._ramp_started is not None and self._ramp_start_s is None:
                self._ramp_start_s = s.t_s
                self.ground_up_m = up
                self._liftoff_detector = LiftOffDetector()
                if not self._ramp_started.done():
                    self._ramp_started.set_result(s.t_s)
                return
            if self._ramp_start_s is None or self.liftoff is not None:
                return
            since = s.t_s - self._ramp_start_s
            lifted = self._liftoff_detector.update(s.t_s, up - self.ground_up_m, climb)
            if (lifted and since > self.ground_settings.spoolup_s) or ramp_done(self.ground_settings, since):
                a = self._liftoff_detector.climb.acceleration_m_s2() if lifted else 0.0
                force = lift_off_integral_force_n(self._thrust_to_newtons(sent_thrust), self.cfg.vehicle.mass_kg, a)
                self.liftoff = LiftOff(s.t_s, sent_thrust, a, force, lifted)
        elif phase is Phase.LANDING and self._active_reference is not None and self._pending_reference is None:
            reference_climb = float(self._active_reference.sample(s.t_s).velocity_m_s[2])
            on_ground = self.view.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
            if self._touchdown_detector.update(climb, reference_climb) or on_ground:
                self.touchdown_s = s.t_s
                self.phases.to(Phase.LANDED)

    @property
    def active_reference(self) -> ReferenceBase | None:
        """The reference the law follows now (None before the first)."""
        return self._active_reference

    async def abandon_failsafe(self) -> bool:
        """Cancel a failsafe mode command still being retried (True when there was one)."""
        task = self._failsafe_task
        if task is None or task.done() or task is asyncio.current_task():
            return False
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await task
        return True

    # ------------------------------------------------------------------------------------------ staleness

    def _arm_watchdog(self, when_s: float) -> None:
        assert self._loop is not None
        delay = max(0.0, when_s - time.perf_counter())
        self._watchdog = self._loop.call_later(delay, self._on_watchdog)

    def _on_watchdog(self) -> None:
        """Fires ``max_state_age_s`` after the newest sample's arrival (re-armed lazily, not per sample)."""
        self._watchdog = None
        s = self.last_sample
        now = time.perf_counter()
        newest = s.arrival_s if s is not None else now
        if not self.stale and now - newest < self.cfg.max_state_age_s:
            self._arm_watchdog(newest + self.cfg.max_state_age_s)
            return
        if not self.stale:
            self._enter_stale(f"no state for {now - newest:.2f} s (safety.max_state_age_s = "
                              f"{self.cfg.max_state_age_s:g})")
        self._stale_tick(now)
        self._arm_watchdog(now + min(self.stats.period_s, 0.02))

    def _enter_stale(self, why: str) -> None:
        if not self.failsafe.state_lost(time.perf_counter()):
            return
        self.stats.stale_events += 1
        if self.engaged:
            self.say(f"state lost: {why}; learning frozen, level hover setpoint, "
                     f"{self.cfg.failsafe_action} in {self.cfg.failsafe_after_s:g} s unless state returns")
        if self._watchdog is None and self._loop is not None:
            self._arm_watchdog(time.perf_counter())

    def _stale_tick(self, now: float) -> None:
        if self.phase in (Phase.CONNECTING, Phase.PRESTREAM, Phase.DONE):
            return
        s = self.last_sample
        self.stats.failsafe_setpoints += 1
        # on the ground: level at zero thrust (a hover thrust would take off); in the air: the level hover
        sp = ground_setpoint(self.cfg, s, 0.0) if self.phase in GROUND_PHASES and s is not None \
            else hover_setpoint(self.cfg, s)
        self._send_setpoint(sp, s.t_s if s is not None else 0.0)
        if self.failsafe.stale_action_due(now, self.engaged):
            self._start_failsafe(f"state stale for {self.cfg.failsafe_after_s:g} s")

    def _leave_stale(self, s: StateSample) -> None:
        lost_for = self.failsafe.state_back(time.perf_counter())
        if self.phase not in (Phase.CONNECTING, Phase.PRESTREAM):
            self.say(f"state back after {lost_for:.2f} s (t = {s.t_s:.2f} s)")
        if self._watchdog is None:
            self._arm_watchdog(s.arrival_s + self.cfg.max_state_age_s)

    def _start_failsafe(self, why: str) -> None:
        self.failsafe.command_action()
        assert self._loop is not None
        self._failsafe_task = self._loop.create_task(self._command_failsafe(why))

    async def _command_failsafe(self, why: str) -> None:
        action = self.cfg.failsafe_action
        self.say(f"{why}: commanding {action}")
        try:
            await self.set_mode(action, f"our failsafe: {why}")
            self.say(f"failsafe: {action} acknowledged")
        except ServiceError as exc:
            self.say(f"failsafe: {exc}")

    # ------------------------------------------------------------------------------------------ waiting

    def _check_waiters(self) -> None:
        for w in list(self._waiters):
            if w.future.done():
                self._waiters.remove(w)
            elif w.predicate():
                w.future.set_result(None)
                self._waiters.remove(w)

    async def until(self, predicate: Callable[[], bool], timeout_s: float | None, what: str) -> None:
        """Wait until ``predicate()`` holds (checked on each step, heartbeat and state event)."""
        if predicate():
            return
        assert self._loop is not None
        w = _Waiter(predicate, self._loop.create_future())
        self._waiters.append(w)
        try:
            await wait_future(w.future, timeout_s)
        except asyncio.TimeoutError:
            raise ServiceError(f"timed out after {timeout_s:g} s waiting for {what}") from None
        finally:
            if w in self._waiters:
                self._waiters.remove(w)

    def vehicle_time(self) -> float:
        return self.last_sample.t_s if self.last_sample is not None else -math.inf

    # ------------------------------------------------------------------------------------------ commands

    def in_mode(self, request: Any) -> bool:
        return self.view.in_mode(request)

    def with_signing_diagnosis(self, message: str) -> str:
        """``message``, plus why signing explains it when it does (the vehicle signs differently)."""
        problem = signature_problem(self.link.mav, self.cfg.target_system) if self.link is not None else None
        return f"{message}: {problem}" if problem else message

    async def command(self, command: int, *params: float) -> int:
        assert self.commands is not None
        try:
            return await self.commands.send(command, *params, timeout_s=self.cfg.command_timeout_s,
                                            retries=self.cfg.command_retries)
        except CommandTimeoutError as exc:
            raise ServiceError(self.with_signing_diagnosis(str(exc))) from None

    async def command_until(self, command: int, params: tuple[float, ...], shown: Callable[[], bool],
                             what: str) -> int:
        """Send ``command`` every ``command_timeout_s`` until it is acknowledged or the heartbeat shows its
        effect (``shown()``: the vehicle's mode or armed flag; an ACK lost on the way back is no failure),
        for at most ``mission.command_deadline_s``. Returns the MAV_RESULT (ACCEPTED when only shown)."""
        assert self.commands is not None and self._loop is not None
        loop = self._loop
        deadline = loop.time() + self.cfg.command_deadline_s
        seen = _Waiter(shown, loop.create_future())
        self._waiters.append(seen)
        tries = 0
        try:
            while not shown():
                remaining = deadline - loop.time()
                if remaining <= 0.0:
                    raise ServiceError(f"{command_name(command)}: no COMMAND_ACK from {self.cfg.target_system}/"
                                       f"{self.vehicle_component} and the heartbeat does not show {what} after "
                                       f"{tries} tries in {self.cfg.command_deadline_s:g} s")
                ack = self.commands.send_once(command, *params, confirmation=tries)
                tries += 1
                try:
                    await asyncio.wait((ack, seen.future), timeout=min(self.cfg.command_timeout_s, remaining))
                finally:
                    self.commands.discard(command, ack)
                if ack.done() and not seen.future.done():
                    return ack.result()
            return _ACCEPTED
        finally:
            if seen in self._waiters:
                self._waiters.remove(seen)

    async def set_mode(self, action: str, why: str) -> None:
        """Command ``"hold"`` or ``"land"`` (``why``: how the mode change is reported when the vehicle leaves
        OFFBOARD for it); done when acknowledged or when the heartbeat shows the mode."""
        assert self.flavor is not None
        request = self.flavor.mode(action)
        self.commanded_mode = (request.custom_mode, why)
        asked_s = time.perf_counter()
        result = await self.command_until(mavlink2.MAV_CMD_DO_SET_MODE, request.params,
                                           lambda: self.in_mode(request), request.name)
        if result != _ACCEPTED:
            said = self.text_since(asked_s)
            raise ServiceError(f"{request.name} refused ({result_name(result)})"
                               + (f"; vehicle says: {said}" if said else ""))

    async def read_param(self, name: str, timeout_s: float = 2.0, tries: int = 3) -> float:
        """PARAM_REQUEST_READ → the value (retried ``tries`` times)."""
        return await self._param_exchange(
            name, lambda component: mavlink2.MAVLink_param_request_read_message(
                self.cfg.target_system, component, name.encode(), -1), timeout_s, tries, f"after {tries} requests")

    async def write_param(self, name: str, value: float, timeout_s: float = 2.0, tries: int = 3) -> float:
        """PARAM_SET of a REAL32 parameter → the value the vehicle's PARAM_VALUE echo says it now has (retried
        ``tries`` times; the caller compares it with ``value``: a vehicle refusing a value echoes its own)."""
        return await self._param_exchange(
            name, lambda component: mavlink2.MAVLink_param_set_message(
                self.cfg.target_system, component, name.encode(), float(value), mavlink2.MAV_PARAM_TYPE_REAL32),
            timeout_s, tries, f"answering PARAM_SET after {tries} tries")

    async def _param_exchange(self, name: str, message: Callable[[int], mavlink2.MAVLink_message], timeout_s: float,
                              tries: int, unanswered: str) -> float:
        """Send ``message(component)`` until a PARAM_VALUE for ``name`` answers (``tries`` times): its value;
        ``unanswered`` ends the error when none does."""
        assert self.link is not None and self._loop is not None
        for _ in range(tries):
            fut: asyncio.Future[float] = self._loop.create_future()
            self._param_waiters[name] = fut
            self.link.send(message(self.vehicle_component or 1))
            with contextlib.suppress(asyncio.TimeoutError):
                return await wait_future(fut, timeout_s)
        raise ServiceError(f"parameter {name}: no PARAM_VALUE {unanswered}")

    # ------------------------------------------------------------------------------------------ mission

    async def fly(self) -> FlightResult:
        """Fly the mission (``offboard.service.mission.Mission``): discover, stream, arm (if asked), engage
        offboard, fly the trajectory, hold, then the end action.

        Cancelling the task (Ctrl-C, SIGTERM) leaves the vehicle in ``exit_action`` (acknowledged) when it was
        ours. Returns the result and the flight's metrics; never raises for mission failures.
        """
        return await Mission(self).fly()

    # ------------------------------------------------------------------------------------------ metrics

    def metrics(self) -> dict[str, Any]:
        """RMS tracking error per axis over the trajectory, loop timing, link and filter counters."""
        out: dict[str, Any] = dict(self.tracking.summary())
        for phase, errors in self.phase_tracking.items():
            summary = errors.summary()
            if summary:
                out[f"{phase.value}_rms_m"] = summary["rms_norm_m"]
                out[f"{phase.value}_max_error_m"] = summary["max_error_m"]
        if self.liftoff is not None:
            out["liftoff_t_s"], out["liftoff_thrust"] = self.liftoff.t_s, self.liftoff.thrust
        if math.isfinite(self.touchdown_s):
            out["touchdown_t_s"] = self.touchdown_s
        if self.trajectory_timing is not None:
            out["trajectory_sim_s"], out["trajectory_wall_s"] = self.trajectory_timing
        out["loop"] = self.stats.summary()
        if self.link is not None:
            out["link"] = self.link.stats.as_dict()
        out["resumes"] = self.resumes
        out["ignored_other_system"] = self.ignored_other_system
        out["ignored_other_component"] = self.ignored_other_component
        out["before_heartbeat"] = self.before_heartbeat
        out["autopilot"] = self.flavor.name if self.flavor else None
        out["final_mode"] = self.view.mode_name() if self.custom_mode is not None else None
        out["output"] = self.cfg.output
        return out
