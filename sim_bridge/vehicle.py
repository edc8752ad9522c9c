"""The PX4-like vehicle: modes, arming, offboard rules, commands, parameters, telemetry, inner loops.

Pure and clock-free: the I/O layer feeds decoded pymavlink messages with :meth:`Vehicle.handle` (which
returns the replies), advances simulated time one fixed step at a time with :meth:`Vehicle.step`, and
collects due telemetry and queued status texts with :meth:`Vehicle.poll`. Every time field of what it sends
follows ``Vehicle.time_s`` (simulated seconds since boot).

What follows PX4 (>= 1.14) and what is simplified is listed in ``docs/emulator.md``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

from offboard import frames
from sim_bridge import telemetry as tm
from sim_bridge.config import SimConfig
from sim_bridge.control import (
    AttitudeGains,
    PositionController,
    PositionGains,
    PositionSetpoint,
    RateController,
    attitude_rate_setpoint,
)
from sim_bridge.params import ParamStore, decode_value, default_specs, encode_value
from sim_bridge.plants import Plant, TrueState
from sim_bridge.px4 import Mode, mode_from_main_sub, mode_name

log = logging.getLogger("sim_bridge")

Message = mav.MAVLink_message

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: force (PX4)
LANDED_CONFIRM_S = 0.3
MAX_RATE_SETPOINT_RAD_S = 30.0
MAX_POSITION_M = 1e5
MAX_VELOCITY_M_S = 100.0
MAX_ACCEL_M_S2 = 100.0

STREAM_IDS: dict[str, int] = {name: getattr(mav, f"MAVLINK_MSG_ID_{name}") for name in (
    "HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
    "ODOMETRY", "HIGHRES_IMU", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "HOME_POSITION", "BATTERY_STATUS",
    "ATTITUDE_TARGET")}
STREAM_NAMES = {v: k for k, v in STREAM_IDS.items()}
POSITION_STREAMS = ("LOCAL_POSITION_NED", "ODOMETRY", "GLOBAL_POSITION_INT", "HOME_POSITION")


@dataclass
class _Stream:
    default_interval_s: float  # 0 = off
    interval_s: float
    next_due_s: float


@dataclass
class AttitudeSetpoint:
    """SET_ATTITUDE_TARGET, decoded: attitude and/or body rates, normalized thrust (0..1)."""

    q_ned_frd: np.ndarray | None
    rates_frd_rad_s: np.ndarray | None
    thrust: float | None


@dataclass
class ActuatorSetpoint:
    """SET_ACTUATOR_CONTROL_TARGET group 0, in SI: thrust (N) and body torque (N·m)."""

    thrust_n: float
    torque_frd_nm: np.ndarray


Setpoint = AttitudeSetpoint | PositionSetpoint | ActuatorSetpoint


class Vehicle:
    """A PX4-like multicopter over a plant. See the module docstring for the calling convention."""

    def __init__(self, cfg: SimConfig, plant: Plant | None = None) -> None:
        self.cfg = cfg
        self.plant = cfg.build_plant() if plant is None else plant
        self.sensors = cfg.build_sensors()
        self.system_id = cfg.vehicle.system_id
        self.component_id = cfg.vehicle.component_id
        self.params = ParamStore(default_specs())
        for name, value in cfg.vehicle.params.items():
            problem = self.params.set(name, value)
            if problem:
                raise ValueError(f"{cfg.source}: vehicle.params.{name}: {problem}")
        # values derived from the parameters, rebuilt when ParamStore.version moves
        self._gains_version = -1
        self._att_gains: AttitudeGains | None = None
        self._pos_gains: PositionGains | None = None
        self._rate_gains = (0.0, 0.0, 0.0, 0.0)
        self.dt_s = cfg.plant.dt_s
        self.time_s = 0.0
        self.step_count = 0
        self.counters: Counter[str] = Counter()
        self._outbox: list[Message] = []
        self.streams = {name: _Stream(_interval(hz), _interval(hz), 0.0)
                        for name, hz in cfg.vehicle.streams_hz.items()}
        # status
        self.mode = Mode.AUTO_LOITER
        self.armed = False
        self.armed_since_s = 0.0
        self.has_flown = False
        self.landed = True
        self._ground_s = LANDED_CONFIRM_S
        self._landed_since_s = 0.0
        self.home_ned_m: np.ndarray | None = None
        self._estimator_init_s = cfg.vehicle.estimator_init_s
        self.consumed_mah = 0.0
        self.current_a = 0.0
        # offboard
        self.setpoint: Setpoint | None = None
        self.last_setpoint_s = -math.inf
        self.offboard_loss_events = 0
        # controllers
        nominal = self.plant.nominal
        self.rate_ctrl = RateController(nominal.inertia_kg_m2, self.plant.limits.max_torque_nm, 0.0, 0.0, 0.0)
        self.pos_ctrl = PositionController(self._position_gains(), nominal.gravity_m_s2)
        self._hold_sp: PositionSetpoint | None = None
        self._takeoff_alt_d_m = 0.0
        self.q_sp = np.array([1.0, 0.0, 0.0, 0.0])
        self.rate_sp = np.zeros(3)
        self.thrust_sp = 0.0
        self.thrust_cmd_n = 0.0
        self.torque_cmd_nm = np.zeros(3)
        self.truth = self.plant.true_state()
        self.estimate = self.sensors.measure(self.truth)
        self._gcs: tuple[int, int] | None = None
        # poll(): the earliest time a stream not in the last ``force`` is due (-inf: recompute)
        self._poll_force: tuple[str, ...] = ()
        self._next_due_s = -math.inf
        if cfg.vehicle.airborne:
            self._start_airborne()

    def _start_airborne(self) -> None:
        """The state of a vehicle a pilot has armed and flown up: armed, in the air, holding in the start mode.

        The estimator has long initialized (position valid from t = 0), home is the ground point below the start
        position, and the hold setpoint is where the vehicle is (it starts at rest at hover thrust).
        """
        self._estimator_init_s = 0.0
        self.mode = Mode.POSCTL if self.cfg.vehicle.start_mode == "position" else Mode.AUTO_LOITER
        self.armed = True
        self.has_flown = True
        self.landed = False
        self._ground_s = 0.0
        p = self.estimate.position_ned_m
        self.home_ned_m = np.array([p[0], p[1], 0.0])

    # ------------------------------------------------------------------------------------------ status

    @property
    def position_valid(self) -> bool:
        """PX4's "valid local/global position estimate": true once the estimator has initialized."""
        return self.time_s >= self._estimator_init_s - 1e-12

    @property
    def offboard_signal(self) -> bool:
        """Setpoints are arriving (the last valid one is younger than COM_OF_LOSS_T)."""
        return self.time_s - self.last_setpoint_s <= self.params["COM_OF_LOSS_T"]

    @property
    def landed_state(self) -> int:
        if self.landed:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.armed and self.mode is Mode.AUTO_TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
        if self.armed and self.mode is Mode.AUTO_LAND:
            return mav.MAV_LANDED_STATE_LANDING
        return mav.MAV_LANDED_STATE_IN_AIR

    def base_mode(self) -> int:
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.mode is Mode.POSCTL:
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif self.mode.main == 4:
            flags |= mav.MAV_MODE_FLAG_AUTO_ENABLED
        if self.armed:
            flags |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def heartbeat(self) -> Message:
        return tm.heartbeat(self.mode.custom_mode, self.base_mode(), self.armed)

    # ------------------------------------------------------------------------------------------ input

    def handle(self, msg: Message, now_s: float | None = None) -> list[Message]:
        """Process one decoded message received at simulated time ``now_s`` (default: ``time_s``).

        Returns what to send back (acks, parameter values, requested messages, status texts). Never raises on
        a bad message: it is counted in ``counters`` and logged.
        """
        now = self.time_s if now_s is None else now_s
        kind = msg.get_type()
        handler = _HANDLERS.get(kind)
        try:
            if handler is None:
                self.counters[f"rx_ignored.{kind}"] += 1
            else:
                handler(self, msg, now)
        except (ValueError, TypeError, AttributeError, IndexError, OverflowError) as exc:
            self._reject("rx_error", f"{kind}: {exc}")
        return self._drain()

    def _for_us(self, msg: Message, component_required: bool = True) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, self.system_id) or (component_required and tc not in (0, self.component_id)):
            self.counters["rx_other_target"] += 1
            return False
        return True

    def _reject(self, counter: str, text: str) -> None:
        self.counters[counter] += 1
        n = self.counters[counter]
        if n <= 5 or n % 100 == 0:
            log.warning("sim_bridge: %s (%s #%d)", text, counter, n)

    def _text(self, severity: int, text: str) -> None:
        log.info("sim_bridge: STATUSTEXT %s", text)
        self._outbox.append(mav.MAVLink_statustext_message(severity, text[:50].encode()))

    def _drain(self) -> list[Message]:
        out, self._outbox = self._outbox, []
        return out

    # -- setpoints

    def _on_set_attitude_target(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        mask = m.type_mask
        q = rates = thrust = None
        if not mask & 128:
            q0, q1, q2, q3 = m.q
            n = math.nan
            if math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2) and math.isfinite(q3):
                q = np.array((q0, q1, q2, q3), float)
                n = math.sqrt(q.dot(q))  # what np.linalg.norm computes, without its overhead
            if not 0.5 < n < 1.5:
                return self._reject("rx_bad_setpoint", f"SET_ATTITUDE_TARGET: invalid quaternion {list(m.q)}")
            q = q / n
        if (mask & 7) != 7:
            r = (0.0 if mask & 1 else float(m.body_roll_rate), 0.0 if mask & 2 else float(m.body_pitch_rate),
                 0.0 if mask & 4 else float(m.body_yaw_rate))
            if not all(math.isfinite(v) and abs(v) <= MAX_RATE_SETPOINT_RAD_S for v in r):
                return self._reject("rx_bad_setpoint", "SET_ATTITUDE_TARGET: invalid body rates")
            rates = np.array(r)
        if not mask & 64:
            thrust = float(m.thrust)
            body = getattr(m, "thrust_body", None)
            if mask & 32 and body is not None:
                thrust = -float(body[2])
            if not (math.isfinite(thrust) and -1e-6 <= thrust <= 1.0 + 1e-6):
                return self._reject("rx_bad_setpoint", f"SET_ATTITUDE_TARGET: thrust {thrust} outside 0..1")
            thrust = min(max(thrust, 0.0), 1.0)
        if q is None and rates is None:
            return self._reject("rx_bad_setpoint", "SET_ATTITUDE_TARGET: neither attitude nor rates")
        self._accept_setpoint(AttitudeSetpoint(q, rates, thrust), now)

    def _on_set_position_target_local_ned(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        if m.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
            return self._reject("rx_bad_setpoint", f"SET_POSITION_TARGET_LOCAL_NED: frame {m.coordinate_frame}"
                                " not supported (use MAV_FRAME_LOCAL_NED)")
        mask = m.type_mask

        def part(bits: tuple[int, int, int], values: tuple[float, float, float], limit: float) -> np.ndarray | None:
            v = np.array(values, float)
            ignored = np.array([bool(mask & b) for b in bits])
            used = v[~ignored]
            if np.any(~np.isfinite(used)) or np.any(np.abs(used) > limit):
                return None
            v[ignored] = math.nan
            return v

        pos = part((1, 2, 4), (m.x, m.y, m.z), MAX_POSITION_M)
        vel = part((8, 16, 32), (m.vx, m.vy, m.vz), MAX_VELOCITY_M_S)
        acc = part((64, 128, 256), (m.afx, m.afy, m.afz), MAX_ACCEL_M_S2)
        if pos is None or vel is None or acc is None:
            return self._reject("rx_bad_setpoint", "SET_POSITION_TARGET_LOCAL_NED: NaN or out-of-range value")
        if mask & 0x200:
            return self._reject("rx_bad_setpoint", "SET_POSITION_TARGET_LOCAL_NED: force setpoints unsupported")
        if np.all(np.isnan(pos)) and np.all(np.isnan(vel)) and np.all(np.isnan(acc)):
            return self._reject("rx_bad_setpoint", "SET_POSITION_TARGET_LOCAL_NED: nothing to control")
        keep = self.setpoint.yaw_rad if isinstance(self.setpoint, PositionSetpoint) else self._yaw()
        yaw = keep if mask & 0x400 else float(m.yaw)
        yaw_rate = 0.0 if mask & 0x800 else float(m.yaw_rate)
        if not (math.isfinite(yaw) and math.isfinite(yaw_rate) and abs(yaw_rate) < MAX_RATE_SETPOINT_RAD_S):
            return self._reject("rx_bad_setpoint", "SET_POSITION_TARGET_LOCAL_NED: invalid yaw or yaw rate")
        self._accept_setpoint(PositionSetpoint(pos, vel, acc, float(frames.wrap_pi(yaw)), yaw_rate), now)

    def _on_set_actuator_control_target(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        if m.group_mlx != 0:
            return self._reject("rx_bad_setpoint", f"SET_ACTUATOR_CONTROL_TARGET: group {m.group_mlx} unsupported")
        c = np.array(m.controls[:4], float)
        if not np.all(np.isfinite(c)) or np.any(np.abs(c[:3]) > 1.0 + 1e-6) or not -1e-6 <= c[3] <= 1.0 + 1e-6:
            return self._reject("rx_bad_setpoint", "SET_ACTUATOR_CONTROL_TARGET: controls NaN or outside range")
        lim = self.plant.limits
        tau_max = np.array([self.params["SIM_TAU_MAX_R"], self.params["SIM_TAU_MAX_P"],
                            self.params["SIM_TAU_MAX_Y"]])
        sp = ActuatorSetpoint(float(np.clip(c[3], 0.0, 1.0)) * self.params["SIM_THR_MAX_N"],
                              np.clip(c[:3], -1.0, 1.0) * tau_max)
        sp.thrust_n = min(sp.thrust_n, lim.max_thrust_n)
        self._accept_setpoint(sp, now)

    def _accept_setpoint(self, sp: Setpoint, now: float) -> None:
        self.counters["rx_setpoints"] += 1
        if type(sp) is not type(self.setpoint):
            self.rate_ctrl.reset()
            self.pos_ctrl.reset()
        self.setpoint = sp
        self.last_setpoint_s = now

    # -- commands

    def _on_command_long(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        params = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]
        self._command(m, m.command, params)

    def _on_command_int(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        params = [m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z]
        self._command(m, m.command, params)

    def _command(self, m: Message, command: int, p: list[float]) -> None:
        handler = _COMMANDS.get(command)
        mark = len(self._outbox)  # the ack goes before any status text the command produced
        if handler is None:
            self.counters["rx_unsupported_command"] += 1
            log.info("sim_bridge: command %d unsupported", command)
            result = mav.MAV_RESULT_UNSUPPORTED
            extra: list[Message] = []
        else:
            result, extra = handler(self, p)
        self._outbox.insert(mark, mav.MAVLink_command_ack_message(command, result, 0, 0, m.get_srcSystem(),
                                                                  m.get_srcComponent()))
        self._outbox.extend(extra)

    def _cmd_arm_disarm(self, p: list[float]) -> tuple[int, list[Message]]:
        if not math.isfinite(p[0]) or p[0] not in (0.0, 1.0):
            return mav.MAV_RESULT_DENIED, []
        force = math.isfinite(p[1]) and int(p[1]) == FORCE_MAGIC
        if p[0] == 1.0:
            return self.arm(force), []
        return self.disarm(force), []

    def arm(self, force: bool = False) -> int:
        """PX4's arming rules (pre-arm checks unless forced); returns the MAV_RESULT."""
        if self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if not force:
            reason = None
            if not self.position_valid:
                reason = "Arming denied: no valid position estimate"
            elif self.mode is Mode.OFFBOARD and not self.offboard_signal:
                reason = "Arming denied: no offboard signal"
            elif self.mode is Mode.AUTO_LAND and self.landed:
                reason = "Arming denied: Land mode"
            if reason:
                self._text(mav.MAV_SEVERITY_CRITICAL, reason)
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = True
        self.armed_since_s = self.time_s
        self.has_flown = not self.landed
        self.home_ned_m = self.estimate.position_ned_m.copy() if self.position_valid else self.home_ned_m
        self.rate_ctrl.reset()
        self.pos_ctrl.reset()
        self._hold_sp = None
        self._text(mav.MAV_SEVERITY_INFO, "Armed by external command")
        self._outbox.append(self.heartbeat())
        return mav.MAV_RESULT_ACCEPTED

    def disarm(self, force: bool = False, reason: str = "Disarmed by external command") -> int:
        if not self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if not (force or self.landed):
            self._text(mav.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = False
        self._text(mav.MAV_SEVERITY_INFO, reason)
        self._outbox.append(self.heartbeat())
        return mav.MAV_RESULT_ACCEPTED

    def _cmd_do_set_mode(self, p: list[float]) -> tuple[int, list[Message]]:
        if not all(math.isfinite(v) for v in p[:3]) or not int(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mav.MAV_RESULT_DENIED, []
        main, sub = int(p[1]), int(p[2])
        mode = mode_from_main_sub(main, sub)
        if mode is None:
            self._text(mav.MAV_SEVERITY_CRITICAL, f"{mode_name(main, sub)} mode not available (emulator)")
            return mav.MAV_RESULT_DENIED, []
        return self.set_mode(mode), []

    def set_mode(self, mode: Mode) -> int:
        """Request a mode as DO_SET_MODE would; returns the MAV_RESULT."""
        if mode is self.mode:
            return mav.MAV_RESULT_ACCEPTED
        if mode is Mode.OFFBOARD and not self.offboard_signal:
            self._text(mav.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        if mode is not Mode.OFFBOARD and not self.position_valid:
            self._text(mav.MAV_SEVERITY_CRITICAL, f"Switching to {mode.label} is currently not available")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self._enter(mode)
        return mav.MAV_RESULT_ACCEPTED

    def _enter(self, mode: Mode) -> None:
        self.mode = mode
        self._hold_sp = None
        if mode is Mode.AUTO_TAKEOFF:
            ground_d = self.home_ned_m[2] if self.home_ned_m is not None else self.estimate.position_ned_m[2]
            self._takeoff_alt_d_m = min(ground_d - self.params["MIS_TAKEOFF_ALT"],
                                        self.estimate.position_ned_m[2])
        self.pos_ctrl.reset()
        self._outbox.append(self.heartbeat())

    def _cmd_takeoff(self, p: list[float]) -> tuple[int, list[Message]]:
        if not self.position_valid:
            return mav.MAV_RESULT_TEMPORARILY_REJECTED, []
        self._enter(Mode.AUTO_TAKEOFF)
        if math.isfinite(p[6]):  # AMSL altitude
            self._takeoff_alt_d_m = -(p[6] - self.cfg.vehicle.home.altitude_m)
        return mav.MAV_RESULT_ACCEPTED, []

    def _cmd_land(self, p: list[float]) -> tuple[int, list[Message]]:
        if not self.position_valid:
            return mav.MAV_RESULT_TEMPORARILY_REJECTED, []
        if self.mode is not Mode.AUTO_LAND:
            self._enter(Mode.AUTO_LAND)
        return mav.MAV_RESULT_ACCEPTED, []

    def _cmd_set_message_interval(self, p: list[float]) -> tuple[int, list[Message]]:
        """PX4's MAV_CMD_SET_MESSAGE_INTERVAL: param1 message id, param2 interval (µs).

        A negative interval turns the stream off, 0 restores the link's default rate (``vehicle.streams_hz``,
        PX4's table for ``vehicle.link_mode``), a positive one sets it. HEARTBEAT (fixed at 1 Hz) and ids the
        emulator does not stream are answered FAILED, as PX4 answers ids it has no stream for.
        """
        if not (math.isfinite(p[0]) and math.isfinite(p[1])):
            return mav.MAV_RESULT_DENIED, []
        msg_id = round(p[0])
        name = STREAM_NAMES.get(msg_id)
        if name is None or name == "HEARTBEAT":
            return mav.MAV_RESULT_FAILED, []
        s = self.streams.setdefault(name, _Stream(0.0, 0.0, self.time_s))
        us = float(p[1])
        if us < -1e-5:
            s.interval_s = 0.0
        elif us > 1e-5:
            s.interval_s = us * 1e-6
        else:
            s.interval_s = s.default_interval_s
        s.next_due_s = self.time_s
        self._next_due_s = -math.inf  # poll() walks every stream again
        return mav.MAV_RESULT_ACCEPTED, []

    def _cmd_get_message_interval(self, p: list[float]) -> tuple[int, list[Message]]:
        name = STREAM_NAMES.get(int(p[0])) if math.isfinite(p[0]) else None
        if name is None:
            return mav.MAV_RESULT_DENIED, []
        s = self.streams.get(name)
        us = -1 if s is None or s.interval_s <= 0.0 else round(float(s.interval_s * 1e6))
        return mav.MAV_RESULT_ACCEPTED, [mav.MAVLink_message_interval_message(int(p[0]), us)]

    def _cmd_request_message(self, p: list[float]) -> tuple[int, list[Message]]:
        if not math.isfinite(p[0]):
            return mav.MAV_RESULT_DENIED, []
        msg_id = int(p[0])
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mav.MAV_RESULT_ACCEPTED, [tm.autopilot_version(self.system_id)]
        name = STREAM_NAMES.get(msg_id)
        if name is None:
            return mav.MAV_RESULT_UNSUPPORTED, []
        msg = self._build(name)
        if msg is None:
            return mav.MAV_RESULT_TEMPORARILY_REJECTED, []
        return mav.MAV_RESULT_ACCEPTED, [msg]

    def _cmd_request_capabilities(self, p: list[float]) -> tuple[int, list[Message]]:
        return mav.MAV_RESULT_ACCEPTED, [tm.autopilot_version(self.system_id)]

    # -- parameters

    def _param_value(self, name: str) -> Message:
        spec = self.params.spec(name)
        return mav.MAVLink_param_value_message(name.encode(), encode_value(spec), spec.mav_type, len(self.params),
                                               self.params.index(name))

    def _on_param_request_list(self, m: Message, now: float) -> None:
        if self._for_us(m):
            self._outbox.extend(self._param_value(n) for n in self.params.names())

    def _on_param_request_read(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        if m.param_index >= 0:
            spec = self.params.by_index(m.param_index)
            name = spec.name if spec else None
        else:
            name = _param_name(m.param_id)
        if name is None or name not in self.params:
            return self._reject("rx_unknown_param", f"PARAM_REQUEST_READ: unknown {m.param_id!r}/{m.param_index}")
        self._outbox.append(self._param_value(name))

    def _on_param_set(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        name = _param_name(m.param_id)
        if name not in self.params:
            return self._reject("rx_unknown_param", f"PARAM_SET: unknown parameter {name!r}")
        value = decode_value(self.params.spec(name), m.param_value, m.param_type)
        problem = self.params.set(name, value)
        if problem:
            self._reject("rx_bad_param", f"PARAM_SET: {problem}")
            self._text(mav.MAV_SEVERITY_WARNING, f"param rejected: {problem}"[:50])
        self._outbox.append(self._param_value(name))

    # -- misc

    def _on_timesync(self, m: Message, now: float) -> None:
        if m.tc1 == 0:
            self._outbox.append(mav.MAVLink_timesync_message(round(float(self.time_s * 1e9)), m.ts1))

    def _on_ping(self, m: Message, now: float) -> None:
        if m.target_system == 0:  # a request (PX4 answers pings addressed to everyone)
            self._outbox.append(mav.MAVLink_ping_message(m.time_usec, m.seq, m.get_srcSystem(),
                                                         m.get_srcComponent()))

    def _on_heartbeat(self, m: Message, now: float) -> None:
        self._gcs = (m.get_srcSystem(), m.get_srcComponent())
        self.counters["rx_heartbeats"] += 1

    # ------------------------------------------------------------------------------------------ time

    def step(self) -> None:
        """Advance simulated time by one fixed step: failsafes, land detector, controllers, plant, sensors."""
        dt = self.dt_s
        self._offboard_watchdog()
        thrust_n, torque = self._control(dt)
        self.thrust_cmd_n, self.torque_cmd_nm = thrust_n, torque
        if self.armed or self.cfg.plant.ground_contact or not self.landed:
            self.plant.step(dt, thrust_n, torque)
        self.time_s = round((self.step_count + 1) * dt, 12)
        self.step_count += 1
        self.truth = self.plant.true_state()
        self.estimate = self.sensors.measure(self.truth)
        self._land_detector(dt)
        self._battery(dt)
        if self.home_ned_m is None and self.position_valid:
            self.home_ned_m = self.estimate.position_ned_m.copy()
            self._outbox.append(self._build("HOME_POSITION"))

    def advance_to(self, time_s: float, max_steps: int = 10_000) -> int:
        """Step while a whole step fits before ``time_s``; returns the number of steps taken."""
        n = 0
        while self.time_s + self.dt_s <= time_s + 1e-9 and n < max_steps:
            self.step()
            n += 1
        return n

    def _offboard_watchdog(self) -> None:
        if self.mode is not Mode.OFFBOARD or self.offboard_signal:
            return
        self.offboard_loss_events += 1
        action = int(self.params["COM_OBL_RC_ACT"])
        if action in (0, 1, 2):
            target, text = Mode.POSCTL, "Position"
        elif action in (3, 4):
            target, text = Mode.AUTO_LAND, "Land"
        elif action == 5:
            target, text = Mode.AUTO_LOITER, "Hold"
        else:
            target, text = Mode.AUTO_LOITER, "Hold"
        if action == 3:
            text = "Land (Return not emulated)"
        self._text(mav.MAV_SEVERITY_CRITICAL, f"Offboard lost: failsafe {text}")
        self._enter(target)
        if action in (6, 7):
            self.disarm(force=True, reason="Offboard lost: " + ("terminated" if action == 6 else "disarmed"))

    def _land_detector(self, dt: float) -> None:
        if self.plant.on_ground() and abs(self.truth.velocity_ned_m_s[2]) < 0.3:
            self._ground_s += dt
        else:
            self._ground_s = 0.0
        was = self.landed
        self.landed = self._ground_s >= LANDED_CONFIRM_S - 1e-9 or (
            not self.cfg.plant.ground_contact and not self.armed and self.landed)
        if not self.cfg.plant.ground_contact and self.armed:
            self.landed = False
        if self.landed and not was:
            self._landed_since_s = self.time_s
            if self.armed:
                self._text(mav.MAV_SEVERITY_INFO, "Landing detected")
        if self.armed and not self.landed:
            self.has_flown = True
        if not self.armed or not self.landed:
            return
        if self.has_flown:
            t = self.params["COM_DISARM_LAND"]
            if t >= 0.0 and self.time_s - self._landed_since_s >= t:
                self.disarm(reason="Disarmed by landing")
        else:
            t = self.params["COM_DISARM_PRFLT"]
            if t > 0.0 and self.time_s - self.armed_since_s >= t:
                self.disarm(reason="Disarmed by auto preflight disarming")

    def _battery(self, dt: float) -> None:
        b = self.cfg.vehicle.battery
        frac = self.thrust_cmd_n / self.plant.limits.max_thrust_n if self.armed else 0.0
        self.current_a = b.idle_current_a + frac * b.max_current_a if self.armed else 0.1
        self.consumed_mah += self.current_a * dt / 3.6

    def battery_remaining(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / self.cfg.vehicle.battery.capacity_mah)

    def battery_voltage(self) -> float:
        b = self.cfg.vehicle.battery
        return b.cells * (b.empty_v_per_cell + (b.full_v_per_cell - b.empty_v_per_cell) * self.battery_remaining())

    # ------------------------------------------------------------------------------------------ control

    def _refresh_gains(self) -> None:
        p = self.params
        self._gains_version = p.version
        self._att_gains = AttitudeGains(np.array([p["MC_ROLL_P"], p["MC_PITCH_P"], p["MC_YAW_P"]]),
                                        np.radians([p["MC_ROLLRATE_MAX"], p["MC_PITCHRATE_MAX"],
                                                    p["MC_YAWRATE_MAX"]]))
        self._pos_gains = self._build_position_gains()
        self._rate_gains = (p["SIM_RATE_P"], p["SIM_RATE_I"], p["SIM_RATE_D"], p["SIM_THR_MAX_N"])

    def _position_gains(self) -> PositionGains:
        """The position controller's gains (a fresh copy: callers may adjust it)."""
        if self._gains_version != self.params.version:
            self._refresh_gains()
        assert self._pos_gains is not None
        return dataclasses.replace(self._pos_gains)

    def _build_position_gains(self) -> PositionGains:
        p = self.params
        return PositionGains(p["MPC_XY_P"], p["MPC_Z_P"], p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_I_ACC"],
                             p["MPC_Z_VEL_P_ACC"], p["MPC_Z_VEL_I_ACC"], p["MPC_XY_VEL_MAX"], p["MPC_Z_VEL_MAX_UP"],
                             p["MPC_Z_VEL_MAX_DN"], math.radians(p["MPC_TILTMAX_AIR"]), p["MPC_THR_MIN"],
                             p["MPC_THR_MAX"], p["MPC_THR_HOVER"])

    def _yaw(self) -> float:
        return float(frames.euler_zyx_from_quat(self.estimate.q_ned_frd)[2])

    def _hold_setpoint(self) -> PositionSetpoint:
        if self._hold_sp is None:
            e = self.estimate
            brake = e.position_ned_m + 0.5 * e.velocity_ned_m_s  # stop near where it is, as PX4 brakes
            self._hold_sp = PositionSetpoint(brake, np.zeros(3), np.full(3, math.nan), self._yaw())
        return self._hold_sp

    def _control(self, dt: float) -> tuple[float, np.ndarray]:
        """Thrust (N) and body torque (N·m) for this step."""
        if not self.armed:
            self.rate_ctrl.reset()
            self.pos_ctrl.reset()
            self.thrust_sp = 0.0
            return 0.0, np.zeros(3)
        e = self.estimate
        mode = self.mode
        sp = self.setpoint
        if mode is Mode.OFFBOARD and isinstance(sp, ActuatorSetpoint):
            return sp.thrust_n, sp.torque_frd_nm.copy()
        if mode is Mode.OFFBOARD and isinstance(sp, AttitudeSetpoint):
            thrust = sp.thrust if sp.thrust is not None else self.thrust_sp
            if sp.q_ned_frd is not None:
                self.q_sp = sp.q_ned_frd
                rate_sp = attitude_rate_setpoint(e.q_ned_frd, sp.q_ned_frd, self._attitude_gains(), sp.rates_frd_rad_s)
            else:
                rate_sp = np.clip(sp.rates_frd_rad_s, -self._attitude_gains().max_rate_rad_s,
                                  self._attitude_gains().max_rate_rad_s)
            return self._rates(rate_sp, thrust, dt)
        if mode is Mode.OFFBOARD and isinstance(sp, PositionSetpoint):
            pos_sp = sp
        elif mode in (Mode.AUTO_LOITER, Mode.POSCTL, Mode.OFFBOARD):
            if self.landed:
                return self._idle()
            pos_sp = self._hold_setpoint()
        elif mode is Mode.AUTO_LAND:
            if self.landed:
                return self._idle()
            h = self._hold_setpoint()
            v_land = self.params["MPC_LAND_SPEED"]
            pos_sp = PositionSetpoint(np.array([h.position_ned_m[0], h.position_ned_m[1], math.nan]),
                                      np.array([0.0, 0.0, v_land]), np.full(3, math.nan), h.yaw_rad)
        else:  # AUTO_TAKEOFF
            h = self._hold_setpoint()
            target = np.array([h.position_ned_m[0], h.position_ned_m[1], self._takeoff_alt_d_m])
            if abs(e.position_ned_m[2] - self._takeoff_alt_d_m) < 0.15:
                self._enter(Mode.AUTO_LOITER)
                self._hold_sp = PositionSetpoint(target, np.zeros(3), np.full(3, math.nan), h.yaw_rad)
            pos_sp = PositionSetpoint(target, np.zeros(3), np.full(3, math.nan), h.yaw_rad)
        gains = self._position_gains()
        if mode is Mode.AUTO_TAKEOFF:
            gains.z_vel_max_up = min(gains.z_vel_max_up, self.params["MPC_TKO_SPEED"])
        self.pos_ctrl.gains = gains
        q_sp, thrust = self.pos_ctrl.update(pos_sp, e.position_ned_m, e.velocity_ned_m_s, dt)
        self.q_sp = q_sp
        ff = np.array([0.0, 0.0, pos_sp.yaw_rate_rad_s])
        rate_sp = attitude_rate_setpoint(e.q_ned_frd, q_sp, self._attitude_gains(), ff)
        return self._rates(rate_sp, thrust, dt)

    def _idle(self) -> tuple[float, np.ndarray]:
        self.rate_ctrl.reset()
        self.pos_ctrl.reset()
        self.thrust_sp = 0.0
        self._hold_sp = None
        return 0.0, np.zeros(3)

    def _attitude_gains(self) -> AttitudeGains:
        """The attitude loop's gains (shared, not to be modified)."""
        if self._gains_version != self.params.version:
            self._refresh_gains()
        assert self._att_gains is not None
        return self._att_gains

    def _rates(self, rate_sp: np.ndarray, thrust: float, dt: float) -> tuple[float, np.ndarray]:
        self.rate_sp = rate_sp
        self.thrust_sp = float(thrust)
        if self._gains_version != self.params.version:
            self._refresh_gains()
        rc = self.rate_ctrl
        rc.p, rc.i, rc.d, thr_max_n = self._rate_gains
        torque = rc.update(rate_sp, self.estimate.omega_frd_rad_s, dt)
        return self.thrust_sp * thr_max_n, torque

    # ------------------------------------------------------------------------------------------ output

    def published(self) -> tm.Published:
        return tm.Published(self.time_s, self.estimate, self.cfg.vehicle.home, self.home_ned_m, self.position_valid,
                            self.armed)

    def _build(self, name: str) -> Message | None:
        """One message of stream ``name`` now, or None when there is nothing valid to say yet."""
        if name == "ODOMETRY":  # every lockstep step: the short way
            return tm.odometry(self.published()) if self.position_valid else None
        if name in POSITION_STREAMS and not self.position_valid:
            return None
        if name == "HOME_POSITION" and self.home_ned_m is None:
            return None
        p = self.published()
        if name == "HEARTBEAT":
            return self.heartbeat()
        if name == "SYS_STATUS":
            return tm.sys_status(p, self.battery_voltage(), self.current_a, int(100 * self.battery_remaining()), 0.0)
        if name == "EXTENDED_SYS_STATE":
            return tm.extended_sys_state(self.landed_state)
        if name == "BATTERY_STATUS":
            return tm.battery_status(self.cfg.vehicle.battery, self.battery_voltage(), self.current_a,
                                     self.consumed_mah, int(100 * self.battery_remaining()))
        if name == "ATTITUDE_TARGET":
            return tm.attitude_target(self.time_s, self.q_sp, self.rate_sp, self.thrust_sp)
        return _BUILDERS[name](p)

    def poll(self, force: tuple[str, ...] = ()) -> list[Message]:
        """Queued messages plus every stream due at ``time_s`` (and the ``force``d ones, e.g. ODOMETRY)."""
        out = self._drain()
        now = self.time_s
        if force == self._poll_force and now < self._next_due_s - 1e-9:
            # Nothing but the forced messages (lockstep's per-step ODOMETRY): no walk over every stream.
            for name in force:
                s = self.streams.get(name)
                if s is not None and s.interval_s > 0.0 and now >= s.next_due_s - 1e-9:
                    s.next_due_s += s.interval_s
                    if s.next_due_s <= now:
                        s.next_due_s = now + s.interval_s
                msg = self._build(name)
                if msg is not None:
                    out.append(msg)
            return out
        for name, s in self.streams.items():
            due = s.interval_s > 0.0 and now >= s.next_due_s - 1e-9
            if due or name in force:
                msg = self._build(name)
                if msg is not None:
                    out.append(msg)
                if due:
                    s.next_due_s += s.interval_s
                    if s.next_due_s <= now:
                        s.next_due_s = now + s.interval_s
        for name in force:
            if name not in self.streams:
                msg = self._build(name)
                if msg is not None:
                    out.append(msg)
        self._poll_force = force
        self._next_due_s = min((s.next_due_s for name, s in self.streams.items()
                                if s.interval_s > 0.0 and name not in force), default=math.inf)
        return out

    def true_state(self) -> TrueState:
        """The plant's true state (for tests and logs; clients see the noisy estimate)."""
        return self.truth


def _interval(rate_hz: float) -> float:
    return 1.0 / rate_hz if rate_hz > 0.0 else 0.0


def _param_name(raw: object) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


_BUILDERS = {
    "ATTITUDE": tm.attitude,
    "ATTITUDE_QUATERNION": tm.attitude_quaternion,
    "LOCAL_POSITION_NED": tm.local_position_ned,
    "ODOMETRY": tm.odometry,
    "HIGHRES_IMU": tm.highres_imu,
    "GLOBAL_POSITION_INT": tm.global_position_int,
    "GPS_RAW_INT": tm.gps_raw_int,
    "HOME_POSITION": tm.home_position,
}

_HANDLERS = {
    "SET_ATTITUDE_TARGET": Vehicle._on_set_attitude_target,
    "SET_POSITION_TARGET_LOCAL_NED": Vehicle._on_set_position_target_local_ned,
    "SET_ACTUATOR_CONTROL_TARGET": Vehicle._on_set_actuator_control_target,
    "COMMAND_LONG": Vehicle._on_command_long,
    "COMMAND_INT": Vehicle._on_command_int,
    "PARAM_REQUEST_LIST": Vehicle._on_param_request_list,
    "PARAM_REQUEST_READ": Vehicle._on_param_request_read,
    "PARAM_SET": Vehicle._on_param_set,
    "TIMESYNC": Vehicle._on_timesync,
    "HEARTBEAT": Vehicle._on_heartbeat,
    "PING": Vehicle._on_ping,
}

_COMMANDS = {
    mav.MAV_CMD_COMPONENT_ARM_DISARM: Vehicle._cmd_arm_disarm,
    mav.MAV_CMD_DO_SET_MODE: Vehicle._cmd_do_set_mode,
    mav.MAV_CMD_NAV_TAKEOFF: Vehicle._cmd_takeoff,
    mav.MAV_CMD_NAV_LAND: Vehicle._cmd_land,
    mav.MAV_CMD_SET_MESSAGE_INTERVAL: Vehicle._cmd_set_message_interval,
    mav.MAV_CMD_GET_MESSAGE_INTERVAL: Vehicle._cmd_get_message_interval,
    mav.MAV_CMD_REQUEST_MESSAGE: Vehicle._cmd_request_message,
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Vehicle._cmd_request_capabilities,
}
