"""The commander: flight modes, arming, the land detector and the offboard-loss failsafe (PX4's ``commander``).

An explicit state machine. The state is ``(mode, armed)`` plus the land detector's ``landed``; it changes only
through the moves in :data:`TRANSITIONS` (a table of ``(event, from modes, to mode)`` rows, walked by a test)
and through the guarded requests (:meth:`Commander.set_mode`, :meth:`Commander.arm`, :meth:`Commander.disarm`).
What each move does elsewhere (controllers reset, home set) is the owner's business: the commander calls
``on_enter(mode)`` after every mode change and ``on_arm()`` after arming.

Pure and clock-free: time is the ``time_s`` the owner passes in; messages it produces (status texts, the
HEARTBEAT announcing a change) are appended to the owner's outbox list.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import common as mav

from offboard.px4.params import ParamStore
from sim_bridge import telemetry as tm
from sim_bridge.land_detector import Hysteresis, LandDetector, LandDetectorInput
from sim_bridge.px4 import Mode

log = logging.getLogger("sim_bridge")

Message = mav.MAVLink_message


class Event(Enum):
    """What moves the commander from one mode to another without a mode request."""

    TAKEOFF_COMMAND = "takeoff command"
    LAND_COMMAND = "land command"
    TAKEOFF_ALTITUDE_REACHED = "takeoff altitude reached"
    OFFBOARD_LOST_POSITION = "offboard lost, Position available (manual control present)"
    OFFBOARD_LOST_HOLD = "offboard lost, action Hold (or a manual mode without manual control)"
    OFFBOARD_LOST_RETURN = "offboard lost, action Return"
    OFFBOARD_LOST_LAND = "offboard lost, action Land"
    DISARMED_IN_LAND = "disarmed in a mode one cannot arm in"


@dataclass(frozen=True)
class Transition:
    """One row of the table: on ``event`` in any of ``sources``, go to ``target``."""

    event: Event
    sources: frozenset[Mode]
    target: Mode


_ALL = frozenset(Mode)
_OFFBOARD = frozenset({Mode.OFFBOARD})

TRANSITIONS: tuple[Transition, ...] = (
    Transition(Event.TAKEOFF_COMMAND, _ALL, Mode.AUTO_TAKEOFF),
    Transition(Event.LAND_COMMAND, _ALL - {Mode.AUTO_LAND}, Mode.AUTO_LAND),
    Transition(Event.TAKEOFF_ALTITUDE_REACHED, frozenset({Mode.AUTO_TAKEOFF}), Mode.AUTO_LOITER),
    Transition(Event.OFFBOARD_LOST_POSITION, _OFFBOARD, Mode.POSCTL),
    Transition(Event.OFFBOARD_LOST_HOLD, _OFFBOARD, Mode.AUTO_LOITER),
    Transition(Event.OFFBOARD_LOST_RETURN, _OFFBOARD, Mode.AUTO_RTL),
    Transition(Event.OFFBOARD_LOST_LAND, _OFFBOARD, Mode.AUTO_LAND),
)

# Modes PX4 arms in: not Land nor Return (PX4's mode_req_prevent_arming); after landing and disarming in one of those
# PX4 goes back to the last mode it can arm in.
ARMABLE_MODES = frozenset({Mode.POSCTL, Mode.OFFBOARD, Mode.AUTO_TAKEOFF, Mode.AUTO_LOITER})
# Modes that need manual control (a pilot's sticks): PX4's mode_req_manual_control.
MANUAL_CONTROL_MODES = frozenset({Mode.POSCTL})


def transition_for(event: Event, mode: Mode) -> Transition | None:
    """The row that ``event`` fires in ``mode``, or None (the event changes nothing there)."""
    for row in TRANSITIONS:
        if row.event is event and mode in row.sources:
            return row
    return None


def offboard_loss_action(com_obl_rc_act: int, manual_control: bool) -> tuple[Event, str, str | None]:
    """COM_OBL_RC_ACT → (event, status text, what follows), as PX4's failsafe framework selects it.

    PX4 maps the parameter to an action (0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold,
    6 Terminate, 7 Disarm) and, when the action's mode cannot run, falls through Position → Altitude →
    Stabilized → Hold → Return → Land (``FailsafeBase::getSelectedAction``). Position, Altitude and Stabilized
    need manual control: without it the first mode that can run is Hold. Return needs a home position, which an
    armed vehicle flying offboard always has here (set when the estimator initializes and on arming). Terminate and
    Disarm disarm at once (the emulator then holds nothing: it falls).
    """
    if com_obl_rc_act in (0, 1, 2):
        if manual_control:
            return Event.OFFBOARD_LOST_POSITION, "Position", None
        return Event.OFFBOARD_LOST_HOLD, "Hold (no manual control)", None
    if com_obl_rc_act == 3:
        return Event.OFFBOARD_LOST_RETURN, "Return", None
    if com_obl_rc_act == 4:
        return Event.OFFBOARD_LOST_LAND, "Land", None
    if com_obl_rc_act == 6:
        return Event.OFFBOARD_LOST_HOLD, "Hold", "terminated"
    if com_obl_rc_act == 7:
        return Event.OFFBOARD_LOST_HOLD, "Hold", "disarmed"
    return Event.OFFBOARD_LOST_HOLD, "Hold", None


class Commander:
    """Modes, arming and failsafe of one vehicle; see the module docstring.

    Parameters
    ----------
    params
        The vehicle's parameters (read on every decision: a PARAM_SET takes effect at once).
    outbox
        The owner's list of messages to send; status texts and HEARTBEATs are appended to it.
    estimator_init_s
        Simulated time at which the position estimate becomes valid.
    on_enter, on_arm
        Called after every mode change (with the new mode) and after arming.
    manual_control
        A pilot's manual control (RC) is present: Position can run (PX4's mode_req_manual_control).
    """

    def __init__(self, params: ParamStore, outbox: list[Message], estimator_init_s: float,
                 on_enter: Callable[[Mode], None], on_arm: Callable[[], None], manual_control: bool = False) -> None:
        self.params = params
        self.manual_control = manual_control
        self.last_armable_mode = Mode.AUTO_LOITER
        self._outbox = outbox
        self.estimator_init_s = estimator_init_s
        self._on_enter = on_enter
        self._on_arm = on_arm
        self.time_s = 0.0
        self.mode = Mode.AUTO_LOITER
        self.armed = False
        self.armed_since_s = 0.0
        self.has_flown = False
        self.landed = True
        self.detector = LandDetector(params)
        self._roll_failure = Hysteresis(False)
        self._pitch_failure = Hysteresis(False)
        self._landed_since_s = 0.0
        self.last_setpoint_s = float("-inf")
        self.offboard_loss_events = 0
        # Why the vehicle disarmed since it was last armed (the STATUSTEXT it sent, and for an automatic disarm
        # the rule with its parameter), and the failsafe that took it out of OFFBOARD since it last entered
        # OFFBOARD (its STATUSTEXT, the loss timeout and the action parameter); "" when none.
        self.disarm_reason = ""
        self.failsafe_reason = ""
        self.crashed = ""  # the vehicle crashed: disarmed, and arming is refused from then on
        self.landing_phase = False  # the owner's auto mode flies a landing (Return's last phase): LANDING

    def start_airborne(self, mode: Mode) -> None:
        """Armed long ago, flown, in the air, in ``mode`` (past every window counted from arming: the preflight
        auto-disarm, the failure detector's lockdown); the estimator long initialized (no messages, no hooks)."""
        self.estimator_init_s = 0.0
        self.armed_since_s = -math.inf
        self.mode = mode
        self.last_armable_mode = mode
        self.armed = True
        self.has_flown = True
        self.landed = False
        self.detector.start_in_air()

    # ------------------------------------------------------------------------------------------ status

    @property
    def position_valid(self) -> bool:
        """PX4's "valid local/global position estimate": true once the estimator has initialized."""
        return self.time_s >= self.estimator_init_s - 1e-12

    @property
    def offboard_signal(self) -> bool:
        """Setpoints are arriving (the last valid one is younger than COM_OF_LOSS_T)."""
        return self.time_s - self.last_setpoint_s <= self.params["COM_OF_LOSS_T"]

    @property
    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE.landed_state."""
        if self.landed:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.armed and self.mode is Mode.AUTO_TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
        if self.armed and (self.mode is Mode.AUTO_LAND or self.landing_phase):
            return mav.MAV_LANDED_STATE_LANDING
        return mav.MAV_LANDED_STATE_IN_AIR

    def base_mode(self) -> int:
        """HEARTBEAT.base_mode flags of the current mode and arming state."""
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

    def text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (truncated to MAVLink's 50 characters)."""
        log.info("sim_bridge: STATUSTEXT %s", text)
        self._outbox.append(mav.MAVLink_statustext_message(severity, text[:50].encode()))

    # ------------------------------------------------------------------------------------------ requests

    def arm(self, force: bool = False) -> int:
        """PX4's arming rules (pre-arm checks unless forced); returns the MAV_RESULT."""
        if self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if self.crashed:
            self.text(mav.MAV_SEVERITY_CRITICAL, "Arming denied: vehicle crashed")
            return mav.MAV_RESULT_DENIED
        if not force:
            reason = None
            if not self.position_valid:
                reason = "Arming denied: no valid position estimate"
            elif self.mode is Mode.OFFBOARD and not self.offboard_signal:
                reason = "Arming denied: no offboard signal"
            elif self.mode not in ARMABLE_MODES and self.landed:
                reason = f"Arming denied: {self.mode.label} mode"
            if reason:
                self.text(mav.MAV_SEVERITY_CRITICAL, reason)
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = True
        self.armed_since_s = self.time_s
        self.has_flown = not self.landed
        self.disarm_reason = ""
        self._on_arm()
        self.text(mav.MAV_SEVERITY_INFO, "Armed by external command")
        self._outbox.append(self.heartbeat())
        return mav.MAV_RESULT_ACCEPTED

    def disarm(self, force: bool = False, reason: str = "Disarmed by external command", rule: str = "") -> int:
        """Disarm (refused in the air unless forced); returns the MAV_RESULT.

        ``reason`` is the STATUSTEXT announcing it; ``disarm_reason`` becomes ``reason``, followed by ``rule`` in
        parentheses when given (what made the vehicle disarm itself, naming its parameter).
        """
        if not self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if not (force or self.landed or self.detector.maybe_landed):
            self.text(mav.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = False
        self.has_flown = False
        self.disarm_reason = f"{reason} ({rule})" if rule else reason
        self.text(mav.MAV_SEVERITY_INFO, reason)
        self._outbox.append(self.heartbeat())
        if self.mode not in ARMABLE_MODES:  # PX4: back to the last mode it can arm in
            self.enter(self.last_armable_mode)
        return mav.MAV_RESULT_ACCEPTED

    def crash(self, reason: str) -> None:
        """The vehicle crashed: disarm at once (its motors stop) and refuse arming from now on."""
        self.crashed = reason
        self.disarm(force=True, reason="Disarmed: vehicle crashed")
        self.disarm_reason = reason

    def set_mode(self, mode: Mode) -> int:
        """Request a mode as DO_SET_MODE would; returns the MAV_RESULT."""
        if mode is self.mode:
            return mav.MAV_RESULT_ACCEPTED
        if mode is Mode.OFFBOARD and not self.offboard_signal:
            self.text(mav.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        if (mode is not Mode.OFFBOARD and not self.position_valid) or (
                mode in MANUAL_CONTROL_MODES and not self.manual_control):
            self.text(mav.MAV_SEVERITY_CRITICAL, f"Switching to {mode.label} is currently not available")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.enter(mode)
        return mav.MAV_RESULT_ACCEPTED

    def fire(self, event: Event) -> bool:
        """Take the move of :data:`TRANSITIONS` that ``event`` fires in the current mode; False if none."""
        row = transition_for(event, self.mode)
        if row is None:
            return False
        self.enter(row.target)
        return True

    def enter(self, mode: Mode) -> None:
        """Switch to ``mode`` (no checks): the owner's hook, then the HEARTBEAT that announces it."""
        self.mode = mode
        if mode is Mode.OFFBOARD:
            self.failsafe_reason = ""
        if mode in ARMABLE_MODES:
            self.last_armable_mode = mode
        self._on_enter(mode)
        self._outbox.append(self.heartbeat())

    # ------------------------------------------------------------------------------------------ time

    def offboard_watchdog(self) -> None:
        """PX4's offboard-loss failsafe: COM_OF_LOSS_T without a setpoint in Offboard → COM_OBL_RC_ACT, at once.

        PX4 raises it as a mode fallback (``Failsafe::checkModeFallback``), whose action the framework adds with
        user takeover always allowed: COM_FAIL_ACT_T's delayed Hold applies only to actions added with automatic
        takeover (RC or data-link loss), not here.
        """
        if self.mode is not Mode.OFFBOARD or self.offboard_signal:
            return
        self.offboard_loss_events += 1
        action = int(self.params["COM_OBL_RC_ACT"])
        event, text, after = offboard_loss_action(action, self.manual_control)
        announced = f"Offboard lost: failsafe {text}"
        self.text(mav.MAV_SEVERITY_CRITICAL, announced)
        self.fire(event)
        self.failsafe_reason = (f"{announced}: no setpoint for COM_OF_LOSS_T = {self.params['COM_OF_LOSS_T']:g} s, "
                                f"action COM_OBL_RC_ACT = {action}")
        if after is not None:
            self.disarm(force=True, reason="Offboard lost: " + after, rule=f"COM_OBL_RC_ACT = {action}")

    def land_detector(self, u: LandDetectorInput, ground_contact: bool) -> None:
        """PX4's land detector (:mod:`sim_bridge.land_detector`), takeoff and landing detection and the
        auto-disarms: COM_DISARM_PRFLT s after arming without a detected takeoff (a timer from arming),
        COM_DISARM_LAND s landed after one. Without ``ground_contact`` (free space) an armed vehicle is never
        landed."""
        self.detector.update(self.time_s, u)
        was = self.landed
        self.landed = self.detector.landed and (ground_contact or not self.armed)
        if self.armed and was and not self.landed:
            self.has_flown = True
            self.text(mav.MAV_SEVERITY_INFO, "Takeoff detected")
        if self.landed and not was:
            self._landed_since_s = self.time_s
            if self.armed:
                self.text(mav.MAV_SEVERITY_INFO, "Landing detected")
        if not self.armed:
            return
        if self.has_flown:
            t = self.params["COM_DISARM_LAND"]
            if self.landed and t > 0.0 and self.time_s - self._landed_since_s >= t - 1e-9:
                self.disarm(reason="Disarmed by landing", rule=f"auto-disarm: landed for {t:g} s, COM_DISARM_LAND")
        else:
            t = self.params["COM_DISARM_PRFLT"]
            if t > 0.0 and self.time_s - self.armed_since_s >= t - 1e-9:
                self.disarm(reason="Disarmed by auto preflight disarming",
                            rule=f"auto-disarm: armed for {t:g} s without a takeoff, COM_DISARM_PRFLT")

    def failure_detector(self, roll_rad: float, pitch_rad: float) -> None:
        """PX4's attitude failure detector: roll beyond FD_FAIL_R (or pitch beyond FD_FAIL_P) for FD_FAIL_R_TTRI
        (FD_FAIL_P_TTRI) s is a critical failure; within COM_LKDOWN_TKO + COM_SPOOLUP_TIME s of arming it disarms
        the vehicle (PX4's failsafe; later, with PX4's default CBRK_FLIGHTTERM, nothing happens)."""
        p = self.params
        roll_max, pitch_max = p["FD_FAIL_R"], p["FD_FAIL_P"]
        roll_bad = roll_max > 0 and abs(roll_rad) > math.radians(roll_max)
        pitch_bad = pitch_max > 0 and abs(pitch_rad) > math.radians(pitch_max)
        self._roll_failure.delay_s = p["FD_FAIL_R_TTRI"]
        self._pitch_failure.delay_s = p["FD_FAIL_P_TTRI"]
        failed = self._roll_failure.update(roll_bad, self.time_s) | self._pitch_failure.update(pitch_bad, self.time_s)
        window = p["COM_LKDOWN_TKO"] + p["COM_SPOOLUP_TIME"]
        if failed and self.armed and self.time_s - self.armed_since_s < window:
            axis = "roll" if self._roll_failure.state else "pitch"
            self.text(mav.MAV_SEVERITY_CRITICAL, "Failsafe activated")
            self.disarm(force=True, reason="Disarmed by failsafe",
                        rule=f"attitude failure ({axis}) within {window:g} s of arming, FD_FAIL_R/P")
