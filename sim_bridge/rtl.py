"""PX4's Return mode for a multicopter (the navigator's ``RTL`` with ``RtlDirect``, v1.14), home as destination.

On activation the return altitude comes from the cone rule (:func:`return_altitude_m`) and the first phase from
where the vehicle is: IDLE when landed ("don't go into RTL if landed": nothing flies, the vehicle stays on the
ground), CLIMBING when below the return altitude, else MOVE_TO_LOITER. Then, each phase ending when its item is
reached (horizontally within NAV_ACC_RAD of its point, vertically within NAV_MC_ALT_RAD of its altitude):

1. CLIMBING: up to the return altitude where the vehicle is, keeping its heading;
2. MOVE_TO_LOITER: to above home at the return altitude (heading towards home; home's heading when it started
   within RTL_MIN_DIST);
3. LOITER_DOWN: down to the loiter altitude, ``min(home + RTL_DESCEND_ALT, return altitude)``, home's heading;
4. LOITER_HOLD: hold RTL_LAND_DELAY s there (0: go on at once; < 0: hold for ever, "RTL: completed, loitering");
5. MOVE_TO_LAND_HOVER: to above home at the loiter altitude;
6. LAND: land at home ("RTL: land at destination"; EXTENDED_SYS_STATE LANDING); the auto-disarm ends it.

Altitudes are heights up from the local origin (m, ``−z`` of NED); home is the vehicle's home (NED). Pure: the
owner passes time, the position and the land detector's verdict, and flies the :class:`RtlGoal` it gets back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np


class RtlPhase(Enum):
    IDLE = "idle"
    CLIMBING = "climbing"
    MOVE_TO_LOITER = "move to loiter"
    LOITER_DOWN = "loiter down"
    LOITER_HOLD = "loiter hold"
    MOVE_TO_LAND_HOVER = "move to land hover"
    LAND = "land"


@dataclass(frozen=True)
class RtlParams:
    """RTL_RETURN_ALT, RTL_DESCEND_ALT (m above home), RTL_LAND_DELAY (s), RTL_MIN_DIST (m), RTL_CONE_ANG (deg),
    NAV_ACC_RAD and NAV_MC_ALT_RAD (m)."""

    return_alt_m: float
    descend_alt_m: float
    land_delay_s: float
    min_dist_m: float
    cone_half_angle_deg: float
    acceptance_radius_m: float
    altitude_acceptance_m: float


@dataclass(frozen=True)
class RtlGoal:
    """What a phase flies: a point (NED) with a heading (NaN: face the point), or a landing at the point's xy."""

    phase: RtlPhase
    target_ned_m: np.ndarray
    yaw_rad: float
    land: bool = False


def return_altitude_m(destination_up_m: float, current_up_m: float, distance_xy_m: float, p: RtlParams) -> float:
    """PX4's ``RTL::calculate_return_alt_from_cone_half_angle``: the altitude (up, m) to return at.

    RTL_RETURN_ALT above the destination; within NAV_ACC_RAD of it twice the distance; within RTL_MIN_DIST no higher
    than the cone of half angle RTL_CONE_ANG (clamped to 1..89°) over the destination, and outside NAV_ACC_RAD at
    least twice NAV_ACC_RAD above it. Never below the current altitude (the vehicle never descends to return).
    """
    altitude = destination_up_m + p.return_alt_m
    if distance_xy_m <= p.acceptance_radius_m:
        altitude = destination_up_m + 2.0 * distance_xy_m
    else:
        if distance_xy_m <= p.min_dist_m:
            half_angle = math.radians(min(max(p.cone_half_angle_deg, 1.0), 89.0))
            altitude = min(distance_xy_m / math.tan(half_angle) + destination_up_m, altitude)
        altitude = max(altitude, destination_up_m + 2.0 * p.acceptance_radius_m)
    return max(altitude, current_up_m)


class ReturnToLaunch:
    """One activation of Return (see the module docstring).

    ``home_ned_m`` and ``home_yaw_rad`` are the destination, ``position_ned_m`` and ``heading_rad`` where the vehicle
    is at activation, ``origin_amsl_m`` the altitude AMSL of the local origin (for the status text). ``texts`` holds
    the status texts of the activation; :meth:`update` returns the later ones.
    """

    def __init__(self, p: RtlParams, home_ned_m: np.ndarray, home_yaw_rad: float, position_ned_m: np.ndarray,
                 heading_rad: float, landed: bool, time_s: float, origin_amsl_m: float) -> None:
        self.p = p
        self.home_ned_m = np.array(home_ned_m, dtype=float)
        self.home_yaw_rad = float(home_yaw_rad)
        self.destination_up_m = -float(self.home_ned_m[2])
        here_up = -float(position_ned_m[2])
        distance = self._distance_xy_m(position_ned_m)
        self.return_up_m = return_altitude_m(self.destination_up_m, here_up, distance, p)
        self.loiter_up_m = min(self.destination_up_m + p.descend_alt_m, self.return_up_m)
        self._hold_since_s: float | None = None
        if landed:
            self.phase = RtlPhase.IDLE
        elif here_up < self.return_up_m:
            self.phase = RtlPhase.CLIMBING
        else:
            self.phase = RtlPhase.MOVE_TO_LOITER
        self.goal = self._goal(position_ned_m, heading_rad, time_s)
        amsl = origin_amsl_m + self.return_up_m
        self.texts = [f"RTL: start return at {math.ceil(amsl - 1e-6)} m "
                      f"({math.ceil(self.return_up_m - self.destination_up_m - 1e-6)} m above destination)"]

    @property
    def landing(self) -> bool:
        return self.phase is RtlPhase.LAND

    def _distance_xy_m(self, position_ned_m: np.ndarray) -> float:
        return math.hypot(float(position_ned_m[0] - self.home_ned_m[0]), float(position_ned_m[1] - self.home_ned_m[1]))

    def _above_home(self, up_m: float) -> np.ndarray:
        return np.array([self.home_ned_m[0], self.home_ned_m[1], -up_m])

    def _goal(self, position_ned_m: np.ndarray, heading_rad: float, time_s: float) -> RtlGoal | None:
        """The item of the current phase (None in IDLE: nothing to fly)."""
        phase = self.phase
        if phase is RtlPhase.IDLE:
            return None
        if phase is RtlPhase.CLIMBING:
            return RtlGoal(phase, np.array([position_ned_m[0], position_ned_m[1], -self.return_up_m]), heading_rad)
        if phase is RtlPhase.MOVE_TO_LOITER:
            close = self._distance_xy_m(position_ned_m) < self.p.min_dist_m
            return RtlGoal(phase, self._above_home(self.return_up_m), self.home_yaw_rad if close else math.nan)
        if phase is RtlPhase.LOITER_HOLD:
            self._hold_since_s = None
        if phase is RtlPhase.LAND:
            return RtlGoal(phase, self._above_home(self.loiter_up_m), self.home_yaw_rad, land=True)
        return RtlGoal(phase, self._above_home(self.loiter_up_m), self.home_yaw_rad)

    def _reached(self, position_ned_m: np.ndarray) -> bool:
        goal = self.goal
        if goal is None or goal.land:
            return False
        dxy = math.hypot(float(position_ned_m[0] - goal.target_ned_m[0]),
                         float(position_ned_m[1] - goal.target_ned_m[1]))
        dz = abs(float(position_ned_m[2] - goal.target_ned_m[2]))
        return dxy <= self.p.acceptance_radius_m and dz <= self.p.altitude_acceptance_m

    def update(self, time_s: float, position_ned_m: np.ndarray, heading_rad: float) -> tuple[RtlGoal | None, list[str]]:
        """Advance the phases; returns the new goal when the phase changed (else None) and the status texts."""
        texts: list[str] = []
        if self.goal is None or not self._reached(position_ned_m):
            return None, texts
        if self.phase is RtlPhase.LOITER_HOLD:
            if self._hold_since_s is None:
                self._hold_since_s = time_s
                if self.p.land_delay_s < 0.0:
                    texts.append("RTL: completed, loitering")
            if self.p.land_delay_s < 0.0 or time_s - self._hold_since_s < self.p.land_delay_s - 1e-9:
                return None, texts
        self.phase = _NEXT[self.phase]
        self.goal = self._goal(position_ned_m, heading_rad, time_s)
        if self.phase is RtlPhase.LAND:
            texts.append("RTL: land at destination")
        return self.goal, texts


_NEXT = {
    RtlPhase.CLIMBING: RtlPhase.MOVE_TO_LOITER,
    RtlPhase.MOVE_TO_LOITER: RtlPhase.LOITER_DOWN,
    RtlPhase.LOITER_DOWN: RtlPhase.LOITER_HOLD,
    RtlPhase.LOITER_HOLD: RtlPhase.MOVE_TO_LAND_HOVER,
    RtlPhase.MOVE_TO_LAND_HOVER: RtlPhase.LAND,
}
