"""PX4's takeoff handling in the position controller (``mc_pos_control``'s ``TakeoffHandling``).

disarmed → spool-up (COM_SPOOLUP_TIME after arming) → ready for takeoff → ramp-up (once the setpoint asks to
climb) → flight, and back to ready for takeoff when the land detector says landed. Until the ramp-up the
position controller commands zero thrust at level attitude and its integrators are reset (PX4 sends an empty
setpoint with a large downward acceleration); during the ramp-up the upward speed limit rises linearly over
MPC_TKO_RAMP_T from the value that gives zero thrust (``−g / MPC_Z_VEL_P_ACC``) to the climb speed; until flight
the tilt is limited to MPC_TILTMAX_LND and the hover thrust is MPC_THR_HOVER (the estimate is not used).

Pure: the owner passes time and what it knows.
"""

from __future__ import annotations

import math
from enum import IntEnum

GRAVITY_M_S2 = 9.80665
WANT_TAKEOFF_CLIMB_M_S = 0.3  # a commanded climb faster than this asks for a takeoff (FlightTask::_checkTakeoff)
WANT_TAKEOFF_ABOVE_M = 0.2  # a position setpoint this far above the vehicle asks for a takeoff


class TakeoffState(IntEnum):
    DISARMED = 0
    SPOOLUP = 1
    READY_FOR_TAKEOFF = 2
    RAMPUP = 3
    FLIGHT = 4


class TakeoffHandling:
    """One vehicle's takeoff state and ramp (see the module docstring)."""

    def __init__(self) -> None:
        self.state = TakeoffState.DISARMED
        self._armed_s: float | None = None
        self._progress = 0.0

    @property
    def not_taken_off(self) -> bool:
        """Before the ramp-up: zero thrust at level attitude, integrators held at zero."""
        return self.state < TakeoffState.RAMPUP

    @property
    def flying(self) -> bool:
        return self.state >= TakeoffState.FLIGHT

    def start_in_air(self) -> None:
        """Flight at once: a vehicle that starts flying, or flown without position control (PX4 skips the
        takeoff handling there)."""
        self.state = TakeoffState.FLIGHT
        if self._armed_s is None:
            self._armed_s = -math.inf

    def update(self, time_s: float, armed: bool, landed: bool, want_takeoff: bool, spoolup_s: float,
               ramp_s: float, dt_s: float) -> None:
        """PX4's ``updateTakeoffState`` (the cases fall through: several moves may happen in one call) and the ramp's
        progress."""
        if not armed:
            self.state = TakeoffState.DISARMED
            self._armed_s = None
            return
        if self._armed_s is None:
            self._armed_s = time_s
        if self.state is TakeoffState.DISARMED:
            self.state = TakeoffState.SPOOLUP
        if self.state is TakeoffState.SPOOLUP and time_s - self._armed_s >= spoolup_s - 1e-9:
            self.state = TakeoffState.READY_FOR_TAKEOFF
        if self.state is TakeoffState.READY_FOR_TAKEOFF and want_takeoff:
            self.state = TakeoffState.RAMPUP
            self._progress = 0.0
        elif self.state is TakeoffState.RAMPUP:
            self._progress = self._progress + dt_s / ramp_s if ramp_s > dt_s else 1.0
            if self._progress >= 1.0:
                self.state = TakeoffState.FLIGHT
        elif self.state is TakeoffState.FLIGHT and landed:
            self.state = TakeoffState.READY_FOR_TAKEOFF

    def speed_up_limit_m_s(self, desired_m_s: float, z_vel_p_acc: float) -> float:
        """The upward speed limit (m/s, up positive): ``−g / MPC_Z_VEL_P_ACC`` (zero thrust) before the ramp-up,
        rising linearly to ``desired_m_s`` over the ramp, then ``desired_m_s`` (PX4's ``updateRamp``)."""
        initial = -GRAVITY_M_S2 / max(z_vel_p_acc, 0.01)
        if self.state < TakeoffState.RAMPUP:
            return initial
        if self.state is TakeoffState.RAMPUP and self._progress < 1.0:
            return initial + self._progress * (desired_m_s - initial)
        return desired_m_s
