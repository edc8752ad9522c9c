"""The offboard setpoints the vehicle accepts, decoded from their MAVLink messages (pure functions).

Each ``decode_*`` returns the setpoint, or a one-line reason why the message is refused (the vehicle counts
it as ``rx_bad_setpoint``). What each field means and which ones PX4 uses is in ``docs/emulator.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sim_bridge import wire
from sim_bridge.control import PositionSetpoint

MAX_RATE_SETPOINT_RAD_S = 30.0
MAX_POSITION_M = 1e5
MAX_VELOCITY_M_S = 100.0
MAX_ACCEL_M_S2 = 100.0


@dataclass
class VehicleAttitudeSetpoint:
    """SET_ATTITUDE_TARGET as PX4's ``mavlink_receiver`` reads it.

    With an attitude: ``q_ned_frd`` and the yaw-rate feed-forward ``yaw_rate_rad_s`` (the body yaw rate field,
    applied about the world's z axis; NaN when ignored), roll and pitch rates unused. Without one: body rates
    ``rates_frd_rad_s`` (roll and pitch given; an ignored yaw rate is 0). ``thrust`` is normalized (0..1); an
    ignored thrust is 0, as PX4 publishes it.
    """

    q_ned_frd: np.ndarray | None
    rates_frd_rad_s: np.ndarray | None
    thrust: float
    yaw_rate_rad_s: float = math.nan


@dataclass
class ActuatorSetpoint:
    """SET_ACTUATOR_CONTROL_TARGET group 0, in SI: thrust (N) and body torque (N·m)."""

    thrust_n: float
    torque_frd_nm: np.ndarray


Setpoint = VehicleAttitudeSetpoint | PositionSetpoint | ActuatorSetpoint


def decode_attitude_target(m: mav.MAVLink_set_attitude_target_message) -> VehicleAttitudeSetpoint | str:
    """SET_ATTITUDE_TARGET → setpoint, as PX4 (type_mask bits: 1/2/4 roll/pitch/yaw rate, 32 thrust_body,
    64 thrust, 128 attitude ignored). With an attitude only the yaw rate is used; without one the roll and pitch
    rates must both be given; an ignored thrust is zero thrust."""
    mask = m.type_mask
    q = rates = None
    yaw_rate = math.nan
    if not mask & 128:
        q0, q1, q2, q3 = m.q
        n = math.nan
        if math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2) and math.isfinite(q3):
            q = np.array((q0, q1, q2, q3), float)
            n = math.sqrt(q.dot(q))  # what np.linalg.norm computes, without its overhead
        if not 0.5 < n < 1.5:
            return f"SET_ATTITUDE_TARGET: invalid quaternion {list(m.q)}"
        q = q / n
        if not mask & 4:
            yaw_rate = float(m.body_yaw_rate)
            if not (math.isfinite(yaw_rate) and abs(yaw_rate) <= MAX_RATE_SETPOINT_RAD_S):
                return "SET_ATTITUDE_TARGET: invalid body rates"
    elif not (mask & 1 or mask & 2):
        r = (float(m.body_roll_rate), float(m.body_pitch_rate), 0.0 if mask & 4 else float(m.body_yaw_rate))
        if not all(math.isfinite(v) and abs(v) <= MAX_RATE_SETPOINT_RAD_S for v in r):
            return "SET_ATTITUDE_TARGET: invalid body rates"
        rates = np.array(r)
    else:
        return "SET_ATTITUDE_TARGET: neither attitude nor roll and pitch rates"
    thrust = 0.0
    body = getattr(m, "thrust_body", None)
    if mask & 32 and body is not None:
        thrust = -float(body[2])
    elif not mask & 64:
        thrust = float(m.thrust)
    if not (math.isfinite(thrust) and -1e-6 <= thrust <= 1.0 + 1e-6):
        return f"SET_ATTITUDE_TARGET: thrust {thrust} outside 0..1"
    thrust = min(max(thrust, 0.0), 1.0)
    return VehicleAttitudeSetpoint(q, rates, thrust, yaw_rate)


def decode_position_target(m: mav.MAVLink_set_position_target_local_ned_message,
                           keep_yaw_rad: float) -> PositionSetpoint | str:
    """SET_POSITION_TARGET_LOCAL_NED → setpoint; an ignored yaw keeps ``keep_yaw_rad``."""
    if m.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
        return (f"SET_POSITION_TARGET_LOCAL_NED: frame {m.coordinate_frame} not supported"
                " (use MAV_FRAME_LOCAL_NED)")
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
        return "SET_POSITION_TARGET_LOCAL_NED: NaN or out-of-range value"
    if mask & 0x200:
        return "SET_POSITION_TARGET_LOCAL_NED: force setpoints unsupported"
    if np.all(np.isnan(pos)) and np.all(np.isnan(vel)) and np.all(np.isnan(acc)):
        return "SET_POSITION_TARGET_LOCAL_NED: nothing to control"
    yaw = keep_yaw_rad if mask & 0x400 else float(m.yaw)
    yaw_rate = 0.0 if mask & 0x800 else float(m.yaw_rate)
    if not (math.isfinite(yaw) and math.isfinite(yaw_rate) and abs(yaw_rate) < MAX_RATE_SETPOINT_RAD_S):
        return "SET_POSITION_TARGET_LOCAL_NED: invalid yaw or yaw rate"
    return PositionSetpoint(pos, vel, acc, float(wire.wrap_pi(yaw)), yaw_rate)


def decode_actuator_target(m: mav.MAVLink_set_actuator_control_target_message, max_thrust_n: float,
                           thrust_scale_n: float, torque_scale_nm: np.ndarray) -> ActuatorSetpoint | str:
    """SET_ACTUATOR_CONTROL_TARGET group 0 → thrust ``controls[3] * thrust_scale_n`` (at most ``max_thrust_n``)
    and torque ``controls[0:3] * torque_scale_nm``."""
    if m.group_mlx != 0:
        return f"SET_ACTUATOR_CONTROL_TARGET: group {m.group_mlx} unsupported"
    c = np.array(m.controls[:4], float)
    if not np.all(np.isfinite(c)) or np.any(np.abs(c[:3]) > 1.0 + 1e-6) or not -1e-6 <= c[3] <= 1.0 + 1e-6:
        return "SET_ACTUATOR_CONTROL_TARGET: controls NaN or outside range"
    sp = ActuatorSetpoint(float(np.clip(c[3], 0.0, 1.0)) * thrust_scale_n, np.clip(c[:3], -1.0, 1.0) * torque_scale_nm)
    sp.thrust_n = min(sp.thrust_n, max_thrust_n)
    return sp
