"""PX4's parameters: the specification (name, type, default, range, meaning) of those this project reads or sets,
a store with PX4's rules for setting them, and their MAVLink encoding (INT32 values sent bytewise, as PX4 does)."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass
class ParamSpec:
    """One parameter: PX4 name (<= 16 chars), type, value, allowed range, one-line meaning with unit."""

    name: str
    is_int: bool
    value: float
    min_value: float
    max_value: float
    description: str

    @property
    def mav_type(self) -> int:
        return MAV_PARAM_TYPE_INT32 if self.is_int else MAV_PARAM_TYPE_REAL32


def px4_specs() -> list[ParamSpec]:
    """PX4's defaults (multicopter) for the parameters the emulator flies by and the baselines set."""
    i, f = True, False
    return [
        ParamSpec("COM_OF_LOSS_T", f, 1.0, 0.0, 60.0, "offboard loss timeout (s)"),
        ParamSpec("COM_OBL_RC_ACT", i, 0, 0, 7, "offboard loss action: 0 Position 1 Altitude 2 Manual "
                  "3 Return 4 Land 5 Hold 6 Terminate 7 Disarm"),
        ParamSpec("COM_DISARM_LAND", f, 2.0, -1.0, 20.0, "auto-disarm after landing (s), <0 off"),
        ParamSpec("COM_DISARM_PRFLT", f, 10.0, -1.0, 20.0, "auto-disarm if no takeoff (s), <0 off"),
        ParamSpec("MPC_THR_HOVER", f, 0.5, 0.1, 0.8, "hover thrust (normalized)"),
        ParamSpec("MPC_THR_MIN", f, 0.12, 0.05, 0.5, "minimum collective thrust in flight (normalized)"),
        ParamSpec("MPC_THR_MAX", f, 1.0, 0.0, 1.0, "maximum collective thrust (normalized)"),
        ParamSpec("MPC_TILTMAX_AIR", f, 45.0, 20.0, 89.0, "maximum tilt in position control (deg)"),
        ParamSpec("MPC_XY_P", f, 0.95, 0.0, 2.0, "horizontal position gain (1/s)"),
        ParamSpec("MPC_Z_P", f, 1.0, 0.0, 2.0, "vertical position gain (1/s)"),
        ParamSpec("MPC_XY_VEL_P_ACC", f, 1.8, 1.2, 5.0, "horizontal velocity gain (m/s² per m/s)"),
        ParamSpec("MPC_XY_VEL_I_ACC", f, 0.4, 0.0, 60.0, "horizontal velocity integral gain (1/s²)"),
        ParamSpec("MPC_Z_VEL_P_ACC", f, 4.0, 2.0, 15.0, "vertical velocity gain (m/s² per m/s)"),
        ParamSpec("MPC_Z_VEL_I_ACC", f, 2.0, 0.2, 3.0, "vertical velocity integral gain (1/s²)"),
        ParamSpec("MPC_XY_VEL_MAX", f, 12.0, 0.0, 20.0, "maximum horizontal velocity (m/s)"),
        ParamSpec("MPC_Z_VEL_MAX_UP", f, 3.0, 0.5, 8.0, "maximum ascent velocity (m/s)"),
        ParamSpec("MPC_Z_VEL_MAX_DN", f, 1.5, 0.5, 4.0, "maximum descent velocity (m/s)"),
        ParamSpec("MPC_LAND_SPEED", f, 0.7, 0.6, 2.0, "landing descent speed (m/s)"),
        ParamSpec("MPC_TKO_SPEED", f, 1.5, 1.0, 5.0, "takeoff climb speed (m/s)"),
        ParamSpec("MIS_TAKEOFF_ALT", f, 2.5, 0.0, 100.0, "takeoff altitude above the current one (m)"),
        ParamSpec("COM_SPOOLUP_TIME", f, 1.0, 0.0, 30.0, "motor spool-up time after arming (s)"),
        ParamSpec("MPC_TKO_RAMP_T", f, 3.0, 0.0, 10.0, "takeoff ramp time (s): the upward speed limit's ramp"),
        ParamSpec("MPC_TILTMAX_LND", f, 12.0, 0.0, 180.0, "maximum tilt during takeoff and landing (deg)"),
        ParamSpec("MPC_MANTHR_MIN", f, 0.08, 0.0, 1.0, "minimum manual thrust (normalized)"),
        ParamSpec("MPC_XY_CRUISE", f, 5.0, 3.0, 20.0, "horizontal cruise speed in auto modes (m/s)"),
        ParamSpec("MPC_Z_V_AUTO_UP", f, 3.0, 0.5, 8.0, "ascent speed in auto modes (m/s)"),
        ParamSpec("MPC_Z_V_AUTO_DN", f, 1.5, 0.5, 4.0, "descent speed in auto modes (m/s)"),
        ParamSpec("MPC_ACC_HOR", f, 3.0, 2.0, 15.0, "horizontal acceleration of auto moves (m/s²)"),
        ParamSpec("MPC_ACC_UP_MAX", f, 4.0, 2.0, 15.0, "upward acceleration of auto moves (m/s²)"),
        ParamSpec("MPC_ACC_DOWN_MAX", f, 3.0, 2.0, 15.0, "downward acceleration of auto moves (m/s²)"),
        ParamSpec("MPC_XY_ERR_MAX", f, 2.0, 0.1, 10.0, "an auto move slows its setpoint down while the vehicle lags "
                  "behind it, to a stop at this lag (m)"),
        ParamSpec("MPC_YAWRAUTO_MAX", f, 45.0, 0.0, 360.0, "maximum yaw rate in auto modes (deg/s)"),
        ParamSpec("MPC_LAND_ALT1", f, 10.0, 0.0, 122.0, "above this height Land descends at MPC_Z_VEL_MAX_DN (m)"),
        ParamSpec("MPC_LAND_ALT2", f, 5.0, 0.0, 122.0, "below this height Land descends at MPC_LAND_SPEED (m)"),
        ParamSpec("LNDMC_TRIG_TIME", f, 1.0, 0.1, 10.0, "land detector trigger time (s), a third per stage"),
        ParamSpec("LNDMC_Z_VEL_MAX", f, 0.25, 0.1, 10.0, "land detector's vertical speed limit (m/s)"),
        ParamSpec("LNDMC_XY_VEL_MAX", f, 1.5, 0.0, 10.0, "land detector's horizontal speed limit (m/s)"),
        ParamSpec("LNDMC_ROT_MAX", f, 20.0, 0.1, 200.0, "land detector's roll and pitch rate limit (deg/s)"),
        ParamSpec("FD_FAIL_R", i, 60, 0, 180, "failure detector: roll beyond this is a failure (deg, 0 off)"),
        ParamSpec("FD_FAIL_P", i, 60, 0, 180, "failure detector: pitch beyond this is a failure (deg, 0 off)"),
        ParamSpec("FD_FAIL_R_TTRI", f, 0.3, 0.02, 5.0, "failure detector: roll failure trigger time (s)"),
        ParamSpec("FD_FAIL_P_TTRI", f, 0.3, 0.02, 5.0, "failure detector: pitch failure trigger time (s)"),
        ParamSpec("COM_LKDOWN_TKO", f, 3.0, -1.0, 5.0, "after arming, an attitude failure within this (plus the "
                  "spool-up) disarms (s)"),
        ParamSpec("NAV_MC_ALT_RAD", f, 0.8, 0.05, 200.0, "altitude acceptance radius of auto moves (m)"),
        # NAV_ACC_RAD, RTL_RETURN_ALT, RTL_DESCEND_ALT: PX4's multicopter defaults (rc.mc_defaults: 2, 30, 10 m;
        # without it, the parameters' own defaults are 10, 60 and 30 m)
        ParamSpec("NAV_ACC_RAD", f, 2.0, 0.05, 200.0, "horizontal acceptance radius of auto moves (m)"),
        ParamSpec("RTL_RETURN_ALT", f, 30.0, 0.0, 150.0, "Return: altitude above home to fly back at (m)"),
        ParamSpec("RTL_DESCEND_ALT", f, 10.0, 2.0, 100.0, "Return: altitude above home to descend to (m)"),
        ParamSpec("RTL_LAND_DELAY", f, 0.0, -1.0, 300.0, "Return: hover before landing (s), -1 loiter"),
        ParamSpec("RTL_MIN_DIST", f, 10.0, 0.5, 100.0, "Return: within this of home the cone applies (m)"),
        ParamSpec("RTL_CONE_ANG", i, 45, 0, 90, "Return: half angle of the cone above home (deg)"),
        ParamSpec("MC_ROLL_P", f, 6.5, 0.0, 12.0, "roll attitude gain (1/s)"),
        ParamSpec("MC_PITCH_P", f, 6.5, 0.0, 12.0, "pitch attitude gain (1/s)"),
        ParamSpec("MC_YAW_P", f, 2.8, 0.0, 5.0, "yaw attitude gain (1/s)"),
        ParamSpec("MC_ROLLRATE_MAX", f, 220.0, 0.0, 1800.0, "maximum roll rate (deg/s)"),
        ParamSpec("MC_PITCHRATE_MAX", f, 220.0, 0.0, 1800.0, "maximum pitch rate (deg/s)"),
        ParamSpec("MC_YAWRATE_MAX", f, 200.0, 0.0, 1800.0, "maximum yaw rate (deg/s)"),
        ParamSpec("MC_YAW_WEIGHT", f, 0.4, 0.0, 1.0, "yaw weight against tilt in the attitude controller"),
        ParamSpec("MC_ROLLRATE_P", f, 0.15, 0.0, 20.0, "roll rate P (normalized torque per rad/s)"),
        ParamSpec("MC_ROLLRATE_I", f, 0.2, 0.0, 20.0, "roll rate I (normalized torque per rad)"),
        ParamSpec("MC_ROLLRATE_D", f, 0.003, 0.0, 1.0, "roll rate D (normalized torque per rad/s²)"),
        ParamSpec("MC_ROLLRATE_FF", f, 0.0, 0.0, 20.0, "roll rate feed-forward (normalized torque per rad/s)"),
        ParamSpec("MC_ROLLRATE_K", f, 1.0, 0.01, 5.0, "roll rate controller gain (scales P, I, D)"),
        ParamSpec("MC_PITCHRATE_P", f, 0.15, 0.0, 20.0, "pitch rate P (normalized torque per rad/s)"),
        ParamSpec("MC_PITCHRATE_I", f, 0.2, 0.0, 20.0, "pitch rate I (normalized torque per rad)"),
        ParamSpec("MC_PITCHRATE_D", f, 0.003, 0.0, 1.0, "pitch rate D (normalized torque per rad/s²)"),
        ParamSpec("MC_PITCHRATE_FF", f, 0.0, 0.0, 20.0, "pitch rate feed-forward (normalized torque per rad/s)"),
        ParamSpec("MC_PITCHRATE_K", f, 1.0, 0.01, 5.0, "pitch rate controller gain (scales P, I, D)"),
        ParamSpec("MC_YAWRATE_P", f, 0.2, 0.0, 20.0, "yaw rate P (normalized torque per rad/s)"),
        ParamSpec("MC_YAWRATE_I", f, 0.1, 0.0, 20.0, "yaw rate I (normalized torque per rad)"),
        ParamSpec("MC_YAWRATE_D", f, 0.0, 0.0, 1.0, "yaw rate D (normalized torque per rad/s²)"),
        ParamSpec("MC_YAWRATE_FF", f, 0.0, 0.0, 20.0, "yaw rate feed-forward (normalized torque per rad/s)"),
        ParamSpec("MC_YAWRATE_K", f, 1.0, 0.01, 5.0, "yaw rate controller gain (scales P, I, D)"),
        ParamSpec("MC_RR_INT_LIM", f, 0.3, 0.0, 3.0, "roll rate integrator limit (normalized torque)"),
        ParamSpec("MC_PR_INT_LIM", f, 0.3, 0.0, 3.0, "pitch rate integrator limit (normalized torque)"),
        ParamSpec("MC_YR_INT_LIM", f, 0.3, 0.0, 3.0, "yaw rate integrator limit (normalized torque)"),
        ParamSpec("THR_MDL_FAC", f, 0.0, 0.0, 1.0, "motor thrust curve factor the outputs compensate"),
        ParamSpec("MPC_USE_HTE", i, 1, 0, 1, "use the hover thrust estimate in position control"),
        ParamSpec("HTE_HT_NOISE", f, 0.0036, 0.0001, 1.0, "hover thrust process noise (normalized/s)"),
        ParamSpec("HTE_ACC_GATE", f, 3.0, 1.0, 10.0, "hover thrust estimator innovation gate (SD)"),
        ParamSpec("HTE_HT_ERR_INIT", f, 0.1, 0.0, 1.0, "hover thrust estimator initial SD (normalized)"),
        ParamSpec("MAV_SYS_ID", i, 1, 1, 250, "MAVLink system id (read at start)"),
        ParamSpec("MAV_COMP_ID", i, 1, 1, 250, "MAVLink component id (read at start)"),
    ]


class ParamStore:
    """Name → :class:`ParamSpec`, in a fixed order (the PARAM_VALUE index)."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        self._specs = {s.name: s for s in specs}
        self.version = 0  # incremented by every successful set (lets users cache values derived from them)
        self._order = [s.name for s in specs]

    def __contains__(self, name: str) -> bool:
        return name in self._specs

    def __len__(self) -> int:
        return len(self._order)

    def __getitem__(self, name: str) -> float:
        return self._specs[name].value

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def names(self) -> list[str]:
        return list(self._order)

    def index(self, name: str) -> int:
        return self._order.index(name)

    def by_index(self, i: int) -> ParamSpec | None:
        return self._specs[self._order[i]] if 0 <= i < len(self._order) else None

    def set(self, name: str, value: float) -> str | None:
        """Set a value; returns None on success or a one-line reason (unknown, NaN, out of range)."""
        if name not in self._specs:
            return f"unknown parameter {name}"
        s = self._specs[name]
        if not math.isfinite(value):
            return f"{name}: value must be finite"
        if s.is_int and value != int(value):
            return f"{name}: integer parameter, got {value:g}"
        if not s.min_value <= value <= s.max_value:
            return f"{name}: {value:g} outside [{s.min_value:g}, {s.max_value:g}]"
        s.value = float(int(value)) if s.is_int else float(value)
        self.version += 1
        return None


def encode_value(spec: ParamSpec) -> float:
    """PARAM_VALUE.param_value: REAL32 as is; INT32 bytewise (its int32 bits read as a float32), like PX4."""
    if spec.is_int:
        return struct.unpack("<f", struct.pack("<i", int(spec.value)))[0]
    return float(spec.value)


def decode_value(spec: ParamSpec, wire_value: float, wire_type: int) -> float:
    """PARAM_SET.param_value → number. INT32 is bytewise; a REAL32-typed set of an int is taken as a number."""
    if spec.is_int and wire_type == MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
    return float(wire_value)
