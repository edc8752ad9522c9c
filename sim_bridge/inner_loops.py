"""The vehicle's inner loops as one unit: which setpoint each mode flies, position → attitude → rate → output.

:class:`InnerLoops` turns the commander's mode, the offboard setpoint and the state estimate into the thrust
(N) and body torque (N·m) for one step, with the loops of :mod:`sim_bridge.control` and the gains from the
vehicle's parameters (rebuilt when a parameter changes). It asks for a mode change only where PX4's flight
tasks do (the takeoff has reached its altitude) through ``request_mode``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from offboard import frames
from sim_bridge.control import (
    AttitudeGains,
    PositionController,
    PositionGains,
    PositionSetpoint,
    RateController,
    attitude_rate_setpoint,
)
from sim_bridge.params import ParamStore
from sim_bridge.plants import NominalModel, TrueState, VehicleLimits
from sim_bridge.px4 import Mode
from sim_bridge.setpoints import ActuatorSetpoint, AttitudeSetpoint, Setpoint


class InnerLoops:
    """Position, attitude and rate loops of one vehicle, and the hold / takeoff / land setpoints of its modes.

    Parameters
    ----------
    params
        The vehicle's parameters (MPC_*, MC_*, SIM_*), read when their version changes.
    nominal, limits
        What the controllers are told about the vehicle, and its actuator limits.
    request_mode
        Called to leave AUTO_TAKEOFF for AUTO_LOITER when the takeoff altitude is reached.
    """

    def __init__(self, params: ParamStore, nominal: NominalModel, limits: VehicleLimits,
                 request_mode: Callable[[], None]) -> None:
        self.params = params
        self._request_takeoff_done = request_mode
        self._gains_version = -1
        self._att_gains: AttitudeGains | None = None
        self._pos_gains: PositionGains | None = None
        self._rate_gains = (0.0, 0.0, 0.0, 0.0)
        self.rate_ctrl = RateController(nominal.inertia_kg_m2, limits.max_torque_nm, 0.0, 0.0, 0.0)
        self.pos_ctrl = PositionController(self._position_gains(), nominal.gravity_m_s2)
        self.hold_sp: PositionSetpoint | None = None
        self.takeoff_alt_d_m = 0.0
        self.q_sp = np.array([1.0, 0.0, 0.0, 0.0])
        self.rate_sp = np.zeros(3)
        self.thrust_sp = 0.0

    def reset(self) -> None:
        """Forget integrators, filters and the hold point (arming, a new kind of setpoint)."""
        self.rate_ctrl.reset()
        self.pos_ctrl.reset()
        self.hold_sp = None

    # ------------------------------------------------------------------------------------------ gains

    def _refresh_gains(self) -> None:
        p = self.params
        self._gains_version = p.version
        self._att_gains = AttitudeGains(np.array([p["MC_ROLL_P"], p["MC_PITCH_P"], p["MC_YAW_P"]]),
                                        np.radians([p["MC_ROLLRATE_MAX"], p["MC_PITCHRATE_MAX"],
                                                    p["MC_YAWRATE_MAX"]]))
        self._pos_gains = PositionGains(
            p["MPC_XY_P"], p["MPC_Z_P"], p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_P_ACC"],
            p["MPC_Z_VEL_I_ACC"], p["MPC_XY_VEL_MAX"], p["MPC_Z_VEL_MAX_UP"], p["MPC_Z_VEL_MAX_DN"],
            math.radians(p["MPC_TILTMAX_AIR"]), p["MPC_THR_MIN"], p["MPC_THR_MAX"], p["MPC_THR_HOVER"])
        self._rate_gains = (p["SIM_RATE_P"], p["SIM_RATE_I"], p["SIM_RATE_D"], p["SIM_THR_MAX_N"])

    def _position_gains(self) -> PositionGains:
        """The position controller's gains (a fresh copy: callers may adjust it)."""
        if self._gains_version != self.params.version:
            self._refresh_gains()
        assert self._pos_gains is not None
        return dataclasses.replace(self._pos_gains)

    def attitude_gains(self) -> AttitudeGains:
        """The attitude loop's gains (shared, not to be modified)."""
        if self._gains_version != self.params.version:
            self._refresh_gains()
        assert self._att_gains is not None
        return self._att_gains

    # ------------------------------------------------------------------------------------------ modes

    def on_enter(self, mode: Mode, estimate: TrueState, home_ned_m: np.ndarray | None) -> None:
        """A new mode: a new hold point; a takeoff climbs MIS_TAKEOFF_ALT above home (never down)."""
        self.hold_sp = None
        if mode is Mode.AUTO_TAKEOFF:
            ground_d = home_ned_m[2] if home_ned_m is not None else estimate.position_ned_m[2]
            self.takeoff_alt_d_m = min(ground_d - self.params["MIS_TAKEOFF_ALT"], estimate.position_ned_m[2])
        self.pos_ctrl.reset()

    def on_new_setpoint_kind(self) -> None:
        self.rate_ctrl.reset()
        self.pos_ctrl.reset()

    def _hold_setpoint(self, e: TrueState) -> PositionSetpoint:
        if self.hold_sp is None:
            brake = e.position_ned_m + 0.5 * e.velocity_ned_m_s  # stop near where it is, as PX4 brakes
            self.hold_sp = PositionSetpoint(brake, np.zeros(3), np.full(3, math.nan), yaw_of(e))
        return self.hold_sp

    # ------------------------------------------------------------------------------------------ step

    def update(self, mode: Mode, armed: bool, landed: bool, sp: Setpoint | None, e: TrueState,
               dt: float) -> tuple[float, np.ndarray]:
        """Thrust (N) and body torque (N·m) for this step."""
        if not armed:
            self.rate_ctrl.reset()
            self.pos_ctrl.reset()
            self.thrust_sp = 0.0
            return 0.0, np.zeros(3)
        if mode is Mode.OFFBOARD and isinstance(sp, ActuatorSetpoint):
            return sp.thrust_n, sp.torque_frd_nm.copy()
        if mode is Mode.OFFBOARD and isinstance(sp, AttitudeSetpoint):
            thrust = sp.thrust if sp.thrust is not None else self.thrust_sp
            if sp.q_ned_frd is not None:
                self.q_sp = sp.q_ned_frd
                rate_sp = attitude_rate_setpoint(e.q_ned_frd, sp.q_ned_frd, self.attitude_gains(), sp.rates_frd_rad_s)
            else:
                rate_sp = np.clip(sp.rates_frd_rad_s, -self.attitude_gains().max_rate_rad_s,
                                  self.attitude_gains().max_rate_rad_s)
            return self._rates(rate_sp, thrust, e, dt)
        if mode is Mode.OFFBOARD and isinstance(sp, PositionSetpoint):
            pos_sp = sp
        elif mode in (Mode.AUTO_LOITER, Mode.POSCTL, Mode.OFFBOARD):
            if landed:
                return self._idle()
            pos_sp = self._hold_setpoint(e)
        elif mode is Mode.AUTO_LAND:
            if landed:
                return self._idle()
            h = self._hold_setpoint(e)
            v_land = self.params["MPC_LAND_SPEED"]
            pos_sp = PositionSetpoint(np.array([h.position_ned_m[0], h.position_ned_m[1], math.nan]),
                                      np.array([0.0, 0.0, v_land]), np.full(3, math.nan), h.yaw_rad)
        else:  # AUTO_TAKEOFF
            h = self._hold_setpoint(e)
            target = np.array([h.position_ned_m[0], h.position_ned_m[1], self.takeoff_alt_d_m])
            if abs(e.position_ned_m[2] - self.takeoff_alt_d_m) < 0.15:
                self._request_takeoff_done()
                self.hold_sp = PositionSetpoint(target, np.zeros(3), np.full(3, math.nan), h.yaw_rad)
            pos_sp = PositionSetpoint(target, np.zeros(3), np.full(3, math.nan), h.yaw_rad)
        gains = self._position_gains()
        if mode is Mode.AUTO_TAKEOFF:
            gains.z_vel_max_up = min(gains.z_vel_max_up, self.params["MPC_TKO_SPEED"])
        self.pos_ctrl.gains = gains
        q_sp, thrust = self.pos_ctrl.update(pos_sp, e.position_ned_m, e.velocity_ned_m_s, dt)
        self.q_sp = q_sp
        ff = np.array([0.0, 0.0, pos_sp.yaw_rate_rad_s])
        rate_sp = attitude_rate_setpoint(e.q_ned_frd, q_sp, self.attitude_gains(), ff)
        return self._rates(rate_sp, thrust, e, dt)

    def _idle(self) -> tuple[float, np.ndarray]:
        self.rate_ctrl.reset()
        self.pos_ctrl.reset()
        self.thrust_sp = 0.0
        self.hold_sp = None
        return 0.0, np.zeros(3)

    def _rates(self, rate_sp: np.ndarray, thrust: float, e: TrueState, dt: float) -> tuple[float, np.ndarray]:
        self.rate_sp = rate_sp
        self.thrust_sp = float(thrust)
        if self._gains_version != self.params.version:
            self._refresh_gains()
        rc = self.rate_ctrl
        rc.p, rc.i, rc.d, thr_max_n = self._rate_gains
        torque = rc.update(rate_sp, e.omega_frd_rad_s, dt)
        return self.thrust_sp * thr_max_n, torque


def yaw_of(e: TrueState) -> float:
    """The estimate's heading (rad, ZYX Euler yaw)."""
    return float(frames.euler_zyx_from_quat(e.q_ned_frd)[2])
