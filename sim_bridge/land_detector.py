"""PX4's multicopter land detector (``MulticopterLandDetector``): ground contact → maybe landed → landed.

Written from PX4's ``land_detector`` module (v1.14). Each state needs its conditions to hold for a third of
LNDMC_TRIG_TIME before it becomes true, and becomes false at once when they stop holding (PX4's hysteresis). The
detector sees what PX4's sees: the state estimate (vertical and horizontal speed), the gyro (roll and pitch rate),
the accelerometer (free fall) and the collective thrust the controllers command (normalized), never whether the
body touches the ground:

* ground contact: low thrust (at most ``MPC_THR_MIN + (h − MPC_THR_MIN) · 0.3``, ``0.6`` with a valid hover
  thrust estimate, ``h`` the hover thrust), no vertical movement (``|v_down|`` below LNDMC_Z_VEL_MAX, 2.5 times
  that while landed), no horizontal movement (``|v_xy|`` at most LNDMC_XY_VEL_MAX); where the vertical speed is
  controlled (position modes), in the air it also needs a commanded descent of at least 1.1 LNDMC_Z_VEL_MAX;
* maybe landed: ground contact, minimal thrust (``MPC_THR_MIN + (h − MPC_THR_MIN) · 0.1``; MPC_MANTHR_MIN + 0.01
  where the vertical speed is not controlled), no roll or pitch rate above LNDMC_ROT_MAX (2.5 times that while
  landed), no free fall;
* landed: maybe landed.

Disarmed, every state is true (PX4 starts landed). Pure and clock-free: the owner passes time and inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.px4.params import ParamStore

FREEFALL_TRIGGER_S = 0.3
FREEFALL_ACCEL_M_S2 = 2.0  # a specific force below this is free fall
DESCENT_FACTOR = 1.1  # a commanded descent of this many LNDMC_Z_VEL_MAX counts as descending
LANDED_WIDENING = 2.5  # while landed, the speed and rate thresholds are this much wider


class Hysteresis:
    """PX4's ``systemlib::Hysteresis`` as the land detector uses it: false → true only after the input has been true
    for ``delay_s``; true → false at once."""

    def __init__(self, state: bool, delay_s: float = 0.0) -> None:
        self.state = state
        self.delay_s = delay_s
        self._true_since_s: float | None = 0.0 if state else None

    def update(self, value: bool, time_s: float) -> bool:
        if not value:
            self.state = False
            self._true_since_s = None
        else:
            if self._true_since_s is None:
                self._true_since_s = time_s
            if not self.state and time_s - self._true_since_s >= self.delay_s - 1e-9:
                self.state = True
        return self.state


@dataclass(frozen=True)
class LandDetectorInput:
    """What the detector reads at one step (NED, SI; thrust normalized 0..1)."""

    armed: bool
    thrust: float  # the collective thrust the controllers command
    hover_thrust: float  # MPC_THR_HOVER, or the hover thrust estimate while it is valid
    hover_estimate_valid: bool
    climb_rate_controlled: bool  # a position mode: the vertical speed is controlled
    descending: bool  # the vertical speed setpoint asks for a descent (position modes)
    velocity_down_m_s: float
    speed_xy_m_s: float
    rate_xy_rad_s: float  # roll and pitch rate magnitude
    specific_force_m_s2: float  # accelerometer magnitude


class LandDetector:
    """PX4's multicopter land detector; :meth:`update` once per vehicle step."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self._ground_contact = Hysteresis(True)
        self._maybe_landed = Hysteresis(True)
        self._landed = Hysteresis(True)
        self._freefall = Hysteresis(False, FREEFALL_TRIGGER_S)

    @property
    def ground_contact(self) -> bool:
        return self._ground_contact.state

    @property
    def maybe_landed(self) -> bool:
        return self._maybe_landed.state

    @property
    def landed(self) -> bool:
        return self._landed.state

    @property
    def freefall(self) -> bool:
        return self._freefall.state

    def start_in_air(self) -> None:
        """Every state false (a vehicle that starts flying)."""
        for h in (self._ground_contact, self._maybe_landed, self._landed):
            h.state = False
            h._true_since_s = None

    def update(self, time_s: float, u: LandDetectorInput) -> None:
        p = self.params
        delay = p["LNDMC_TRIG_TIME"] / 3.0
        for h in (self._ground_contact, self._maybe_landed, self._landed):
            h.delay_s = delay
        freefall = self._freefall.update(u.armed and u.specific_force_m_s2 < FREEFALL_ACCEL_M_S2, time_s)
        landed_before = self._landed.state
        thr_min = p["MPC_THR_MIN"]
        h = u.hover_thrust
        # ground contact
        vz_max = p["LNDMC_Z_VEL_MAX"] * (LANDED_WIDENING if landed_before else 1.0)
        vertical_movement = not abs(u.velocity_down_m_s) < vz_max
        horizontal_movement = u.speed_xy_m_s > p["LNDMC_XY_VEL_MAX"]
        low_throttle = u.thrust <= thr_min + (h - thr_min) * (0.6 if u.hover_estimate_valid else 0.3)
        contact = low_throttle
        if u.climb_rate_controlled and not self._maybe_landed.state and not landed_before:
            contact = contact and u.descending
        contact = not u.armed or (contact and not horizontal_movement and not vertical_movement)
        contact_state = self._ground_contact.update(contact, time_s)
        # maybe landed
        if u.climb_rate_controlled:
            minimal = u.thrust <= thr_min + (h - thr_min) * 0.1
        else:
            minimal = u.thrust <= p["MPC_MANTHR_MIN"] + 0.01
        rot_max = math.radians(p["LNDMC_ROT_MAX"]) * (LANDED_WIDENING if landed_before else 1.0)
        rotating = u.rate_xy_rad_s > rot_max
        maybe = not u.armed or (minimal and not freefall and not rotating and contact_state)
        maybe_state = self._maybe_landed.update(maybe, time_s)
        # landed
        self._landed.update(not u.armed or maybe_state, time_s)

    def descent_threshold_m_s(self) -> float:
        """The commanded descent speed (m/s) above which the vehicle counts as descending."""
        return DESCENT_FACTOR * self.params["LNDMC_Z_VEL_MAX"]
