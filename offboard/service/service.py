"""The offboard service: MAVLink state in, backstepping setpoints out, the PX4 offboard handshake and failsafes.

Data flows one way: link → :mod:`offboard.service.state` → the controller (``offboard.control``) →
:mod:`offboard.service.setpoints` → link. The control step runs in the link's receive callback, on each new
state sample (capped at ``max_rate_hz`` in *vehicle* time, so lockstep flights are deterministic); a watchdog
timer takes over when samples stop (level hover setpoint, learning frozen, then Hold/Land). The mission
(:meth:`OffboardService.fly`) is a coroutine that waits on conditions the step and the heartbeat handler
resolve: it never polls.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard.control.trajectory import MinimumJerk, hover
from offboard.control.types import Command, VehicleState
from offboard.frames import euler_zyx_from_quat
from offboard.link import Endpoint, Link, open_link
from offboard.replicate import TRAJECTORY_COLUMNS
from offboard.service.autopilot import (
    ARDUPILOT,
    GUID_OPTIONS_THRUST_AS_THRUST,
    Flavor,
    ModeRequest,
    command_name,
    flavor_of,
    result_name,
)
from offboard.service.commands import CommandClient, CommandTimeoutError, wait_future
from offboard.service.config import ServiceConfig
from offboard.service.logs import CsvLog, LoopStats
from offboard.service.setpoints import (
    AttitudeSetpoint,
    TorqueSetpoint,
    attitude_setpoint,
    command_is_finite,
    idle_attitude,
    idle_torque,
    level_hover_attitude,
    level_hover_torque,
    torque_setpoint,
)
from offboard.service.state import PairAssembler, RateGate, StateSample, sample_from_odometry

_ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
_ID_HEARTBEAT = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
_ID_ODOMETRY = mavlink2.MAVLINK_MSG_ID_ODOMETRY
_ID_LPN = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_ID_AQ = mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
_ID_ACK = mavlink2.MAVLINK_MSG_ID_COMMAND_ACK
_ID_EXT = mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
_ID_TEXT = mavlink2.MAVLINK_MSG_ID_STATUSTEXT
_ID_PARAM = mavlink2.MAVLINK_MSG_ID_PARAM_VALUE
_PROGRESS_PERIOD_S = 5.0
_UNUSED_STREAMS = (
    mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS,
)
_STATE_TIMEOUT_S = 10.0
_RESUME_FRESH_S = 0.5
_RESUME_MIN_DURATION_S = 5.0
_RESUME_MAX_SPEED_M_S = 0.3  # the new move starts at rest: wait for the vehicle's Hold to brake


class ServiceError(RuntimeError):
    """A mission step failed; ``str()`` is one line telling the user what happened and what to check."""


class Controller(Protocol):
    """What the service needs of ``offboard.control.controller.NeuroAdaptiveBackstepping``."""

    freeze_learning: bool

    def update(self, t_s: float, state: VehicleState | np.ndarray) -> Command: ...

    def set_reference(self, ref: MinimumJerk) -> None: ...

    def restart(self) -> None: ...


class Phase(str, Enum):
    CONNECTING = "connecting"
    PRESTREAM = "prestream"       # setpoints streamed, vehicle not ours yet
    TRAJECTORY = "trajectory"
    HOLD = "hold"                 # at the end point, still in offboard
    LEFT_OFFBOARD = "left"        # the vehicle left offboard (its failsafe, ours, or a pilot)
    ENDING = "ending"             # end action commanded
    DONE = "done"


@dataclass
class FlightResult:
    """What :meth:`OffboardService.fly` returns."""

    ok: bool
    message: str
    metrics: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Waiter:
    predicate: Callable[[], bool]
    future: asyncio.Future[None]


class OffboardService:
    """One vehicle, one link, one controller.

    Parameters
    ----------
    cfg
        Service settings.
    reference
        The trajectory as configured (``ScenarioConfig.reference``); flown from the vehicle's position when
        ``cfg.trajectory_start == "current"``.
    make_controller
        Builds a fresh controller (``NeuroAdaptiveBackstepping.from_config(scenario, mode)``).
    log_dir
        Where ``flight.tlog`` and ``controller.csv`` go (None: no logs).
    say
        One-line progress and warnings for the user.
    """

    def __init__(self, cfg: ServiceConfig, reference: MinimumJerk, make_controller: Callable[[], Controller],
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
        self.phase = Phase.CONNECTING
        # vehicle view
        self.flavor: Flavor | None = None
        self.vehicle_component: int | None = None
        self.armed = False
        self.custom_mode: int | None = None
        self.landed_state = mavlink2.MAV_LANDED_STATE_UNDEFINED
        self.last_text = ""
        self.ignored_other_system = 0
        self.ignored_other_component = 0
        self.heartbeats = 0
        # state and control
        self._pair = PairAssembler()
        self._odometry_seen = False
        self.last_sample: StateSample | None = None
        self._gate = RateGate(cfg.max_rate_hz)
        self._last_step_t = -math.inf
        self._last_step_wall = 0.0
        self._arrival = 0.0
        self.controller: Controller | None = None
        self._active_reference: MinimumJerk | None = None
        self._pending_reference: Callable[[StateSample], MinimumJerk] | None = None
        self._reference_started: asyncio.Future[float] | None = None
        self.trajectory_end_t = math.inf
        self.engaged = False
        self._expected_mode: ModeRequest | None = None
        self.offboard_lost = False
        self._ending = False
        self.stale = False
        self._stale_since = 0.0
        self._fresh_since = 0.0
        self._law_failing_since = math.nan
        self.resumes = 0
        self.failsafe_commanded = False
        self._weights_frozen = False
        self._learning_frozen = True
        self._waiters: list[_Waiter] = []
        self._watchdog: asyncio.TimerHandle | None = None
        self._heartbeat_timer: asyncio.TimerHandle | None = None
        self._status_timer: asyncio.TimerHandle | None = None
        self._failsafe_task: asyncio.Task[None] | None = None
        self._next_progress_t = -math.inf
        self._param_waiters: dict[str, asyncio.Future[float]] = {}
        self._sq_err = np.zeros(3)
        self.trajectory_timing: tuple[float, float] | None = None  # (vehicle s, wall s) from start to end
        self._err_count = 0
        self._max_err = 0.0
        self.csv: CsvLog | None = None
        self.trajectory_csv: CsvLog | None = None  # offboard plot's input (offboard.replicate's columns)
        self.trajectory_t0 = math.nan
        self._loop: asyncio.AbstractEventLoop | None = None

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
        self._send_heartbeat()
        if self.cfg.status_period_s > 0.0:
            self._status_timer = self._loop.call_later(self.cfg.status_period_s, self._send_status)

    async def close(self) -> None:
        """Stop timers, close the link and the logs (flushed)."""
        for timer in (self._heartbeat_timer, self._watchdog, self._status_timer):
            if timer is not None:
                timer.cancel()
        self._heartbeat_timer = self._watchdog = self._status_timer = None
        if self.link is not None and self.cfg.status_period_s > 0.0:
            self.say(self.status_line())
        if self._failsafe_task is not None and not self._failsafe_task.done():
            self._failsafe_task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._failsafe_task
        if self.link is not None:
            await self.link.close()
        for log in (self.csv, self.trajectory_csv):
            if log is not None:
                log.close()

    def rejections(self) -> dict[str, int]:
        """Every input refused so far, by cause: the link's (framing, CRC, unknown id, signature), other
        systems and components, invalid and out-of-order state samples."""
        out = {"bad_crc": 0, "bad_frames": 0, "unknown_id": 0, "bad_signature": 0}
        if self.link is not None:
            ls = self.link.stats
            out.update(bad_crc=ls.rx_bad_crc, bad_frames=ls.rx_bad_frames, unknown_id=ls.rx_unknown_id,
                       bad_signature=ls.rx_bad_signature)
        out.update(other_system=self.ignored_other_system, other_component=self.ignored_other_component,
                   invalid_samples=self.stats.invalid_samples, out_of_order=self.stats.out_of_order)
        return out

    def status_line(self) -> str:
        """One line: phase, steps, and the rejection counters (the periodic status)."""
        r = self.rejections()
        t = self._vehicle_time()
        when = f"t={t:.1f} s" if math.isfinite(t) else "no state yet"
        return (f"status: {when} {self.phase.value}, {self.stats.steps} steps; rejected {sum(r.values())}: "
                + " ".join(f"{k}={v}" for k, v in r.items()))

    def status_text(self) -> str:
        """The same counters in a STATUSTEXT's 50 characters (for the vehicle's GCS)."""
        r = self.rejections()
        text = (f"offb rej {sum(r.values())} crc{r['bad_crc']} frm{r['bad_frames']} id{r['unknown_id']} "
                f"sig{r['bad_signature']} sys{r['other_system']} cmp{r['other_component']} "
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

    def _on_message(self, msg: mavlink2.MAVLink_message, link: Link) -> None:
        arrival = time.perf_counter()
        if msg.get_srcSystem() != self.cfg.target_system:
            self.ignored_other_system += 1
            return
        mid = msg.get_msgId()
        comp = msg.get_srcComponent()
        if mid == _ID_HEARTBEAT:
            self._on_heartbeat(msg, comp)
            return
        if comp != self.vehicle_component:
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
            self.landed_state = msg.landed_state
            self._check_waiters()
        elif mid == _ID_TEXT:
            self.last_text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            self.say(f"vehicle: {self.last_text}")
        elif mid == _ID_PARAM:
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
            fut = self._param_waiters.pop(name, None)
            if fut is not None and not fut.done():
                fut.set_result(float(msg.param_value))

    def _on_heartbeat(self, msg: mavlink2.MAVLink_heartbeat_message, comp: int) -> None:
        if self.vehicle_component is None:
            wanted = self.cfg.target_component
            flavor = flavor_of(msg.autopilot)
            if flavor is None or (wanted != 0 and comp != wanted) or msg.type in (
                    mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER):
                self.ignored_other_component += 1
                return
            self.vehicle_component = comp
            self.flavor = flavor
            if self.commands is not None:
                self.commands.target_component = comp
        elif comp != self.vehicle_component:
            self.ignored_other_component += 1
            return
        self.heartbeats += 1
        self.armed = bool(msg.base_mode & _ARMED)
        if msg.custom_mode != self.custom_mode:
            previous = self.custom_mode
            self.custom_mode = msg.custom_mode
            assert self.flavor is not None
            if previous is not None:
                self.say(f"mode: {self.flavor.mode_name(previous)} -> {self.flavor.mode_name(msg.custom_mode)}")
            self._on_mode_change()
        self._check_waiters()

    def _on_mode_change(self) -> None:
        assert self.flavor is not None and self.custom_mode is not None
        in_offboard = self.flavor.is_mode(self.custom_mode, self.flavor.offboard)
        if self._ending:
            self.engaged = self.engaged and in_offboard
            return
        if self.engaged and not in_offboard and self.phase in (Phase.TRAJECTORY, Phase.HOLD):
            ours = self._expected_mode is not None and self.custom_mode == self._expected_mode.custom_mode
            self.engaged = False
            self.offboard_lost = True
            now = self.flavor.mode_name(self.custom_mode)
            why = "our failsafe" if ours else "its own failsafe or a pilot"
            self.say(f"vehicle left {self.flavor.offboard.name} for {now} ({why}): holding where it is, "
                     "learning frozen")
            self._enter_left_offboard()

    # ------------------------------------------------------------------------------------------ control step

    def _on_sample(self, s: StateSample) -> None:
        if not s.valid:
            self.stats.invalid_samples += 1
            self._enter_stale("NaN/Inf or degenerate state sample")
            return
        if s.t_s <= self._last_step_t:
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
        if gap_s > self.cfg.max_state_age_s and self._active_reference is not None and self.phase in (
                Phase.TRAJECTORY, Phase.HOLD):
            self._restart_law(gap_s)
        self._step(s)

    def _restart_law(self, gap_s: float) -> None:
        """The vehicle's clock moved ``gap_s`` since the last step (a link outage it flew through, a vehicle
        restart): the law restarts on the same reference (clock and integrals afresh, since they would otherwise
        take the whole gap in one step; the learned weights kept)."""
        assert self._active_reference is not None and self.controller is not None
        self.stats.time_gaps += 1
        self.controller.restart()
        self.controller.set_reference(self._active_reference)
        self.say(f"vehicle time jumped {gap_s:.2f} s since the last step: the law restarts on the same reference")

    def _step(self, s: StateSample) -> None:
        cfg = self.cfg
        cmd: Command | None = None
        if self._pending_reference is not None:
            self._start_reference(s)
        sp: AttitudeSetpoint | TorqueSetpoint
        saturated = False
        if self.phase in (Phase.CONNECTING, Phase.PRESTREAM) or self.controller is None:
            yaw = float(euler_zyx_from_quat(s.q_ned_frd)[2])
            sp = idle_attitude(yaw) if cfg.output == "attitude" else idle_torque()
        elif self.phase in (Phase.LEFT_OFFBOARD, Phase.ENDING, Phase.DONE):
            # The vehicle flies itself (Hold, Land): the law is paused (no error integrates); the stream goes
            # on (proof of life for a later re-engagement, and the lockstep clock), level at hover thrust.
            sp = self._hover_setpoint(s)
        else:
            ctrl = self.controller
            ctrl.freeze_learning = self._learning_frozen or self._weights_frozen
            try:
                cmd = ctrl.update(s.t_s, s.paper_state)  # packed (12,): no VehicleState to build and unpack
            except ValueError as exc:  # degenerate force demand, non-finite output
                cmd = None
                self._law_error(exc, s.t_s)
            if cmd is not None and not command_is_finite(cmd):
                cmd = None
                self._law_error(ValueError("non-finite command"), s.t_s)
            if cmd is None:
                sp = self._failsafe_setpoint(s)
            elif cfg.output == "attitude":
                sp = attitude_setpoint(cmd, cfg)
                saturated = sp.tilt_saturated or sp.thrust_saturated
            else:
                sp = torque_setpoint(cmd, cfg)
                saturated = sp.torque_saturated or sp.thrust_saturated
        self._send_setpoint(sp, s.t_s)
        now = time.perf_counter()
        latency_us = (now - self._arrival) * 1e6
        jitter = None
        if self._last_step_t > -math.inf:
            jitter = abs((now - self._last_step_wall) - (s.t_s - self._last_step_t)) * 1e6
        overrun = self.stats.record(latency_us, jitter)
        self._last_step_t, self._last_step_wall = s.t_s, now
        if saturated:
            self.stats.saturated_steps += 1
        if cmd is not None:
            self._after_command(s, cmd)
        if self.csv is not None:
            self._log_row(s, cmd, sp, latency_us, jitter, overrun, saturated)
        if self._waiters:
            self._check_waiters()

    def _law_error(self, exc: ValueError, t_s: float) -> None:
        """The law gave no usable command: hover setpoint now; failsafe when it lasts (in vehicle time)."""
        self.stats.invalid_commands += 1
        self._learning_frozen = True
        if math.isnan(self._law_failing_since):
            self._law_failing_since = t_s
            if self.engaged:
                self.say(f"controller: {exc}; level hover setpoint until it recovers, {self.cfg.failsafe_action} "
                         f"after {self.cfg.failsafe_after_s:g} s")
        if (self.engaged and not self.failsafe_commanded
                and t_s - self._law_failing_since >= self.cfg.failsafe_after_s):
            self.failsafe_commanded = True
            self._failsafe_task = asyncio.get_running_loop().create_task(
                self._command_failsafe(f"no usable command from the law for {self.cfg.failsafe_after_s:g} s"))

    def _after_command(self, s: StateSample, cmd: Command) -> None:
        if not math.isnan(self._law_failing_since):
            self.say(f"controller: usable again after {s.t_s - self._law_failing_since:.2f} s")
            self._law_failing_since = math.nan
            self._learning_frozen = self.stale or self.phase not in (Phase.TRAJECTORY, Phase.HOLD)
        if not self._weights_frozen and max(cmd.w1_norm, cmd.w2_norm) > self.cfg.weight_norm_max:
            self._weights_frozen = True
            self.say(f"network weights reached ‖W‖ = {max(cmd.w1_norm, cmd.w2_norm):.3g} > "
                     f"{self.cfg.weight_norm_max:g} (safety.weight_norm_max): learning frozen for this flight")
        if self.trajectory_csv is not None and self.phase in (Phase.TRAJECTORY, Phase.HOLD):
            p, e = s.position_m, cmd.position_error_m
            tau = cmd.tau_generalized_nm
            self.trajectory_csv.write([s.t_s - self.trajectory_t0, *p, *s.velocity_m_s, *s.eta_rad, p[0] + e[0],
                                       p[1] + e[1], p[2] + e[2], cmd.thrust_n, tau[0], tau[1], tau[2]])
        if self.phase == Phase.TRAJECTORY and s.t_s <= self.trajectory_end_t:
            ex, ey, ez = (float(v) for v in cmd.position_error_m)
            sq = self._sq_err
            sq[0] += ex * ex
            sq[1] += ey * ey
            sq[2] += ez * ez
            self._err_count += 1
            norm = math.sqrt(ex * ex + ey * ey + ez * ez)
            if norm > self._max_err:
                self._max_err = norm
        if s.t_s >= self._next_progress_t and self.phase in (Phase.TRAJECTORY, Phase.HOLD):
            self._next_progress_t = s.t_s + _PROGRESS_PERIOD_S
            p = s.position_m
            self.say(f"t={s.t_s:8.2f} s  {self.phase.value:10s} pos N,E,Up = ({p[0]:6.2f}, {p[1]:6.2f}, {p[2]:6.2f}) m"
                     f"  |e| = {float(np.linalg.norm(cmd.position_error_m)):.3f} m  ‖W1‖ = {cmd.w1_norm:.2f}")

    def _send_setpoint(self, sp: AttitudeSetpoint | TorqueSetpoint, t_s: float) -> None:
        assert self.link is not None
        target_comp = self.vehicle_component or self.cfg.target_component
        if isinstance(sp, AttitudeSetpoint):
            r = sp.body_rates_frd_rad_s
            q = sp.q_ned_frd
            msg: mavlink2.MAVLink_message = mavlink2.MAVLink_set_attitude_target_message(
                int(round(t_s * 1e3)) & 0xFFFFFFFF, self.cfg.target_system, target_comp, sp.type_mask,
                [float(q[0]), float(q[1]), float(q[2]), float(q[3])], float(r[0]), float(r[1]), float(r[2]),
                float(sp.thrust))
        else:
            tau = sp.torque
            msg = mavlink2.MAVLink_set_actuator_control_target_message(
                int(round(t_s * 1e6)), 0, self.cfg.target_system, target_comp,
                [float(tau[0]), float(tau[1]), float(tau[2]), float(sp.thrust), 0.0, 0.0, 0.0, 0.0])
        self.link.send(msg)

    def _failsafe_setpoint(self, s: StateSample | None) -> AttitudeSetpoint | TorqueSetpoint:
        self.stats.failsafe_setpoints += 1
        return self._hover_setpoint(s)

    def _hover_setpoint(self, s: StateSample | None) -> AttitudeSetpoint | TorqueSetpoint:
        if self.cfg.output == "torque":
            return level_hover_torque(self.cfg)
        yaw = float(euler_zyx_from_quat(s.q_ned_frd)[2]) if s is not None and s.valid else 0.0
        return level_hover_attitude(yaw, self.cfg)

    def _log_row(self, s: StateSample, cmd: Command | None, sp: AttitudeSetpoint | TorqueSetpoint,
                 latency_us: float, jitter: float | None, overrun: bool, saturated: bool) -> None:
        nan3 = (math.nan, math.nan, math.nan)
        if cmd is not None:
            e = cmd.position_error_m
            ref = s.position_m + e
            law = (*ref, *e, *cmd.r1, *cmd.r2, cmd.w1_norm, cmd.w2_norm, cmd.thrust_n, *cmd.tau_generalized_nm,
                   *cmd.tau_body_frd_nm, *cmd.eta_desired_rad, *cmd.force_desired_n)
        else:
            law = (*nan3, *nan3, *nan3, *nan3, math.nan, math.nan, math.nan, *nan3, *nan3, *nan3, *nan3)
        if isinstance(sp, AttitudeSetpoint):
            out = (*sp.q_ned_frd, sp.thrust, *nan3)
        else:
            out = (math.nan, math.nan, math.nan, math.nan, sp.thrust, *sp.torque)
        assert self.csv is not None
        self.csv.write([s.t_s, self.phase.value, *s.position_m, *s.velocity_m_s, *s.eta_rad, *s.eta_rate_rad_s,
                        *law, *out, (time.perf_counter() - s.arrival_s) * 1e3, latency_us,
                        math.nan if jitter is None else jitter, overrun, self.stale,
                        self._learning_frozen or self._weights_frozen, saturated])

    # ------------------------------------------------------------------------------------------ references

    def _start_reference(self, s: StateSample) -> None:
        build = self._pending_reference
        assert build is not None
        self._pending_reference = None
        ref = build(s)
        assert self.controller is not None
        self.controller.set_reference(ref)
        self._active_reference = ref
        if self.phase == Phase.TRAJECTORY and math.isnan(self.trajectory_t0):
            self.trajectory_t0 = s.t_s
        if self._reference_started is not None and not self._reference_started.done():
            self._reference_started.set_result(s.t_s)

    def _enter_left_offboard(self) -> None:
        """The vehicle is not ours any more: hold where it is, learning frozen (the vehicle flies itself)."""
        self.phase = Phase.LEFT_OFFBOARD
        self._learning_frozen = True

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
        if self.stale:
            return
        self.stale = True
        self._stale_since = time.perf_counter()
        self.stats.stale_events += 1
        self._learning_frozen = True
        if self.engaged:
            self.say(f"state lost: {why}; learning frozen, level hover setpoint, "
                     f"{self.cfg.failsafe_action} in {self.cfg.failsafe_after_s:g} s unless state returns")
        if self._watchdog is None and self._loop is not None:
            self._arm_watchdog(time.perf_counter())

    def _stale_tick(self, now: float) -> None:
        if self.phase in (Phase.CONNECTING, Phase.PRESTREAM, Phase.DONE):
            return
        s = self.last_sample
        self._send_setpoint(self._failsafe_setpoint(s), s.t_s if s is not None else 0.0)
        if (self.engaged and not self.failsafe_commanded
                and now - self._stale_since >= self.cfg.failsafe_after_s):
            self.failsafe_commanded = True
            self._failsafe_task = asyncio.get_running_loop().create_task(
                self._command_failsafe(f"state stale for {self.cfg.failsafe_after_s:g} s"))

    def _leave_stale(self, s: StateSample) -> None:
        self.stale = False
        self._fresh_since = time.perf_counter()
        lost_for = time.perf_counter() - self._stale_since
        if self.phase in (Phase.TRAJECTORY, Phase.HOLD) and self.engaged:
            self._learning_frozen = False
        if self.phase not in (Phase.CONNECTING, Phase.PRESTREAM):
            self.say(f"state back after {lost_for:.2f} s (t = {s.t_s:.2f} s)")
        if self._watchdog is None:
            self._arm_watchdog(s.arrival_s + self.cfg.max_state_age_s)

    async def _command_failsafe(self, why: str) -> None:
        action = self.cfg.failsafe_action
        self.say(f"{why}: commanding {action}")
        try:
            await self.set_mode(action)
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

    def _vehicle_time(self) -> float:
        return self.last_sample.t_s if self.last_sample is not None else -math.inf

    # ------------------------------------------------------------------------------------------ commands

    def in_mode(self, request: ModeRequest) -> bool:
        return self.custom_mode is not None and self.custom_mode == request.custom_mode

    async def _command(self, command: int, *params: float) -> int:
        assert self.commands is not None
        try:
            return await self.commands.send(command, *params, timeout_s=self.cfg.command_timeout_s,
                                            retries=self.cfg.command_retries)
        except CommandTimeoutError as exc:
            raise ServiceError(str(exc)) from None

    async def _command_until(self, command: int, params: tuple[float, ...], shown: Callable[[], bool],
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

    async def set_mode(self, action: str) -> None:
        """Command ``"hold"`` or ``"land"``; done when acknowledged or when the heartbeat shows the mode."""
        assert self.flavor is not None
        request = self.flavor.mode(action)
        self._expected_mode = request
        result = await self._command_until(mavlink2.MAV_CMD_DO_SET_MODE, request.params,
                                           lambda: self.in_mode(request), request.name)
        if result != _ACCEPTED:
            raise ServiceError(f"{request.name} refused ({result_name(result)})"
                               + (f"; vehicle says: {self.last_text}" if self.last_text else ""))

    async def read_param(self, name: str, timeout_s: float = 2.0, tries: int = 3) -> float:
        """PARAM_REQUEST_READ → the value (retried ``tries`` times)."""
        assert self.link is not None and self._loop is not None
        for _ in range(tries):
            fut: asyncio.Future[float] = self._loop.create_future()
            self._param_waiters[name] = fut
            self.link.send(mavlink2.MAVLink_param_request_read_message(
                self.cfg.target_system, self.vehicle_component or 1, name.encode(), -1))
            with contextlib.suppress(asyncio.TimeoutError):
                return await wait_future(fut, timeout_s)
        raise ServiceError(f"parameter {name}: no PARAM_VALUE after {tries} requests")

    async def _vehicle_params(self) -> None:
        """Normalize outputs with the vehicle's own constants when it publishes them: PX4's MPC_THR_HOVER
        (attitude output, hover thrust model) and the emulator's SIM_THR_MAX_N / SIM_TAU_MAX_R/P/Y (torque)."""
        v = self.cfg.vehicle
        try:
            if self.cfg.output == "attitude" and v.thrust_model == "hover":
                hover_thrust = await self.read_param("MPC_THR_HOVER", 1.0, 1)
                if 0.05 <= hover_thrust <= 0.95:
                    v = dataclasses.replace(v, hover_thrust=hover_thrust)
                    self.say(f"hover thrust from the vehicle: MPC_THR_HOVER = {hover_thrust:.3f}")
            elif self.cfg.output == "torque":
                names = ("SIM_THR_MAX_N", "SIM_TAU_MAX_R", "SIM_TAU_MAX_P", "SIM_TAU_MAX_Y")
                values = [await self.read_param(n, 1.0, 1) for n in names]
                if all(x > 0.0 for x in values):
                    v = dataclasses.replace(v, max_thrust_n=values[0], max_torque_nm=np.array(values[1:]))
                    self.say(f"actuator limits from the vehicle: thrust {values[0]:g} N, torques "
                             f"{values[1]:g}, {values[2]:g}, {values[3]:g} N·m")
        except ServiceError:
            self.say(f"vehicle does not publish its limits; using {v.name} from the configuration")
        self.cfg = dataclasses.replace(self.cfg, vehicle=v)

    # ------------------------------------------------------------------------------------------ mission

    async def fly(self) -> FlightResult:
        """Discover, stream, arm (if asked), engage offboard, fly the trajectory, hold, then the end action.

        Cancelling the task (Ctrl-C, SIGTERM) leaves the vehicle in ``exit_action`` (acknowledged) when it was
        ours. Returns the result and the flight's metrics; never raises for mission failures.
        """
        cfg = self.cfg
        ok, message = False, ""
        interrupted = False
        try:
            await self._discover()
            await self._request_streams()
            await self.until(lambda: self.last_sample is not None, _STATE_TIMEOUT_S,
                             "a state sample (ODOMETRY, or LOCAL_POSITION_NED + ATTITUDE_QUATERNION)")
            self.phase = Phase.PRESTREAM
            t_stream = self._vehicle_time()
            await self.until(lambda: self._vehicle_time() >= t_stream + cfg.prestream_s, _STATE_TIMEOUT_S
                             + cfg.prestream_s * 20.0, f"{cfg.prestream_s:g} s of setpoint streaming")
            if cfg.arm:
                await self._arm()
            elif not self.armed:
                self.say("waiting for the vehicle to be armed (pass --arm to arm from here)")
                await self.until(lambda: self.armed, None, "arming")
            await self._fly_trajectory()
            await self._hold_then_end()
            ok, message = True, "flight complete"
        except asyncio.CancelledError:
            interrupted = True
            message = "interrupted"
            raise
        except ServiceError as exc:
            message = str(exc)
        finally:
            if not ok:
                await self._leave_vehicle(cfg.exit_action, "interrupted" if interrupted else "mission failed")
            self.phase = Phase.DONE
            self._result = FlightResult(ok, message, self.metrics())
        return self._result

    async def _discover(self) -> None:
        assert self.link is not None
        await self.until(lambda: self.flavor is not None, self.cfg.discovery_timeout_s,
                         f"a PX4 or ArduPilot heartbeat from system {self.cfg.target_system} on "
                         f"{self.link.endpoint.url}")
        assert self.flavor is not None
        self.say(f"autopilot: {self.flavor.name}, system {self.cfg.target_system} component "
                 f"{self.vehicle_component}")
        if self.flavor is ARDUPILOT and self.cfg.output == "attitude":
            options = int(await self.read_param("GUID_OPTIONS"))
            if not options & GUID_OPTIONS_THRUST_AS_THRUST:
                raise ServiceError("ArduPilot GUID_OPTIONS bit 3 (8) is not set: SET_ATTITUDE_TARGET thrust would "
                                   "be read as a climb rate; set GUID_OPTIONS |= 8 and retry")
        if self.cfg.read_vehicle_params:
            await self._vehicle_params()

    async def _request_streams(self) -> None:
        interval_us = 1e6 / self.cfg.stream_rate
        ids = {"odometry": [_ID_ODOMETRY], "local_position": [_ID_LPN, _ID_AQ]}
        wanted = ids["local_position"] if self.cfg.state_source == "local_position" else ids["odometry"]
        for mid in wanted:
            result = await self._command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mid, interval_us)
            if result != _ACCEPTED:
                if self.cfg.state_source == "auto" and mid == _ID_ODOMETRY:
                    self.say(f"ODOMETRY stream refused ({result_name(result)}): using LOCAL_POSITION_NED + "
                             "ATTITUDE_QUATERNION")
                    for alt in ids["local_position"]:
                        r = await self._command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, alt, interval_us)
                        if r != _ACCEPTED:
                            self.say(f"stream {alt} refused ({result_name(r)}); using what the vehicle sends")
                else:
                    self.say(f"stream {mid} refused ({result_name(result)}); using what the vehicle sends")
        with contextlib.suppress(ServiceError):
            await self._command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, _ID_EXT, 2e5)
        if self.cfg.quiet_streams:
            # Streams the service does not read, off on this link only (PX4 keeps per-link streams): less to
            # decode per control step, and room on slow links.
            unused = list(_UNUSED_STREAMS)
            if wanted == ids["odometry"] and self.cfg.state_source == "auto":
                unused += ids["local_position"]
            refused = 0
            for mid in unused:
                try:
                    refused += await self._command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1.0) != _ACCEPTED
                except ServiceError:
                    refused += 1
            if refused:
                self.say(f"{refused} of {len(unused)} unused streams could not be turned off (harmless)")

    async def _arm(self) -> None:
        if self.armed:
            return
        for attempt in range(1, self.cfg.command_retries + 1):
            result = await self._command_until(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), lambda: self.armed,
                                               "the vehicle armed")
            if result == _ACCEPTED:
                await self.until(lambda: self.armed, 10.0, "the heartbeat to show the vehicle armed")
                self.say("armed")
                return
            self.say(f"arming refused ({result_name(result)}, try {attempt}/{self.cfg.command_retries})"
                     + (f": {self.last_text}" if self.last_text else ""))
            await asyncio.sleep(1.0)
        raise ServiceError("arming refused; check the vehicle's pre-arm checks" +
                           (f" (last message: {self.last_text})" if self.last_text else ""))

    async def _engage_offboard(self) -> None:
        assert self.flavor is not None
        request = self.flavor.offboard
        # A failsafe Hold/Land still being retried (its ACK and heartbeat lost in the outage) must not land
        # after this switch and take the vehicle out of OFFBOARD again.
        task = self._failsafe_task
        if task is not None and not task.done() and task is not asyncio.current_task():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
            self.say("failsafe command abandoned: state is back and the flight resumes")
        for attempt in range(1, self.cfg.offboard_retries + 1):
            result = await self._command_until(mavlink2.MAV_CMD_DO_SET_MODE, request.params,
                                               lambda: self.in_mode(request), request.name)
            if result == _ACCEPTED:
                self.engaged = True
                self.offboard_lost = False
                self.failsafe_commanded = False
                self._expected_mode = None
                self.say(f"{request.name} engaged")
                return
            self.say(f"{request.name} refused ({result_name(result)}, try {attempt}/{self.cfg.offboard_retries}):"
                     f" setpoints are streaming at up to {self.cfg.max_rate_hz:g} Hz"
                     + (f"; vehicle says: {self.last_text}" if self.last_text else "") + "; retrying in 1 s")
            await asyncio.sleep(1.0)
        raise ServiceError(f"{request.name} refused {self.cfg.offboard_retries} times"
                           + (f" (last vehicle message: {self.last_text})" if self.last_text else "")
                           + "; is the setpoint stream reaching the vehicle?")

    async def _start(self, build: Callable[[StateSample], MinimumJerk], phase: Phase) -> float:
        """Install a reference on the next sample; return that sample's time."""
        assert self._loop is not None
        self._reference_started = self._loop.create_future()
        self._pending_reference = build
        self.phase = phase
        self._learning_frozen = False
        try:
            return await wait_future(self._reference_started, _STATE_TIMEOUT_S)
        except asyncio.TimeoutError:
            raise ServiceError(f"no state sample for {_STATE_TIMEOUT_S:g} s to start from") from None

    async def _fly_trajectory(self) -> None:
        template = self.reference_template
        duration = template.tf_s - template.t0_s
        if self.cfg.trajectory_start == "current":
            build = lambda s: template.shifted(s.position_m, s.t_s)  # noqa: E731
        else:
            build = lambda s: template.shifted(template.start_m, s.t_s)  # noqa: E731
        await self._engage_offboard()
        self.controller = self.make_controller()
        t0 = await self._start(build, Phase.TRAJECTORY)
        assert self._active_reference is not None
        end_m = self._active_reference.end_m
        self.trajectory_end_t = t0 + duration
        self.say(f"trajectory started at t = {t0:.2f} s: {duration:g} s to N,E,Up = "
                 f"({end_m[0]:.2f}, {end_m[1]:.2f}, {end_m[2]:.2f}) m")
        wall0 = time.perf_counter()
        while True:
            await self.until(lambda: self._vehicle_time() >= self.trajectory_end_t or self.offboard_lost, None,
                             "the end of the trajectory")
            if not self.offboard_lost:
                self.trajectory_timing = (self._vehicle_time() - t0, time.perf_counter() - wall0)
                return
            await self._resume(end_m)

    async def _resume(self, end_m: np.ndarray) -> None:
        if not self.cfg.resume_after_loss:
            raise ServiceError("vehicle left offboard; not resuming (mission.resume_after_loss: false)")
        if self.resumes >= self.cfg.max_resumes:
            raise ServiceError(f"vehicle left offboard again after {self.resumes} resumptions "
                               f"(mission.max_resumes = {self.cfg.max_resumes}); leaving it in its mode")
        self.resumes += 1
        self.say(f"waiting for fresh state and the vehicle below {_RESUME_MAX_SPEED_M_S:g} m/s to resume")
        await self.until(self._fresh_for_resume, None, "fresh state")
        await self._engage_offboard()
        # The law restarts: its clock and integrals would otherwise jump over the gap in one step; what the
        # networks learned still holds for this vehicle, so the weights are kept.
        assert self.controller is not None
        self.controller.restart()
        self._law_failing_since = math.nan
        remaining = max(self.trajectory_end_t - self._vehicle_time(), _RESUME_MIN_DURATION_S)

        def build(s: StateSample) -> MinimumJerk:
            return MinimumJerk(s.position_m, end_m, s.t_s, s.t_s + remaining, self.reference_template.yaw_rad)

        t0 = await self._start(build, Phase.TRAJECTORY)
        self.trajectory_end_t = t0 + remaining
        self.say(f"resumed at t = {t0:.2f} s: {remaining:.1f} s to the end point from where the vehicle is")

    def _fresh_for_resume(self) -> bool:
        s = self.last_sample
        return (s is not None and not self.stale and self.custom_mode is not None
                and time.perf_counter() - self._fresh_since > _RESUME_FRESH_S
                and float(np.linalg.norm(s.velocity_m_s)) < _RESUME_MAX_SPEED_M_S)

    async def _hold_then_end(self) -> None:
        assert self._active_reference is not None
        end = self._active_reference.end_m
        yaw = self._active_reference.yaw_rad
        t_hold = await self._start(lambda s: hover(end, yaw), Phase.HOLD)
        self.say(f"holding at the end point for {self.cfg.hold_s:g} s")
        await self.until(lambda: self._vehicle_time() >= t_hold + self.cfg.hold_s or self.offboard_lost, None,
                         "the end of the hold")
        action = self.cfg.end_action
        self._learning_frozen = True
        self._ending = True
        await self.set_mode(action)
        self.phase = Phase.ENDING
        self.engaged = False
        self.say(f"{self.flavor.mode(action).name if self.flavor else action} acknowledged")
        if action == "land":
            await self.until(lambda: not self.armed or self.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND,
                             120.0, "landing")
            with contextlib.suppress(ServiceError):
                await self.until(lambda: not self.armed, 10.0, "auto-disarm")
            self.say("landed and disarmed" if not self.armed else "landed (still armed: auto-disarm is off)")

    async def _leave_vehicle(self, action: str, why: str) -> None:
        """On failure or interruption: if the vehicle is (or may be) ours, command ``action`` and report."""
        if self.flavor is None or not (self.engaged or self.in_mode(self.flavor.offboard)):
            return
        try:
            await self.set_mode(action)
            self.say(f"{why}: vehicle left in {self.flavor.mode(action).name} (acknowledged)")
        except ServiceError as exc:
            self.say(f"{why}: could not leave the vehicle in {action}: {exc}; it falls back to its own "
                     "offboard-loss action when setpoints stop")
        self.engaged = False

    # ------------------------------------------------------------------------------------------ metrics

    def metrics(self) -> dict[str, Any]:
        """RMS tracking error per axis over the trajectory, loop timing, link and filter counters."""
        out: dict[str, Any] = {}
        if self._err_count:
            rms = np.sqrt(self._sq_err / self._err_count)
            out.update(rms_x_m=float(rms[0]), rms_y_m=float(rms[1]), rms_z_m=float(rms[2]),
                       rms_norm_m=float(math.sqrt(float(np.sum(self._sq_err)) / self._err_count)),
                       max_error_m=self._max_err, trajectory_samples=self._err_count)
        if self.trajectory_timing is not None:
            out["trajectory_sim_s"], out["trajectory_wall_s"] = self.trajectory_timing
        out["loop"] = self.stats.summary()
        if self.link is not None:
            out["link"] = self.link.stats.as_dict()
        out["resumes"] = self.resumes
        out["ignored_other_system"] = self.ignored_other_system
        out["ignored_other_component"] = self.ignored_other_component
        out["autopilot"] = self.flavor.name if self.flavor else None
        out["output"] = self.cfg.output
        return out
