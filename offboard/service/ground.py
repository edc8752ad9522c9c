"""The ground phases of a flight the law takes off and lands itself, as PX4's ``mc_pos_control`` flies them.

Pure (no I/O, no clocks): the service's mission and the offline flight call the same functions.

* Take-off (PX4's ``TakeoffHandling``): armed on the ground, the vehicle gets a level attitude at zero thrust for
  the spool-up (COM_SPOOLUP_TIME), then a thrust ramp (MPC_TKO_RAMP_T) from zero to PX4's end of ramp, the hover
  thrust plus what MPC_Z_VEL_P_ACC gives for a climb at MPC_TKO_SPEED; the law does not run (its integrals and
  networks hold) and the reference's clock does not start. Lift-off (:class:`LiftOffDetector`), or the ramp's
  end without one (:func:`ramp_done`: PX4 flies on from there too), hands the vehicle to the law: a vertical climb
  (:func:`climb_reference`) from where it is, at its velocity and acceleration, to the take-off altitude at
  MPC_TKO_SPEED, its position integral started so that the law asks the thrust that lifted the vehicle
  (:func:`lift_off_integral_force_n`: a bumpless hand-over, the part of the weight the law was not told of
  already in the integral, as PX4's hover thrust).
* Both: the law's tilt is limited to MPC_TILTMAX_LND while it climbs and descends, as PX4's position
  controller limits it while taking off and in Land.
* Landing: from the hold, the law follows a descent at MPC_LAND_SPEED (:func:`descent_reference`) until
  touchdown (:class:`TouchdownDetector`: the vehicle stopped descending while its reference goes on down), then
  the thrust is cut (level, zero thrust) and the vehicle is disarmed once it reports itself landed.

Heights are ``up`` (the paper frame's third axis), m; thrust is normalized 0..1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from offboard.references import LinearYaw, join_duration_s, quintic_join
from offboard.references.core import ReferenceBase
from offboard.references.segment import PiecewiseQuintic, quintic_coefficients
from offboard.service.config import GRAVITY_M_S2, ServiceConfig

# Lift-off: climbing faster than LIFTOFF_CLIMB_M_S for LIFTOFF_SAMPLES samples in a row, or risen LIFTOFF_HEIGHT_M
# above the ground it stood on and climbing. Each well above the estimate's noise (the default vehicle: 1 cm,
# 2 cm/s).
LIFTOFF_CLIMB_M_S = 0.1
LIFTOFF_SAMPLES = 3
LIFTOFF_HEIGHT_M = 0.05
LIFTOFF_RISEN_CLIMB_M_S = 0.05
# The vertical acceleration at lift-off from the climb rate's change over this long (a shorter window is noisier).
ACCELERATION_WINDOW_S = 0.1
MAX_LIFTOFF_ACCELERATION_M_S2 = 3.0
JOIN_MIN_S = 2.0  # the shortest climb
# Touchdown (TouchdownDetector): the vehicle descends this share of the landing speed slower than its reference
# (descending at TOUCHDOWN_DESCENT_FRACTION of it or faster), TOUCHDOWN_SAMPLES samples in a row.
TOUCHDOWN_SPEED_FRACTION = 0.7
TOUCHDOWN_DESCENT_FRACTION = 0.8
TOUCHDOWN_SAMPLES = 2
LANDING_ACCEL_S = 1.0  # the descent reaches the landing speed in this long (a quintic from rest)
LANDING_DEPTH_M = 2.0  # the descent reference goes on this far below the ground it left (touchdown ends it)


@dataclass(frozen=True)
class GroundSettings:
    """PX4's take-off and landing parameters as the service flies them (SI; thrust normalized).

    ``hover_thrust`` is the normalized hover thrust of the service's thrust model (MPC_THR_HOVER); the ramp's end
    is PX4's: ``hover (1 + MPC_Z_VEL_P_ACC · MPC_TKO_SPEED / g)``, at most ``thrust_max``.
    """

    spoolup_s: float = 1.0  # COM_SPOOLUP_TIME
    ramp_s: float = 3.0  # MPC_TKO_RAMP_T
    takeoff_speed_m_s: float = 1.5  # MPC_TKO_SPEED
    tilt_max_rad: float = math.radians(12.0)  # MPC_TILTMAX_LND
    takeoff_altitude_m: float = 2.5  # MIS_TAKEOFF_ALT
    land_speed_m_s: float = 0.7  # MPC_LAND_SPEED
    z_vel_p_acc: float = 4.0  # MPC_Z_VEL_P_ACC
    hover_thrust: float = 0.5
    thrust_max: float = 0.95

    @property
    def ramp_end_thrust(self) -> float:
        """The thrust at the end of the ramp (normalized)."""
        return min(self.thrust_max, self.hover_thrust * (1.0 + self.z_vel_p_acc * self.takeoff_speed_m_s
                                                         / GRAVITY_M_S2))

    @classmethod
    def from_params(cls, params: Mapping[str, float], hover_thrust: float, thrust_max: float,
                    takeoff_altitude_m: float | None = None) -> GroundSettings:
        """From PX4's parameters (a missing one keeps PX4's default); ``takeoff_altitude_m`` overrides
        MIS_TAKEOFF_ALT."""
        d = cls()
        alt = params.get("MIS_TAKEOFF_ALT", d.takeoff_altitude_m) if takeoff_altitude_m is None else takeoff_altitude_m
        return cls(spoolup_s=float(params.get("COM_SPOOLUP_TIME", d.spoolup_s)),
                   ramp_s=float(params.get("MPC_TKO_RAMP_T", d.ramp_s)),
                   takeoff_speed_m_s=float(params.get("MPC_TKO_SPEED", d.takeoff_speed_m_s)),
                   tilt_max_rad=math.radians(float(params.get("MPC_TILTMAX_LND", math.degrees(d.tilt_max_rad)))),
                   takeoff_altitude_m=float(alt),
                   land_speed_m_s=float(params.get("MPC_LAND_SPEED", d.land_speed_m_s)),
                   z_vel_p_acc=float(params.get("MPC_Z_VEL_P_ACC", d.z_vel_p_acc)),
                   hover_thrust=float(hover_thrust), thrust_max=float(thrust_max))


def ground_settings_for(cfg: ServiceConfig, params: Mapping[str, float]) -> GroundSettings:
    """The settings of the service configured by ``cfg`` on a vehicle with these parameters (PX4 names; PX4's
    defaults for the missing ones): the thrust model's hover thrust (the torque output's ``m g / T_max``),
    ``safety.thrust_max`` and ``mission.takeoff_altitude_m``."""
    v = cfg.vehicle
    hover = v.mass_kg * GRAVITY_M_S2 / v.max_thrust_n if cfg.output == "torque" else v.hover_thrust_normalized
    return GroundSettings.from_params(params, hover, cfg.thrust_max, cfg.takeoff_altitude_m)


# The vehicle's parameters the ground phases read (PX4 names), with what each is for.
GROUND_PARAMS = ("COM_SPOOLUP_TIME", "MPC_TKO_RAMP_T", "MPC_TKO_SPEED", "MIS_TAKEOFF_ALT", "MPC_LAND_SPEED",
                 "MPC_Z_VEL_P_ACC", "MPC_TILTMAX_LND")


def ramp_done(settings: GroundSettings, since_s: float) -> bool:
    """The spool-up and the ramp are over ``since_s`` after the take-off began: with or without a lift-off the
    controller flies from here (PX4's take-off state goes to flight after MPC_TKO_RAMP_T; a vehicle too heavy for
    the ramp's thrust is lifted by the integrals)."""
    return since_s >= settings.spoolup_s + settings.ramp_s


def takeoff_thrust(settings: GroundSettings, since_s: float) -> float:
    """The normalized thrust ``since_s`` after the vehicle was handed to the take-off: zero for the spool-up, then
    the linear ramp to :attr:`GroundSettings.ramp_end_thrust` over the ramp time, held there."""
    t = since_s - settings.spoolup_s
    if t <= 0.0:
        return 0.0
    end = settings.ramp_end_thrust
    if settings.ramp_s <= 0.0 or t >= settings.ramp_s:
        return end
    return end * t / settings.ramp_s


class LiftOffDetector:
    """Whether the vehicle has left the ground, sample by sample: climbing faster than :data:`LIFTOFF_CLIMB_M_S`
    for :data:`LIFTOFF_SAMPLES` samples in a row, or risen :data:`LIFTOFF_HEIGHT_M` above the ground it stood on
    while climbing; and its upward acceleration then (:class:`ClimbRate`)."""

    def __init__(self) -> None:
        self.climb = ClimbRate()
        self._climbing = 0

    def update(self, t_s: float, height_above_ground_m: float, climb_m_s: float) -> bool:
        self.climb.add(t_s, climb_m_s)
        self._climbing = self._climbing + 1 if climb_m_s > LIFTOFF_CLIMB_M_S else 0
        return self._climbing >= LIFTOFF_SAMPLES or (height_above_ground_m > LIFTOFF_HEIGHT_M
                                                     and climb_m_s > LIFTOFF_RISEN_CLIMB_M_S)


class ClimbRate:
    """The recent climb rates (vehicle time, up m/s), for the vertical acceleration at lift-off."""

    def __init__(self) -> None:
        self._samples: list[tuple[float, float]] = []

    def add(self, t_s: float, climb_m_s: float) -> None:
        self._samples.append((t_s, climb_m_s))
        while len(self._samples) > 2 and self._samples[1][0] <= t_s - ACCELERATION_WINDOW_S:
            self._samples.pop(0)

    def acceleration_m_s2(self) -> float:
        """The climb rate's change per second over the window (0 without two samples), clipped to
        ``[0, MAX_LIFTOFF_ACCELERATION_M_S2]``: a lifting vehicle accelerates upwards."""
        if len(self._samples) < 2:
            return 0.0
        (t0, v0), (t1, v1) = self._samples[0], self._samples[-1]
        if t1 <= t0:
            return 0.0
        return min(max((v1 - v0) / (t1 - t0), 0.0), MAX_LIFTOFF_ACCELERATION_M_S2)


def lift_off_integral_force_n(thrust_n: float, mass_kg: float, acceleration_up_m_s2: float) -> float:
    """The vertical force (N) the law's position integral starts with at lift-off: what the thrust that lifted the
    vehicle gives beyond the law's own model of it, ``thrust − m (g + a)`` (the law asks ``m (g + a)`` for its
    reference's acceleration ``a`` with no error): the weight the law was not told of."""
    return thrust_n - mass_kg * (GRAVITY_M_S2 + acceleration_up_m_s2)


def climb_reference(t_s: float, position_m: np.ndarray, velocity_m_s: np.ndarray, acceleration_up_m_s2: float,
                    target_up_m: float, speed_m_s: float, yaw_rad: float) -> ReferenceBase:
    """From the vehicle at ``t_s`` (position, velocity, and its upward acceleration) straight up to
    ``target_up_m`` above it at ``speed_m_s`` peak, arriving at rest (a quintic), then holding there at
    ``yaw_rad``; its ``tf_s`` is the arrival."""
    p = np.asarray(position_m, dtype=float)
    target = np.array([p[0], p[1], float(target_up_m)])
    distance = max(float(target_up_m) - float(p[2]), 0.0)
    t_end = t_s + join_duration_s(distance, speed_m_s, JOIN_MIN_S)
    start = np.array([p, np.asarray(velocity_m_s, dtype=float), [0.0, 0.0, float(acceleration_up_m_s2)]])
    return quintic_join(t_s, start, t_end, np.array([target, np.zeros(3), np.zeros(3)]), LinearYaw(yaw_rad, yaw_rad))


def descent_reference(t_s: float, position_m: np.ndarray, speed_m_s: float, ground_up_m: float,
                      yaw_rad: float) -> ReferenceBase:
    """From rest at ``position_m`` at ``t_s`` straight down: speeding up to ``speed_m_s`` over
    :data:`LANDING_ACCEL_S` (a quintic), then at that speed to :data:`LANDING_DEPTH_M` below ``ground_up_m``
    (touchdown ends the landing before)."""
    p = np.asarray(position_m, dtype=float)
    v = float(speed_m_s)
    t1 = t_s + LANDING_ACCEL_S
    drop = 0.5 * v * LANDING_ACCEL_S  # the quintic's distance to reach v from rest with zero end acceleration
    p1 = p - np.array([0.0, 0.0, drop])
    c = np.zeros((2, 6, 3))
    c[0] = quintic_coefficients(LANDING_ACCEL_S, np.array([p, np.zeros(3), np.zeros(3)]),
                                np.array([p1, [0.0, 0.0, -v], np.zeros(3)]))
    c[1, 0] = p1
    c[1, 1] = [0.0, 0.0, -v]
    depth = max(float(p1[2]) - (float(ground_up_m) - LANDING_DEPTH_M), 0.1)
    return PiecewiseQuintic(np.array([t_s, t1, t1 + depth / v]), c, LinearYaw(yaw_rad, yaw_rad))


class TouchdownDetector:
    """Whether a descending vehicle has touched down, sample by sample: while its reference descends at
    :data:`TOUCHDOWN_DESCENT_FRACTION` of the landing speed or faster, the vehicle descends slower than its
    reference by :data:`TOUCHDOWN_SPEED_FRACTION` of the landing speed, for :data:`TOUCHDOWN_SAMPLES` samples in
    a row (a vehicle on its gear has stopped; its reference goes on)."""

    def __init__(self, land_speed_m_s: float) -> None:
        self.land_speed_m_s = float(land_speed_m_s)
        self._stopped = 0

    def update(self, climb_m_s: float, reference_climb_m_s: float) -> bool:
        v = self.land_speed_m_s
        stopped = (reference_climb_m_s <= -TOUCHDOWN_DESCENT_FRACTION * v
                   and climb_m_s - reference_climb_m_s > TOUCHDOWN_SPEED_FRACTION * v)
        self._stopped = self._stopped + 1 if stopped else 0
        return self._stopped >= TOUCHDOWN_SAMPLES


GROUND_CLEARANCE_M = 0.3  # a reference starting higher than this above the ground starts in the air


def takeoff_height_up_m(reference: ReferenceBase, ground_up_m: float, takeoff_altitude_m: float,
                        as_written: bool, step_s: float = 0.05) -> float:
    """Where the take-off from ``ground_up_m`` climbs (up, m). Flown as written (``trajectory_start: config``): the
    reference's start height when it starts in the air (more than :data:`GROUND_CLEARANCE_M` up), else the take-off
    altitude, or the reference's highest point when it stays lower (its part below is the take-off's). Moved to the
    vehicle (``current``): the take-off altitude above the ground."""
    start_up = float(reference.start_m[2])
    if not as_written:
        return ground_up_m + takeoff_altitude_m
    if start_up > ground_up_m + GROUND_CLEARANCE_M:
        return start_up
    n = max(2, int(math.ceil(reference.duration_s / step_s)) + 1)
    highest = float(np.max(reference.sample_many(np.linspace(reference.t0_s, reference.tf_s, n))[:, 2]))
    return ground_up_m + min(takeoff_altitude_m, max(highest - ground_up_m, GROUND_CLEARANCE_M))


def entry_time_s(reference: ReferenceBase, min_up_m: float, step_s: float = 0.05) -> float:
    """The first time (s) the reference is at least ``min_up_m`` up: its start when it starts there; where a
    reference that starts lower first rises to it (a flight from the ground joins it in the air); its end when
    it never does."""
    if float(reference.start_m[2]) >= min_up_m:
        return float(reference.t0_s)
    n = max(2, int(math.ceil(reference.duration_s / step_s)) + 1)
    t = np.linspace(reference.t0_s, reference.tf_s, n)
    up = reference.sample_many(t)[:, 2]
    above = np.nonzero(up >= min_up_m - 1e-9)[0]
    return float(t[above[0]]) if above.size else float(reference.tf_s)
