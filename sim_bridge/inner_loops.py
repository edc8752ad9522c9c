"""The vehicle's inner loops as one unit: which setpoint each mode flies, position → attitude → rate → mixer.

:class:`InnerLoops` turns the commander's mode, the offboard setpoint and the state estimate into the body wrench
(collective thrust in N, torque in N·m) for one step, as PX4's multicopter stack does: ``mc_pos_control`` (with
the hover thrust estimator) → ``mc_att_control`` (tilt priority, yaw-rate feed-forward) → ``mc_rate_control``
(PID on normalized torques) → ``control_allocator`` (quad X, per-motor saturation, THR_MDL_FAC) → motors. The
gains come from the vehicle's parameters (rebuilt when a parameter changes). With a mixer, the attitude loop, the
rate loop and the allocation of a step are one compiled call (``_attitude_rates_mix``, the same functions in the
same order as their Python composition, which ``InnerLoops.fused = False`` flies instead). Without a mixer (the paper's
plant), a normalized torque is scaled by ``plant.max_torque_nm`` and the thrust by ``max_thrust_n``.

It asks for a mode change only where PX4's flight tasks do (the takeoff has reached its altitude) through
``request_mode``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from offboard._jit import njit
from offboard.px4.params import ParamStore
from sim_bridge import mixer as mx
from sim_bridge import wire
from sim_bridge.control import (
    PositionController,
    PositionGains,
    PositionSetpoint,
    Px4AttitudeGains,
    Px4RateControl,
    px4_attitude_gains,
    px4_attitude_rate_setpoint,
    px4_attitude_rates,
    px4_rate_gains,
    px4_rate_pid,
)
from sim_bridge.hover_thrust import HoverThrustEstimator
from sim_bridge.land_detector import DESCENT_FACTOR
from sim_bridge.moves import LineMove, MoveLimits
from sim_bridge.plants import NominalModel, TrueState, VehicleLimits
from sim_bridge.px4 import Mode
from sim_bridge.setpoints import ActuatorSetpoint, Setpoint, VehicleAttitudeSetpoint
from sim_bridge.takeoff import WANT_TAKEOFF_ABOVE_M, WANT_TAKEOFF_CLIMB_M_S, TakeoffHandling

HTE_IN_AIR_M = 1.0  # PX4's hover thrust estimator runs once the vehicle is this far above the ground
MOVE_MODES = frozenset({Mode.AUTO_LOITER, Mode.AUTO_RTL})  # the modes that fly a line move when they have one


class GroundState(NamedTuple):
    """The land detector's states as the loops read them."""

    ground_contact: bool
    maybe_landed: bool
    landed: bool


@njit(cache=True)
def _attitude_rates_mix(
    q_ned_frd: np.ndarray, q_sp_ned_frd: np.ndarray, attitude_gains: np.ndarray, yawspeed_sp_rad_s: float,
    use_attitude: bool, rate_sp: np.ndarray, omega_frd_rad_s: np.ndarray, prev_rate: np.ndarray, has_prev: bool,
    alpha: float, integral: np.ndarray, accel: np.ndarray, rate_gains: np.ndarray, sat_pos: np.ndarray,
    sat_neg: np.ndarray, landed: bool, dt_s: float, thrust_norm: float, mix: np.ndarray, unmix: np.ndarray,
    effectiveness: np.ndarray, model_factor: float, true_factor: float, torque_sp: np.ndarray,
    unallocated: np.ndarray, wrench: np.ndarray,
) -> None:
    """One step of attitude P (when ``use_attitude``) → rate PID → clip → mixer, in one compiled call.

    The same functions in the same order as the Python composition (``px4_attitude_rates``, ``px4_rate_pid``,
    ``np.clip`` to ±1, ``mixer.motors_to_wrench``, ``Px4RateControl.set_saturation``), so the same numbers.
    Writes in place: ``rate_sp`` (rad/s, FRD; read as given when not ``use_attitude``), the rate loop's state
    (``prev_rate`` becomes ``omega_frd_rad_s``, ``integral``, ``accel``, the saturation flags), ``torque_sp``
    (normalized), ``unallocated`` and ``wrench`` (τx, τy, τz N·m, thrust N). ``attitude_gains``: MC_*_P (3),
    MC_YAW_WEIGHT, MC_*RATE_MAX (3, rad/s); ``rate_gains``: rows P, I, D, FF, integral limit.
    """
    if use_attitude:
        r = px4_attitude_rates(q_ned_frd, q_sp_ned_frd, attitude_gains[0:3], attitude_gains[3], yawspeed_sp_rad_s,
                               attitude_gains[4:7])
        for k in range(3):
            rate_sp[k] = r[k]
    rate = omega_frd_rad_s.copy()
    torque, new_integral, new_accel = px4_rate_pid(
        rate_sp, rate, prev_rate, accel, alpha, has_prev, integral, rate_gains[0], rate_gains[1], rate_gains[2],
        rate_gains[3], rate_gains[4], sat_pos, sat_neg, landed, dt_s)
    control = np.empty(4)
    for k in range(3):
        prev_rate[k] = rate[k]
        integral[k] = new_integral[k]
        accel[k] = new_accel[k]
        v = torque[k]
        if v < -1.0:
            v = -1.0
        elif v > 1.0:
            v = 1.0
        torque_sp[k] = v
        control[k] = v
    control[3] = thrust_norm
    w, u = mx.motors_to_wrench(mix, unmix, effectiveness, control, model_factor, true_factor)
    for k in range(4):
        wrench[k] = w[k]
        unallocated[k] = u[k]
    for k in range(3):
        sat_pos[k] = u[k] > 1e-4
        sat_neg[k] = u[k] < -1e-4


class InnerLoops:
    """Position, attitude, rate loops and mixer of one vehicle, and the hold / takeoff / land setpoints of its modes.

    Parameters
    ----------
    params
        The vehicle's parameters (MPC_*, MC_*, THR_MDL_FAC, HTE_*), read when their version changes.
    nominal, limits
        What the controllers are told about the vehicle (gravity), and its actuator limits.
    geometry
        The quad-X airframe the mixer allocates for (None: no mixer, normalized torques scaled by the limits).
    true_thrust_curve
        The motors' true thrust-curve factor (the physics; the vehicle compensates with THR_MDL_FAC).
    request_mode
        Called to leave AUTO_TAKEOFF for AUTO_LOITER when the takeoff altitude is reached.

    Notes
    -----
    ``rate_sp`` (rad/s, FRD), ``torque_sp`` (normalized) and ``unallocated`` are the last step's values; the
    compiled step writes them in place, so a caller keeping one across steps takes a copy.
    """

    def __init__(self, params: ParamStore, nominal: NominalModel, limits: VehicleLimits,
                 geometry: mx.QuadXGeometry | None, true_thrust_curve: float,
                 request_mode: Callable[[], None]) -> None:
        self.params = params
        self.limits = limits
        self.g = nominal.gravity_m_s2
        self.geometry = geometry
        self.true_thrust_curve = true_thrust_curve
        self._true_thrust_curve = float(true_thrust_curve)
        if geometry is not None:
            self._effectiveness = geometry.effectiveness()
            self._mix, self._unit_wrench = mx.normalized_mix(self._effectiveness)
            self._unmix = np.linalg.pinv(self._mix)
        # One compiled call per step for attitude → rates → mixer (``_attitude_rates_mix``) when there is a mixer;
        # False: the Python composition of the same functions (kept to check the compiled step against).
        self.fused = geometry is not None
        self._fused_rate_sp = np.zeros(3)
        self._fused_torque_sp = np.zeros(3)
        self._fused_unallocated = np.zeros(4)
        self._fused_wrench = np.zeros(4)
        self._request_takeoff_done = request_mode
        self._gains_version = -1
        self._att_gains: Px4AttitudeGains | None = None
        self._pos_gains: PositionGains | None = None
        self.rate_ctrl = Px4RateControl(px4_rate_gains(self.params))
        self.pos_ctrl = PositionController(self._position_gains(), nominal.gravity_m_s2)
        self.hte = HoverThrustEstimator(params["MPC_THR_HOVER"], params["HTE_HT_ERR_INIT"], params["HTE_HT_NOISE"],
                                        params["HTE_ACC_GATE"])
        self.hover_thrust = params["MPC_THR_HOVER"]
        self.hold_sp: PositionSetpoint | None = None
        self.move: LineMove | None = None  # the auto mode's line move (Hold with a reposition, Return), if any
        self.move_lands = False  # ... flown as a landing: its horizontal part, descending at the land speed
        self._next_leg: tuple[np.ndarray, MoveLimits, float, bool] | None = None  # a leg waiting for the move
        self.takeoff = TakeoffHandling()
        self.takeoff_alt_d_m = 0.0  # the takeoff's altitude (NED down, m) and how far it climbs (m)
        self.takeoff_climb_m = 0.0
        self._hte_in_air = False
        self.climb_rate_controlled = False  # the last step controlled the vertical speed (a position mode)
        self.descending = False  # ... and asked for a descent (the land detector's "in descend")
        self.q_sp = np.array([1.0, 0.0, 0.0, 0.0])
        self.rate_sp = np.zeros(3)
        self.thrust_sp = 0.0
        self.torque_sp = np.zeros(3)  # normalized, the rate loop's output
        self.unallocated = np.zeros(4)
        self._last_sample_time_s = -math.inf

    def start_in_air(self) -> None:
        """A vehicle that starts flying: past its takeoff, its hover thrust estimator running."""
        self.takeoff.start_in_air()
        self._hte_in_air = True

    def reset(self) -> None:
        """Forget integrators, filters, the hold point and the move (arming)."""
        self.rate_ctrl.reset()
        self.pos_ctrl.reset()
        self.hold_sp = None
        self.move = None
        self._next_leg = None

    # ------------------------------------------------------------------------------------------ gains

    def _refresh_gains(self) -> None:
        p = self.params
        self._gains_version = p.version
        self._att_gains = px4_attitude_gains(p)
        self._pos_gains = PositionGains(
            p["MPC_XY_P"], p["MPC_Z_P"], p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_P_ACC"],
            p["MPC_Z_VEL_I_ACC"], p["MPC_XY_VEL_MAX"], p["MPC_Z_VEL_MAX_UP"], p["MPC_Z_VEL_MAX_DN"],
            math.radians(p["MPC_TILTMAX_AIR"]), p["MPC_THR_MIN"], p["MPC_THR_MAX"], p["MPC_THR_HOVER"])
        self._att_packed = np.concatenate((self._att_gains.p, [self._att_gains.yaw_weight],
                                           self._att_gains.max_rate_rad_s)).astype(float)
        rate_gains = px4_rate_gains(self.params)
        self._rate_packed = np.stack([rate_gains.p, rate_gains.i, rate_gains.d, rate_gains.ff,
                                      rate_gains.integral_limit]).astype(float)
        self._thr_mdl_fac = float(p["THR_MDL_FAC"])
        if hasattr(self, "rate_ctrl"):
            self.rate_ctrl.gains = rate_gains

    def _position_gains(self) -> PositionGains:
        """The position controller's gains (a fresh copy: callers may adjust it)."""
        if self._gains_version != self.params.version:
            self._refresh_gains()
        assert self._pos_gains is not None
        return dataclasses.replace(self._pos_gains)

    def attitude_gains(self) -> Px4AttitudeGains:
        """The attitude loop's gains (shared, not to be modified)."""
        if self._gains_version != self.params.version:
            self._refresh_gains()
        assert self._att_gains is not None
        return self._att_gains

    # ------------------------------------------------------------------------------------------ modes

    def on_enter(self, mode: Mode) -> None:
        """A new mode: a new hold point, no move (the takeoff's altitude is set by the vehicle: ``set_takeoff``; a
        move by ``fly_to``)."""
        self.hold_sp = None
        self.move = None
        self._next_leg = None
        self.pos_ctrl.reset()

    def brake(self) -> None:
        """Stop the move: hold at the braking point (PX4's reposition without a point: a pause)."""
        self.move = None
        self._next_leg = None
        self.hold_sp = None

    def fly_to(self, target_ned_m: np.ndarray, limits: MoveLimits, yaw_rad: float, e: TrueState,
               land: bool = False, after: bool = False) -> None:
        """Fly a line move to ``target_ned_m`` (heading ``yaw_rad``, NaN: face the target) in Hold or Return.

        The move starts where the setpoint is: the move in progress (its position, velocity along the new line and
        yaw setpoint, so the setpoint does not jump), else the estimate. With ``after`` it starts once the move in
        progress has reached its target, from there (the legs of Return: one straight line after the other; a later
        call replaces a waiting leg). With ``land`` only its horizontal part is flown, descending at the land speed
        (Return's landing).
        """
        if after and self.move is not None and not self.move.finished:
            self._next_leg = (np.array(target_ned_m, dtype=float), limits, float(yaw_rad), land)
            return
        if self.move is not None:
            now = self.move.sample()
            start, velocity, yaw = now.position_ned_m, now.velocity_ned_m_s, now.yaw_rad
        else:
            start, velocity, yaw = e.position_ned_m, e.velocity_ned_m_s, yaw_of(e)
        target = np.array(target_ned_m, dtype=float)
        if land:
            target[2] = start[2]
            velocity = np.array([velocity[0], velocity[1], 0.0])
        self.move = LineMove(start, target, limits, yaw_rad, yaw, velocity)
        self.move_lands = land
        self._next_leg = None
        self.hold_sp = None

    def set_takeoff(self, altitude_d_m: float, estimate: TrueState) -> None:
        """The takeoff climbs to ``altitude_d_m`` (NED down, m) above where the vehicle is."""
        self.takeoff_alt_d_m = float(altitude_d_m)
        self.takeoff_climb_m = float(estimate.position_ned_m[2]) - self.takeoff_alt_d_m
        self.hold_sp = None

    def on_new_setpoint_kind(self) -> None:
        self.rate_ctrl.reset()
        self.pos_ctrl.reset()

    def _hold_setpoint(self, e: TrueState) -> PositionSetpoint:
        if self.hold_sp is None:
            brake = e.position_ned_m + 0.5 * e.velocity_ned_m_s  # stop near where it is, as PX4 brakes
            self.hold_sp = PositionSetpoint(brake, np.zeros(3), np.full(3, math.nan), yaw_of(e))
        return self.hold_sp

    # ------------------------------------------------------------------------------------------ step

    def update(self, mode: Mode, armed: bool, ground: GroundState, sp: Setpoint | None, e: TrueState,
               imu: TrueState, dt: float, sample_time_s: float, time_s: float,
               home_ned_m: np.ndarray | None) -> tuple[float, np.ndarray]:
        """Thrust (N) and body torque (N·m) the motors give this step.

        ``e`` is the estimator's latest sample (of time ``sample_time_s``), ``imu`` the current attitude and rates,
        ``ground`` the land detector's states; ``time_s`` the vehicle's time, ``home_ned_m`` its home (None before
        the estimator has one).
        """
        self._hover_thrust_estimate(armed, ground.landed, e, sample_time_s, home_ned_m)
        self.climb_rate_controlled = False
        self.descending = False
        # PX4's rate controller holds its integrator while maybe landed or landed.
        on_ground = ground.landed or ground.maybe_landed
        if not armed:
            self.rate_ctrl.reset()
            self.pos_ctrl.reset()
            self.takeoff.update(time_s, False, ground.landed, False, 0.0, 0.0, dt)
            self.thrust_sp = 0.0
            self.torque_sp = np.zeros(3)
            return 0.0, np.zeros(3)
        if mode is Mode.OFFBOARD and isinstance(sp, (ActuatorSetpoint, VehicleAttitudeSetpoint)):
            # PX4: without position control the takeoff handling is skipped (flight once armed)
            self.takeoff.start_in_air()
        if mode is Mode.OFFBOARD and isinstance(sp, ActuatorSetpoint):
            return self._actuators(sp)
        if mode is Mode.OFFBOARD and isinstance(sp, VehicleAttitudeSetpoint):
            thrust = sp.thrust
            if sp.q_ned_frd is not None:
                self.q_sp = sp.q_ned_frd
                return self._attitude_rates(sp.q_ned_frd, sp.yaw_rate_rad_s, thrust, imu, on_ground, dt)
            else:
                lim = self.attitude_gains().max_rate_rad_s
                rate_sp = np.clip(sp.rates_frd_rad_s, -lim, lim)
            return self._rates(rate_sp, thrust, imu, on_ground, dt)
        pos_sp = self._mode_setpoint(mode, sp, e, home_ned_m, dt, ground.landed)
        p = self.params
        self.climb_rate_controlled = True
        climb = -float(pos_sp.velocity_ned_m_s[2]) if math.isfinite(pos_sp.velocity_ned_m_s[2]) else 0.0
        # PX4's auto modes ask for a takeoff from where the move goes (its unsmoothed setpoint), not from the
        # smoothed setpoint, which stays with the vehicle while it is landed
        goal_d = pos_sp.position_ned_m[2]
        if mode in MOVE_MODES and self.move is not None and not self.move_lands:
            goal_d = self.move.target_ned_m[2]
        above = e.position_ned_m[2] - goal_d  # NaN when the height is not controlled
        want_takeoff = climb > WANT_TAKEOFF_CLIMB_M_S or (math.isfinite(above) and above > WANT_TAKEOFF_ABOVE_M)
        self.takeoff.update(time_s, True, ground.landed, want_takeoff, p["COM_SPOOLUP_TIME"], p["MPC_TKO_RAMP_T"], dt)
        # PX4's land detector: the mode's (flight task's) vertical speed setpoint asks for a descent
        self.descending = -climb >= DESCENT_FACTOR * p["LNDMC_Z_VEL_MAX"]
        gains = self._position_gains()
        desired_up = gains.z_vel_max_up
        if mode is Mode.AUTO_TAKEOFF:
            desired_up = min(desired_up, p["MPC_TKO_SPEED"])
        gains.z_vel_max_up = min(self.takeoff.speed_up_limit_m_s(desired_up, gains.z_vel_p), gains.z_vel_max_up)
        if not self.takeoff.flying:  # PX4: the landing tilt, no minimum thrust, the hover thrust parameter
            gains.tilt_max_rad = min(gains.tilt_max_rad, math.radians(p["MPC_TILTMAX_LND"]))
            gains.thr_min = 0.0
            self.hover_thrust = gains.hover_thrust
        elif not self._use_hte():
            self.hover_thrust = gains.hover_thrust
        gains.hover_thrust = self.hover_thrust
        self.pos_ctrl.gains = gains
        if self.takeoff.not_taken_off or (self.takeoff.flying and ground.ground_contact):
            # PX4: an empty setpoint with a large downward acceleration: level, zero thrust, integrators reset
            self.pos_ctrl.reset()
            self.hold_sp = None
            level = wire.quat_from_euler_zyx(0.0, 0.0, yaw_of(imu))
            self.q_sp = level
            return self._attitude_rates(level, math.nan, 0.0, imu, on_ground, dt)
        if self.takeoff.flying and self._use_hte() and self.hte.valid:  # PX4: PositionControl::updateHoverThrust
            self.pos_ctrl.update_hover_thrust(self.hte.hover_thrust)
            self.hover_thrust = self.pos_ctrl.gains.hover_thrust
        q_sp, thrust = self.pos_ctrl.update(pos_sp, e.position_ned_m, e.velocity_ned_m_s, dt)
        if mode is Mode.AUTO_TAKEOFF and e.position_ned_m[2] < self.takeoff_alt_d_m + self._takeoff_acceptance_m():
            self._request_takeoff_done()  # Hold (its entry forgets the hold point): at the takeoff's point
            self.hold_sp = PositionSetpoint(pos_sp.position_ned_m.copy(), np.zeros(3), np.full(3, math.nan),
                                            pos_sp.yaw_rad)
        self.q_sp = q_sp
        return self._attitude_rates(q_sp, pos_sp.yaw_rate_rad_s, thrust, imu, on_ground, dt)

    def _mode_setpoint(self, mode: Mode, sp: Setpoint | None, e: TrueState, home_ned_m: np.ndarray | None,
                       dt: float, landed: bool) -> PositionSetpoint:
        """The position setpoint the mode flies: offboard's, a move, a hold, a landing descent or the takeoff
        climb."""
        if mode is Mode.OFFBOARD and isinstance(sp, PositionSetpoint):
            return sp
        if mode in MOVE_MODES and self.move is not None:
            if landed:  # PX4 re-activates the flight task while landed: the trajectory starts where the vehicle is
                self.move.restart(e.position_ned_m)
            m = self.move.advance(dt, e.position_ned_m)
            if self.move.finished and self._next_leg is not None:
                target, limits, yaw, land = self._next_leg
                self.fly_to(target, limits, yaw, e, land)
            if self.move_lands:
                return PositionSetpoint(np.array([m.position_ned_m[0], m.position_ned_m[1], math.nan]),
                                        np.array([m.velocity_ned_m_s[0], m.velocity_ned_m_s[1],
                                                  self.land_speed_m_s(e, home_ned_m)]),
                                        np.array([m.acceleration_ned_m_s2[0], m.acceleration_ned_m_s2[1], math.nan]),
                                        m.yaw_rad, m.yaw_rate_rad_s)
            return PositionSetpoint(m.position_ned_m, m.velocity_ned_m_s, m.acceleration_ned_m_s2, m.yaw_rad,
                                    m.yaw_rate_rad_s)
        if mode is Mode.AUTO_LAND:
            h = self._hold_setpoint(e)
            return PositionSetpoint(np.array([h.position_ned_m[0], h.position_ned_m[1], math.nan]),
                                    np.array([0.0, 0.0, self.land_speed_m_s(e, home_ned_m)]), np.full(3, math.nan),
                                    h.yaw_rad)
        if mode is Mode.AUTO_TAKEOFF:
            h = self._hold_setpoint(e)
            return PositionSetpoint(np.array([h.position_ned_m[0], h.position_ned_m[1], self.takeoff_alt_d_m]),
                                    np.zeros(3), np.full(3, math.nan), h.yaw_rad)
        return self._hold_setpoint(e)

    def land_speed_m_s(self, e: TrueState, home_ned_m: np.ndarray | None) -> float:
        """PX4's landing descent speed at the vehicle's height above home: MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1,
        MPC_LAND_SPEED below MPC_LAND_ALT2, linear in between."""
        p = self.params
        ground_d = float(home_ned_m[2]) if home_ned_m is not None else 0.0
        height = ground_d - float(e.position_ned_m[2])
        alt1, alt2 = p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]
        slow, fast = p["MPC_LAND_SPEED"], p["MPC_Z_VEL_MAX_DN"]
        if height <= alt2 or alt1 <= alt2:
            return slow if height <= alt2 else fast
        if height >= alt1:
            return fast
        return slow + (height - alt2) / (alt1 - alt2) * (fast - slow)

    def _takeoff_acceptance_m(self) -> float:
        """PX4's takeoff is done within NAV_MC_ALT_RAD of its altitude (half the climb when that is smaller)."""
        return min(self.params["NAV_MC_ALT_RAD"], 0.5 * self.takeoff_climb_m) if self.takeoff_climb_m > 0.0 \
            else self.params["NAV_MC_ALT_RAD"]

    def _use_hte(self) -> bool:
        return int(self.params["MPC_USE_HTE"]) == 1

    def _hover_thrust_estimate(self, armed: bool, landed: bool, e: TrueState, sample_time_s: float,
                               home_ned_m: np.ndarray | None) -> None:
        """PX4's estimator runs on each new state sample while armed and in the air (not landed, and once more than
        HTE_IN_AIR_M above the ground: the land detector's "not landed" comes before the feet leave it); reset while
        disarmed."""
        if not armed:
            if self.hte.valid or self.hte.initial != self.params["MPC_THR_HOVER"]:
                self.hte.initial = self.params["MPC_THR_HOVER"]
                self.hte.reset()
            self.hover_thrust = self.params["MPC_THR_HOVER"]
            return
        if sample_time_s <= self._last_sample_time_s:
            return
        dt = sample_time_s - self._last_sample_time_s
        self._last_sample_time_s = sample_time_s
        if landed:
            self._hte_in_air = False
        elif home_ned_m is not None and float(home_ned_m[2]) - float(e.position_ned_m[2]) > HTE_IN_AIR_M:
            self._hte_in_air = True
        if not self._hte_in_air:
            self.hte.invalidate()
            return
        R = wire.rotation_from_quat(e.q_ned_frd)
        acc_up = -(R @ e.specific_force_frd_m_s2)[2] - self.g
        thrust_allocated = self.thrust_sp - float(self.unallocated[3])
        thrust_up = thrust_allocated * R[2, 2]
        v = e.velocity_ned_m_s
        self.hte.update(sample_time_s, dt, acc_up, thrust_up, float(v[2]), math.hypot(v[0], v[1]))

    def _attitude_rates(self, q_sp: np.ndarray, yaw_rate_rad_s: float, thrust: float, imu: TrueState, landed: bool,
                        dt: float) -> tuple[float, np.ndarray]:
        """PX4's attitude controller towards ``q_sp`` (with the yaw-rate feed-forward), then the rate loop."""
        if self.fused:
            return self._fused(q_sp, yaw_rate_rad_s, None, thrust, imu, landed, dt)
        rate_sp = px4_attitude_rate_setpoint(imu.q_ned_frd, q_sp, self.attitude_gains(), yaw_rate_rad_s)
        return self._rates(rate_sp, thrust, imu, landed, dt)

    def _fused(self, q_sp: np.ndarray | None, yaw_rate_rad_s: float, rate_sp: np.ndarray | None, thrust: float,
               imu: TrueState, landed: bool, dt: float) -> tuple[float, np.ndarray]:
        """:meth:`_attitude_rates` (``q_sp`` given) or :meth:`_rates` (``rate_sp`` given) in one compiled call."""
        if self._gains_version != self.params.version:
            self._refresh_gains()
        rc = self.rate_ctrl
        has_prev = rc.prev_rate_rad_s is not None and dt > 0.0
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * rc.dgyro_cutoff_hz)) if has_prev else 0.0
        if rc.prev_rate_rad_s is None:
            rc.prev_rate_rad_s = np.zeros(3)  # not read (no previous rate); the call writes this step's rate into it
        out_rate_sp = self._fused_rate_sp
        if rate_sp is not None:
            out_rate_sp[:] = rate_sp
        self.thrust_sp = float(thrust)
        wrench = self._fused_wrench
        _attitude_rates_mix(
            imu.q_ned_frd, _NO_ATTITUDE if q_sp is None else np.asarray(q_sp, dtype=float), self._att_packed,
            float(yaw_rate_rad_s), q_sp is not None, out_rate_sp, imu.omega_frd_rad_s, rc.prev_rate_rad_s, has_prev,
            alpha, rc.integral, rc.accel_rad_s2, self._rate_packed, rc.saturated_positive, rc.saturated_negative,
            bool(landed), float(dt), self.thrust_sp, self._mix, self._unmix, self._effectiveness,
            self._thr_mdl_fac, self._true_thrust_curve, self._fused_torque_sp,
            self._fused_unallocated, wrench)
        self.rate_sp = out_rate_sp
        self.torque_sp = self._fused_torque_sp
        self.unallocated = self._fused_unallocated
        return float(wrench[3]), wrench[:3].copy()

    def _rates(self, rate_sp: np.ndarray, thrust: float, imu: TrueState, landed: bool,
               dt: float) -> tuple[float, np.ndarray]:
        if self.fused:
            return self._fused(None, math.nan, rate_sp, thrust, imu, landed, dt)
        self.rate_sp = rate_sp
        self.thrust_sp = float(thrust)
        if self._gains_version != self.params.version:
            self._refresh_gains()
        torque = np.clip(self.rate_ctrl.update(rate_sp, imu.omega_frd_rad_s, dt, landed), -1.0, 1.0)
        self.torque_sp = torque
        return self._mix_normalized(torque, self.thrust_sp)

    def _mix_normalized(self, torque_norm: np.ndarray, thrust_norm: float) -> tuple[float, np.ndarray]:
        """Normalized torque and thrust → the motors' wrench; the unallocated part goes to the rate loop."""
        if self.geometry is None:
            self.unallocated = np.zeros(4)
            return thrust_norm * self.limits.max_thrust_n, torque_norm * self.limits.max_torque_nm
        control = np.array([torque_norm[0], torque_norm[1], torque_norm[2], thrust_norm])
        wrench, self.unallocated = mx.motors_to_wrench(self._mix, self._unmix, self._effectiveness, control,
                                                       self.params["THR_MDL_FAC"], self.true_thrust_curve)
        self.rate_ctrl.set_saturation(self.unallocated[:3])
        return float(wrench[3]), wrench[:3].copy()

    def _actuators(self, sp: ActuatorSetpoint) -> tuple[float, np.ndarray]:
        """An SI wrench from SET_ACTUATOR_CONTROL_TARGET: straight to the plant, or through the mixer."""
        if self.geometry is None:
            self.thrust_sp = sp.thrust_n / self.limits.max_thrust_n
            return sp.thrust_n, sp.torque_frd_nm.copy()
        torque_norm = sp.torque_frd_nm / self._unit_wrench[:3]
        self.thrust_sp = sp.thrust_n / self.geometry.max_thrust_n
        return self._mix_normalized(torque_norm, self.thrust_sp)


_NO_ATTITUDE = np.array([1.0, 0.0, 0.0, 0.0])  # the fused call's attitude setpoint when it flies rates only


def yaw_of(e: TrueState) -> float:
    """The estimate's heading (rad, ZYX Euler yaw)."""
    return float(wire.euler_zyx_from_quat(e.q_ned_frd)[2])
