"""The PX4-like vehicle: a thin composition of the commander, the inner loops, the physics and the telemetry.

* :mod:`sim_bridge.commander`: modes, arming, land detector, offboard-loss failsafe (a table of moves);
* :mod:`sim_bridge.inner_loops` (over :mod:`sim_bridge.control`): the setpoint each mode flies, position →
  attitude → rate loops;
* :mod:`sim_bridge.plants`: the physics (plant, wind);
* :mod:`sim_bridge.estimator`: the state estimate (rate, delay, noise) the vehicle publishes and flies on;
* :mod:`sim_bridge.streams` and :mod:`sim_bridge.telemetry`: what is published when, and its bytes;
* :mod:`sim_bridge.setpoints`: the offboard setpoints decoded from their messages.

This module is the MAVLink front: it dispatches decoded messages (setpoints, commands, parameters) to those
units and steps them in order. Pure and clock-free: the I/O layer feeds decoded pymavlink messages with
:meth:`Vehicle.handle` (which returns the replies), advances simulated time one fixed step at a time with
:meth:`Vehicle.step`, and collects due telemetry and queued status texts with :meth:`Vehicle.poll`. Every time
field of what it sends follows ``Vehicle.time_s`` (simulated seconds since boot).

What follows PX4 (>= 1.14) and what is simplified is listed in ``docs/emulator.md``.
"""

from __future__ import annotations

import logging
import math
from collections import Counter

import numpy as np
from pymavlink.dialects.v20 import common as mav

from offboard.px4.params import decode_value, encode_value
from sim_bridge import telemetry as tm
from sim_bridge import wire
from sim_bridge.commander import Commander, Event
from sim_bridge.config import SimConfig
from sim_bridge.control import PositionSetpoint
from sim_bridge.estimator import Estimator
from sim_bridge.inner_loops import GroundState, InnerLoops, yaw_of
from sim_bridge.land_detector import LandDetectorInput
from sim_bridge.moves import MoveLimits
from sim_bridge.plants import Plant, TrueState
from sim_bridge.px4 import Mode, mode_from_main_sub, mode_name
from sim_bridge.rtl import ReturnToLaunch, RtlGoal, RtlParams
from sim_bridge.setpoints import (
    ActuatorSetpoint,
    Setpoint,
    VehicleAttitudeSetpoint,
    decode_actuator_target,
    decode_attitude_target,
    decode_position_target,
)
from sim_bridge.streams import STREAM_IDS, STREAM_NAMES, Streams

__all__ = ["STREAM_IDS", "STREAM_NAMES", "ActuatorSetpoint", "Message", "Setpoint", "Vehicle",
           "VehicleAttitudeSetpoint"]

log = logging.getLogger("sim_bridge")


class PhysicsDivergedError(RuntimeError):
    """The plant's state became non-finite: on a real vehicle, a crash. ``str()`` is one line saying when."""

Message = mav.MAVLink_message

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: force (PX4)
INT32_MAX = 2**31 - 1  # COMMAND_INT x/y: "not given" (PX4 reads NaN)
NAN_AS_INT = 0x7FF80000  # COMMAND_INT x = y = a float NaN's bits sent as an int: PX4 denies the command
REPOSITION_CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, the only flag PX4 takes
# Commands PX4 has and the emulator does not implement, with the STATUSTEXT that says why (answered UNSUPPORTED)
UNSUPPORTED_WHY = {
    mav.MAV_CMD_DO_LAND_START: "DO_LAND_START: no mission (emulator)",
    mav.MAV_CMD_MISSION_START: "MISSION_START: no mission (emulator)",
}
POSITION_STREAMS = ("LOCAL_POSITION_NED", "ODOMETRY", "GLOBAL_POSITION_INT", "HOME_POSITION")
STATE_STREAMS = ("ODOMETRY", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "ATTITUDE", "GLOBAL_POSITION_INT")


class Vehicle:
    """A PX4-like multicopter over a plant. See the module docstring for the calling convention.

    The emulator's interface: ``handle(msg)``, ``step()``, ``poll(force=...)``, ``time_s``, ``dt_s``,
    ``counters``, ``true_state()``, ``mode``, ``armed``, ``landed``, ``offboard_loss_events``, and
    ``state_sample_ready``: True after a step that made a new estimator sample (every ``1 / estimator.rate_hz``
    of simulated time, 100 Hz by default). State messages (ODOMETRY, LOCAL_POSITION_NED, ATTITUDE_QUATERNION...)
    always carry the latest sample, stamped with the time it describes; a lockstep clock that answers each state
    sample should force ODOMETRY only after such steps. A stream of those messages asked faster than the estimator
    is capped at its rate. Another link's streams (a ground station's) send each sample once too when built as
    ``Streams(rates_hz, vehicle.build_message, vehicle.stream_version)``. ``estimate`` (the latest sample) is read-only;
    the inner loops' state lives in ``loops`` (``q_sp``, ``rate_sp``, ``thrust_sp`` stay readable here).
    """

    def __init__(self, cfg: SimConfig, plant: Plant | None = None) -> None:
        self.cfg = cfg
        self.plant = cfg.build_plant() if plant is None else plant
        self.system_id = cfg.vehicle.system_id
        self.component_id = cfg.vehicle.component_id
        self.params = cfg.build_params()
        self.dt_s = cfg.plant.dt_s
        self.step_count = 0
        self.counters: Counter[str] = Counter()
        self._outbox: list[Message] = []
        rates = dict(cfg.vehicle.streams_hz)
        if cfg.estimator.rate_hz > 0.0:  # a state stream is no faster than the estimator
            for name in STATE_STREAMS:
                if name in rates:
                    rates[name] = min(rates[name], cfg.estimator.rate_hz)
        self.streams = Streams(rates, self.build_message, self.stream_version)
        self.home_ned_m: np.ndarray | None = None
        self.home_yaw_rad = 0.0  # the heading when home was set (Return lands facing it)
        self.rtl: ReturnToLaunch | None = None  # Return's phases while in Return and armed
        self._reposition_cruise_m_s = math.nan  # the last DO_REPOSITION's speed while in Hold (NaN: MPC_XY_CRUISE)
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.setpoint: Setpoint | None = None
        self.truth = self.plant.true_state()
        self.estimator = Estimator(cfg.estimator, cfg.sensors, self.dt_s, self.truth)
        self.imu = self.estimator.imu(self.truth)
        self.state_sample_ready = True
        self.commander = Commander(self.params, self._outbox, cfg.vehicle.estimator_init_s, self._on_enter,
                                   self._on_arm, manual_control=cfg.vehicle.manual_control)
        self.loops = InnerLoops(self.params, self.plant.nominal, self.plant.limits, cfg.plant.mixer,
                                cfg.plant.thrust_curve_factor,
                                lambda: self.commander.fire(Event.TAKEOFF_ALTITUDE_REACHED))
        self.thrust_cmd_n = 0.0
        self.torque_cmd_nm = np.zeros(3)
        self._takeoff_altitude_amsl_m = math.nan  # NAV_TAKEOFF's param7, read when the takeoff starts
        self.crashed = ""  # why the vehicle crashed (it lies where it fell, disarmed, and cannot arm); "" if not
        self._gcs: tuple[int, int] | None = None
        if cfg.vehicle.airborne:
            self._start_airborne()

    def _start_airborne(self) -> None:
        """The state of a vehicle a pilot has armed and flown up: armed, in the air, holding in the start mode.

        The estimator has long initialized (position valid from t = 0), home is the ground point below the start
        position, and the hold setpoint is where the vehicle is (it starts at rest at hover thrust).
        """
        self.commander.start_airborne(Mode.POSCTL if self.cfg.vehicle.start_mode == "position" else Mode.AUTO_LOITER)
        p = self.estimate.position_ned_m
        self.home_ned_m = np.array([p[0], p[1], 0.0])
        self.home_yaw_rad = yaw_of(self.estimate)
        self.loops.start_in_air()

    # ------------------------------------------------------------------------------------------ status

    @property
    def estimate(self) -> TrueState:
        """The estimator's latest sample (what the vehicle publishes and its position controller flies on)."""
        return self.estimator.sample

    @property
    def time_s(self) -> float:
        """Simulated time (s since boot); the commander's clock."""
        return self.commander.time_s

    @property
    def mode(self) -> Mode:
        return self.commander.mode

    @property
    def armed(self) -> bool:
        return self.commander.armed

    @property
    def landed(self) -> bool:
        return self.commander.landed

    @property
    def offboard_loss_events(self) -> int:
        return self.commander.offboard_loss_events

    @property
    def last_setpoint_s(self) -> float:
        return self.commander.last_setpoint_s

    @property
    def position_valid(self) -> bool:
        """PX4's "valid local/global position estimate": true once the estimator has initialized."""
        return self.commander.position_valid

    @property
    def offboard_signal(self) -> bool:
        """Setpoints are arriving (the last valid one is younger than COM_OF_LOSS_T)."""
        return self.commander.offboard_signal

    @property
    def landed_state(self) -> int:
        return self.commander.landed_state

    @property
    def rtl_phase(self) -> str:
        """Return's phase (``rtl.RtlPhase`` value) while in Return and armed, else ""."""
        return self.rtl.phase.value if self.rtl is not None else ""

    def base_mode(self) -> int:
        return self.commander.base_mode()

    def heartbeat(self) -> Message:
        return self.commander.heartbeat()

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
        self.commander.text(severity, text)

    def _drain(self) -> list[Message]:
        out = self._outbox.copy()  # the commander appends to the same list
        self._outbox.clear()
        return out

    # -- setpoints

    def _on_set_attitude_target(self, m: Message, now: float) -> None:
        if self._for_us(m):
            self._accept_setpoint(decode_attitude_target(m), now)

    def _on_set_position_target_local_ned(self, m: Message, now: float) -> None:
        if self._for_us(m):
            keep = self.setpoint.yaw_rad if isinstance(self.setpoint, PositionSetpoint) else yaw_of(self.estimate)
            self._accept_setpoint(decode_position_target(m, keep), now)

    def _on_set_actuator_control_target(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        tau_max = np.array([self.params["SIM_TAU_MAX_R"], self.params["SIM_TAU_MAX_P"],
                            self.params["SIM_TAU_MAX_Y"]])
        self._accept_setpoint(decode_actuator_target(m, self.plant.limits.max_thrust_n, self.params["SIM_THR_MAX_N"],
                                                     tau_max), now)

    def _accept_setpoint(self, sp: Setpoint | str, now: float) -> None:
        if isinstance(sp, str):
            return self._reject("rx_bad_setpoint", sp)
        self.counters["rx_setpoints"] += 1
        if type(sp) is not type(self.setpoint):
            self.loops.on_new_setpoint_kind()
        self.setpoint = sp
        self.commander.last_setpoint_s = now

    # -- commands

    def _on_command_long(self, m: Message, now: float) -> None:
        if not self._for_us(m):
            return
        params = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]
        self._command(m, m.command, params)

    def _on_command_int(self, m: Message, now: float) -> None:
        """COMMAND_INT as PX4's receiver reads it: x and y in degE7 (INT32_MAX: NaN) as param5 and param6, z as
        param7, the frame ignored."""
        if not self._for_us(m):
            return
        if m.x == NAN_AS_INT and m.y == NAN_AS_INT:
            self._command(m, m.command, [], mav.MAV_RESULT_DENIED)
            return
        lat = math.nan if m.x == INT32_MAX else m.x / 1e7
        lon = math.nan if m.y == INT32_MAX else m.y / 1e7
        self._command(m, m.command, [m.param1, m.param2, m.param3, m.param4, lat, lon, m.z])

    def _command(self, m: Message, command: int, p: list[float], result: int | None = None) -> None:
        handler = _COMMANDS.get(command)
        mark = len(self._outbox)  # the ack goes before any status text the command produced
        extra: list[Message] = []
        if result is not None:  # decided before the command's handler (a malformed COMMAND_INT)
            pass
        elif handler is not None:
            result, extra = handler(self, p)
        else:
            self.counters["rx_unsupported_command"] += 1
            log.info("sim_bridge: command %d unsupported", command)
            result = mav.MAV_RESULT_UNSUPPORTED
            if command in UNSUPPORTED_WHY:
                self._text(mav.MAV_SEVERITY_WARNING, UNSUPPORTED_WHY[command])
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
        return self.commander.arm(force)

    def _on_arm(self) -> None:
        if self.position_valid:
            self.home_ned_m = self.estimate.position_ned_m.copy()
            self.home_yaw_rad = yaw_of(self.estimate)
        self.loops.reset()
        if self.mode is Mode.AUTO_TAKEOFF:  # PX4's navigator runs the takeoff once the vehicle is armed
            self._activate_takeoff()
        elif self.mode is Mode.AUTO_RTL:  # (armed by force: Return prevents arming) ... and Return
            self._activate_return()

    def disarm(self, force: bool = False, reason: str = "Disarmed by external command") -> int:
        return self.commander.disarm(force, reason)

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
        return self.commander.set_mode(mode)

    def _on_enter(self, mode: Mode) -> None:
        self.loops.on_enter(mode)
        self.rtl = None
        self._reposition_cruise_m_s = math.nan
        if mode is Mode.AUTO_TAKEOFF and self.armed:
            self._activate_takeoff()
        elif mode is Mode.AUTO_RTL and self.armed:
            self._activate_return()

    def _cmd_takeoff(self, p: list[float]) -> tuple[int, list[Message]]:
        """PX4's MAV_CMD_NAV_TAKEOFF: param7 the altitude AMSL (NaN: MIS_TAKEOFF_ALT above the vehicle), read when
        the takeoff starts; the mode changes even while disarmed (arming is a separate command)."""
        if self.armed and not self.position_valid:
            self._text(mav.MAV_SEVERITY_CRITICAL, "Switching to Takeoff is currently not available")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED, []
        self._takeoff_altitude_amsl_m = float(p[6])
        if self.mode is Mode.AUTO_TAKEOFF:
            if self.armed:
                self._activate_takeoff()
        else:
            self.commander.fire(Event.TAKEOFF_COMMAND)
        return mav.MAV_RESULT_ACCEPTED, []

    def altitude_amsl_m(self) -> float:
        """The estimate's altitude above mean sea level (m): home's AMSL altitude is that of the local origin."""
        return self.cfg.vehicle.home.altitude_m - float(self.estimate.position_ned_m[2])

    def _activate_takeoff(self) -> None:
        """PX4's ``Takeoff::set_takeoff_position``: the altitude asked (AMSL), at least MIS_TAKEOFF_ALT above the
        vehicle (said so when raised by more than 0.1 m, or when none was asked), never below it."""
        current = self.altitude_amsl_m()
        minimum = current + self.params["MIS_TAKEOFF_ALT"]
        asked = self._takeoff_altitude_amsl_m
        if math.isfinite(asked):
            if asked < minimum - 0.1:
                self._text(mav.MAV_SEVERITY_CRITICAL,
                           f"Using minimum takeoff altitude: {self.params['MIS_TAKEOFF_ALT']:.2f} m")
            altitude = max(asked, minimum)
        else:
            altitude = minimum
            self._text(mav.MAV_SEVERITY_INFO, f"Using minimum takeoff altitude: {self.params['MIS_TAKEOFF_ALT']:.2f} m")
        if altitude < current:
            altitude = current
            self._text(mav.MAV_SEVERITY_INFO, "Already higher than takeoff altitude")
        self._takeoff_altitude_amsl_m = math.nan
        self.loops.set_takeoff(self.cfg.vehicle.home.altitude_m - altitude, self.estimate)

    def _cmd_land(self, p: list[float]) -> tuple[int, list[Message]]:
        """PX4's MAV_CMD_NAV_LAND from a ground station: Land at the current position (param5/6 are not read)."""
        if not self.position_valid:
            self._text(mav.MAV_SEVERITY_CRITICAL, "Switching to Land is currently not available")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED, []
        self._text(mav.MAV_SEVERITY_INFO, "Landing at current position")
        self.commander.fire(Event.LAND_COMMAND)
        return mav.MAV_RESULT_ACCEPTED, []

    def _cmd_return_to_launch(self, p: list[float]) -> tuple[int, list[Message]]:
        """PX4's MAV_CMD_NAV_RETURN_TO_LAUNCH: the mode change to Return (parameters unused)."""
        mark = len(self._outbox)
        result = self.set_mode(Mode.AUTO_RTL)
        if result == mav.MAV_RESULT_ACCEPTED:  # the commander says so before the navigator starts the return
            self._outbox.insert(mark, mav.MAVLink_statustext_message(mav.MAV_SEVERITY_INFO, b"Returning to launch"))
        return result, []

    def _activate_return(self) -> None:
        """PX4's navigator starts Return (``RtlDirect::on_activation``): home is the destination."""
        p = self.params
        rp = RtlParams(p["RTL_RETURN_ALT"], p["RTL_DESCEND_ALT"], p["RTL_LAND_DELAY"], p["RTL_MIN_DIST"],
                       p["RTL_CONE_ANG"], p["NAV_ACC_RAD"], p["NAV_MC_ALT_RAD"])
        e = self.estimate
        home = self.home_ned_m if self.home_ned_m is not None else np.array([0.0, 0.0, 0.0])
        self.rtl = ReturnToLaunch(rp, home, self.home_yaw_rad, e.position_ned_m, yaw_of(e), self.landed, self.time_s,
                                  self.cfg.vehicle.home.altitude_m)
        for text in self.rtl.texts:
            self._text(mav.MAV_SEVERITY_INFO, text)
        if self.rtl.goal is not None:
            self._fly_goal(self.rtl.goal)

    def _fly_goal(self, goal: RtlGoal) -> None:
        self.loops.fly_to(goal.target_ned_m, self.move_limits(), goal.yaw_rad, self.estimate, land=goal.land,
                          after=True)

    def move_limits(self, cruise_m_s: float = math.nan) -> MoveLimits:
        """The auto moves' limits from the parameters; ``cruise_m_s`` (NaN: MPC_XY_CRUISE), at most MPC_XY_VEL_MAX."""
        p = self.params
        cruise = cruise_m_s if math.isfinite(cruise_m_s) and cruise_m_s > 0.0 else p["MPC_XY_CRUISE"]
        return MoveLimits(min(cruise, p["MPC_XY_VEL_MAX"]), p["MPC_Z_V_AUTO_UP"], p["MPC_Z_V_AUTO_DN"],
                          p["MPC_ACC_HOR"], p["MPC_ACC_UP_MAX"], p["MPC_ACC_DOWN_MAX"], p["MPC_XY_ERR_MAX"],
                          math.radians(p["MPC_YAWRAUTO_MAX"]), p["NAV_ACC_RAD"])

    def _cmd_reposition(self, p: list[float]) -> tuple[int, list[Message]]:
        """PX4's MAV_CMD_DO_REPOSITION: param2 must be MAV_DO_REPOSITION_FLAGS_CHANGE_MODE alone (else
        UNSUPPORTED); the mode becomes Hold (TEMPORARILY_REJECTED when it cannot run), and when armed the vehicle flies
        to param5/6/7 (latitude, longitude, altitude AMSL whatever the frame) at param1 m/s with heading param4 (rad).
        Disarmed, the point is discarded."""
        flags = p[1]
        if not (math.isfinite(flags) and 0.0 <= flags < 2.0**32) or int(flags) != REPOSITION_CHANGE_MODE:
            return mav.MAV_RESULT_UNSUPPORTED, []
        in_hold = self.mode is Mode.AUTO_LOITER
        result = self.set_mode(Mode.AUTO_LOITER)
        if result != mav.MAV_RESULT_ACCEPTED:
            return mav.MAV_RESULT_TEMPORARILY_REJECTED, []
        if self.armed:
            self._reposition(p, in_hold)
        return mav.MAV_RESULT_ACCEPTED, []

    def _reposition(self, p: list[float], in_hold: bool) -> None:
        """The navigator's reposition (``Navigator::run``, DO_REPOSITION while armed)."""
        speed, yaw, lat, lon, alt = p[0], p[3], p[4], p[5], p[6]
        e = self.estimate
        here = e.position_ned_m
        if math.isfinite(speed) and speed > 0.0:
            self._reposition_cruise_m_s = float(speed)
        elif not in_hold:
            self._reposition_cruise_m_s = math.nan
        target_d = (self.cfg.vehicle.home.altitude_m - alt) if math.isfinite(alt) else float(here[2])
        if math.isfinite(lat) and math.isfinite(lon):
            target = tm.ned_from_geodetic(self.cfg.vehicle.home, lat, lon, 0.0)
            target[2] = target_d
        elif math.isfinite(alt) or math.isfinite(yaw):  # keep the horizontal setpoint (or position)
            loops = self.loops
            xy = (loops.move.target_ned_m if loops.move is not None else
                  loops.hold_sp.position_ned_m if loops.hold_sp is not None else here)
            target = np.array([xy[0], xy[1], target_d])
        else:  # all NaN: stop at the braking point
            self.loops.brake()
            return
        self.loops.fly_to(target, self.move_limits(self._reposition_cruise_m_s), float(yaw) if math.isfinite(yaw)
                          else math.nan, e)

    def _cmd_set_message_interval(self, p: list[float]) -> tuple[int, list[Message]]:
        """PX4's MAV_CMD_SET_MESSAGE_INTERVAL: param1 message id, param2 interval (µs).

        A negative interval turns the stream off, 0 restores the link's default rate (``vehicle.streams_hz``,
        PX4's table for ``vehicle.link_mode``), a positive one sets it. HEARTBEAT (fixed at 1 Hz) and ids the
        emulator does not stream are answered FAILED, as PX4 answers ids it has no stream for.
        """
        if not (math.isfinite(p[0]) and math.isfinite(p[1])):
            return mav.MAV_RESULT_DENIED, []
        name = STREAM_NAMES.get(round(p[0]))
        if name is None or name == "HEARTBEAT":
            return mav.MAV_RESULT_FAILED, []
        interval_us = float(p[1])
        if name in STATE_STREAMS and interval_us > 1e-5 and self.estimator.interval_s > 0.0:
            interval_us = max(interval_us, self.estimator.interval_s * 1e6)  # no faster than the estimator
        self.streams.set_interval(name, interval_us, self.time_s)
        return mav.MAV_RESULT_ACCEPTED, []

    def _cmd_get_message_interval(self, p: list[float]) -> tuple[int, list[Message]]:
        name = STREAM_NAMES.get(int(p[0])) if math.isfinite(p[0]) else None
        if name is None:
            return mav.MAV_RESULT_DENIED, []
        return mav.MAV_RESULT_ACCEPTED, [mav.MAVLink_message_interval_message(int(p[0]),
                                                                              self.streams.interval_us(name))]

    def _cmd_request_message(self, p: list[float]) -> tuple[int, list[Message]]:
        if not math.isfinite(p[0]):
            return mav.MAV_RESULT_DENIED, []
        msg_id = int(p[0])
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mav.MAV_RESULT_ACCEPTED, [tm.autopilot_version(self.system_id)]
        name = STREAM_NAMES.get(msg_id)
        if name is None:
            return mav.MAV_RESULT_UNSUPPORTED, []
        msg = self.build_message(name)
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

    def _on_file_transfer_protocol(self, m: Message, now: float) -> None:
        """MAVLink FTP: the emulator has no files; every request is answered with a NAK to its sender (replies,
        opcodes 128 and 129, are not answered)."""
        if not self._for_us(m):
            return
        if len(m.payload) > 3 and m.payload[3] in (tm.FTP_NAK - 1, tm.FTP_NAK):
            return self._reject("rx_ftp_reply", "FILE_TRANSFER_PROTOCOL: a reply sent to the vehicle")
        self.counters["rx_ftp_refused"] += 1
        self._outbox.append(tm.ftp_nak(m.payload, m.get_srcSystem(), m.get_srcComponent()))

    def _on_heartbeat(self, m: Message, now: float) -> None:
        self._gcs = (m.get_srcSystem(), m.get_srcComponent())
        self.counters["rx_heartbeats"] += 1

    def step(self) -> None:
        """Advance simulated time by one fixed step: failsafes, controllers, plant, sensors, land detector."""
        dt = self.dt_s
        c = self.commander
        c.offboard_watchdog()
        if self.rtl is not None and c.mode is Mode.AUTO_RTL and c.armed:
            goal, texts = self.rtl.update(c.time_s, self.estimate.position_ned_m, yaw_of(self.estimate))
            for text in texts:
                self._text(mav.MAV_SEVERITY_INFO, text)
            if goal is not None:
                self._fly_goal(goal)
        c.landing_phase = self.rtl is not None and c.mode is Mode.AUTO_RTL and self.rtl.landing
        d = c.detector
        ground = GroundState(d.ground_contact, d.maybe_landed, c.landed)
        thrust_n, torque = self.loops.update(c.mode, c.armed, ground, self.setpoint, self.estimate, self.imu, dt,
                                             self.estimator.sample_time_s, c.time_s, self.home_ned_m)
        self.thrust_cmd_n, self.torque_cmd_nm = thrust_n, torque
        ground_contact = self.cfg.plant.ground_contact
        if not self.crashed and (c.armed or ground_contact or not c.landed):
            self.plant.step(dt, thrust_n, torque)
        c.time_s = round((self.step_count + 1) * dt, 12)
        self.step_count += 1
        self.truth = self.plant.true_state()
        p0, p1, p2 = self.truth.position_ned_m.tolist()  # Python floats: the same sum, without numpy scalars
        q0, q1, q2, q3 = self.truth.q_ned_frd.tolist()
        if not math.isfinite(p0 + p1 + p2 + q0 + q1 + q2 + q3):
            raise PhysicsDivergedError(
                f"the vehicle's physics diverged at t = {c.time_s:.3f} s (non-finite state; last command thrust "
                f"{thrust_n:.3g} N, torque ({torque[0]:.3g}, {torque[1]:.3g}, {torque[2]:.3g}) N·m): the flight "
                "is lost, the emulator's clock stops")
        if not self.crashed and ground_contact:
            tilt = self.plant.tilt_on_ground_rad()
            if tilt > self.cfg.plant.crash_tilt_rad:
                self._crash(f"tipped over on the ground: tilt {math.degrees(tilt):.0f}° > "
                            f"{math.degrees(self.cfg.plant.crash_tilt_rad):g}° (plant.ground.crash_tilt_deg)")
        self.state_sample_ready = self.estimator.update(c.time_s, self.truth)
        self.imu = self.estimator.imu(self.truth)
        c.land_detector(self._land_detector_input(), ground_contact)
        roll, pitch, _ = wire.euler_zyx_from_quat(self.imu.q_ned_frd)
        c.failure_detector(float(roll), float(pitch))
        self._battery(dt)
        if self.home_ned_m is None and self.position_valid:
            self.home_ned_m = self.estimate.position_ned_m.copy()
            self.home_yaw_rad = yaw_of(self.estimate)
            self._outbox.append(self.build_message("HOME_POSITION"))

    def _land_detector_input(self) -> LandDetectorInput:
        """What PX4's land detector reads: the estimate's speeds, the gyro, the accelerometer and the commanded
        collective thrust, with the hover thrust the position controller uses."""
        loops, e, imu = self.loops, self.estimate, self.imu
        v = e.velocity_ned_m_s
        w = imu.omega_frd_rad_s
        f = imu.specific_force_frd_m_s2
        hte_valid = int(self.params["MPC_USE_HTE"]) == 1 and loops.hte.valid
        return LandDetectorInput(
            armed=self.armed, thrust=float(loops.thrust_sp),
            hover_thrust=float(loops.hte.hover_thrust if hte_valid else self.params["MPC_THR_HOVER"]),
            hover_estimate_valid=hte_valid, climb_rate_controlled=loops.climb_rate_controlled,
            descending=loops.descending, velocity_down_m_s=float(v[2]), speed_xy_m_s=math.hypot(v[0], v[1]),
            rate_xy_rad_s=math.hypot(w[0], w[1]), specific_force_m_s2=math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2))

    def _crash(self, why: str) -> None:
        """The vehicle crashed (``why``): its motors stop, it disarms and lies where it fell (the plant is no longer
        stepped) and it cannot be armed again, as a real vehicle after tipping over on its propellers."""
        self.crashed = why
        log.warning("sim_bridge: crash at t = %.3f s: %s", self.time_s, why)
        self._text(mav.MAV_SEVERITY_EMERGENCY, "Crash: " + why)
        self.commander.crash("Crash: " + why)

    def advance_to(self, time_s: float, max_steps: int = 10_000) -> int:
        """Step while a whole step fits before ``time_s``; returns the number of steps taken."""
        n = 0
        while self.time_s + self.dt_s <= time_s + 1e-9 and n < max_steps:
            self.step()
            n += 1
        return n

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

    # ------------------------------------------------------------------------------------------ output

    @property
    def q_sp(self) -> np.ndarray:
        """The attitude setpoint of the last step (ATTITUDE_TARGET)."""
        return self.loops.q_sp

    @property
    def rate_sp(self) -> np.ndarray:
        return self.loops.rate_sp

    @property
    def thrust_sp(self) -> float:
        return self.loops.thrust_sp

    def published(self) -> tm.Published:
        return tm.Published(self.estimator.sample_time_s, self.estimate, self.cfg.vehicle.home, self.home_ned_m,
                            self.position_valid, self.armed)

    def stream_version(self, name: str) -> int | None:
        """What a link's :class:`Streams` compares to send a state stream once per estimator sample (the sample
        count); None for the other streams (sent whenever due)."""
        return self.estimator.sample_count if name in STATE_STREAMS else None

    def build_message(self, name: str) -> Message | None:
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
        out.extend(self.streams.poll(self.time_s, force))
        return out

    def true_state(self) -> TrueState:
        """The plant's true state (for tests and logs; clients see the noisy estimate)."""
        return self.truth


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
    "FILE_TRANSFER_PROTOCOL": Vehicle._on_file_transfer_protocol,
}

_COMMANDS = {
    mav.MAV_CMD_COMPONENT_ARM_DISARM: Vehicle._cmd_arm_disarm,
    mav.MAV_CMD_DO_SET_MODE: Vehicle._cmd_do_set_mode,
    mav.MAV_CMD_NAV_TAKEOFF: Vehicle._cmd_takeoff,
    mav.MAV_CMD_NAV_LAND: Vehicle._cmd_land,
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: Vehicle._cmd_return_to_launch,
    mav.MAV_CMD_DO_REPOSITION: Vehicle._cmd_reposition,
    mav.MAV_CMD_SET_MESSAGE_INTERVAL: Vehicle._cmd_set_message_interval,
    mav.MAV_CMD_GET_MESSAGE_INTERVAL: Vehicle._cmd_get_message_interval,
    mav.MAV_CMD_REQUEST_MESSAGE: Vehicle._cmd_request_message,
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Vehicle._cmd_request_capabilities,
}
