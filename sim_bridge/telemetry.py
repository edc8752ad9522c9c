"""Builders of the messages the vehicle publishes; pure functions of the vehicle's published state.

Local frame: NED with origin at the configured home (``Home``) on the ground. Geodetic positions use a local
flat-earth (equirectangular) approximation around that origin, good to centimetres over kilometres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sim_bridge import wire
from sim_bridge.config import Battery, Home
from sim_bridge.plants import TrueState

EARTH_RADIUS_M = 6_378_137.0
MAG_FIELD_NED_GAUSS = np.array([0.21, 0.01, 0.43])  # roughly central Europe
FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255  # 1.14.0, FIRMWARE_VERSION_TYPE_OFFICIAL

SENSORS_PRESENT = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_BATTERY
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)
POSITION_BITS = mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL


def geodetic_from_ned(home: Home, position_ned_m: np.ndarray) -> tuple[float, float, float]:
    """Local NED (m, origin at ``home`` on the ground) → (latitude deg, longitude deg, altitude AMSL m)."""
    lat0 = math.radians(home.latitude_deg)
    lat = home.latitude_deg + math.degrees(position_ned_m[0] / EARTH_RADIUS_M)
    lon = home.longitude_deg + math.degrees(position_ned_m[1] / (EARTH_RADIUS_M * math.cos(lat0)))
    return lat, lon, home.altitude_m - float(position_ned_m[2])


def ned_from_geodetic(home: Home, latitude_deg: float, longitude_deg: float, altitude_amsl_m: float) -> np.ndarray:
    """(latitude deg, longitude deg, altitude AMSL m) → local NED (m, origin at ``home`` on the ground): the inverse
    of :func:`geodetic_from_ned`."""
    lat0 = math.radians(home.latitude_deg)
    north = math.radians(latitude_deg - home.latitude_deg) * EARTH_RADIUS_M
    east = math.radians(longitude_deg - home.longitude_deg) * EARTH_RADIUS_M * math.cos(lat0)
    return np.array([north, east, home.altitude_m - altitude_amsl_m])


@dataclass
class Published:
    """What one telemetry message may need (time in s since boot, the estimate, and status)."""

    time_s: float
    est: TrueState
    home: Home
    home_ned_m: np.ndarray | None  # None until set
    position_valid: bool
    armed: bool


def _ms(t: float) -> int:
    return round(float(t * 1e3)) & 0xFFFFFFFF


def _us(t: float) -> int:
    return round(float(t * 1e6))


def heartbeat(custom_mode: int, base_mode: int, armed: bool) -> mav.MAVLink_heartbeat_message:
    status = mav.MAV_STATE_ACTIVE if armed else mav.MAV_STATE_STANDBY
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base_mode, custom_mode,
                                         status, 3)


def attitude(p: Published) -> mav.MAVLink_attitude_message:
    roll, pitch, yaw = wire.euler_zyx_from_quat(p.est.q_ned_frd)
    w = p.est.omega_frd_rad_s
    return mav.MAVLink_attitude_message(_ms(p.time_s), roll, pitch, yaw, w[0], w[1], w[2])


def attitude_quaternion(p: Published) -> mav.MAVLink_attitude_quaternion_message:
    q, w = p.est.q_ned_frd, p.est.omega_frd_rad_s
    return mav.MAVLink_attitude_quaternion_message(_ms(p.time_s), q[0], q[1], q[2], q[3], w[0], w[1], w[2],
                                                   [0.0, 0.0, 0.0, 0.0])


def local_position_ned(p: Published) -> mav.MAVLink_local_position_ned_message:
    x, v = p.est.position_ned_m, p.est.velocity_ned_m_s
    return mav.MAVLink_local_position_ned_message(_ms(p.time_s), x[0], x[1], x[2], v[0], v[1], v[2])


# Covariances unknown: NaN first (MAVLink's convention), the rest 0. Immutable, so every message can share it.
_UNKNOWN_COVARIANCE = (math.nan,) + (0.0,) * 20


def odometry(p: Published) -> mav.MAVLink_odometry_message:
    """ODOMETRY as PX4 ≥ 1.14 sends its NED estimate: pose in LOCAL_NED, velocity in LOCAL_NED (NED axes)."""
    e = p.est
    # Python floats (tolist) pack faster than numpy scalars; the same values on the wire.
    x, v, w = e.position_ned_m.tolist(), e.velocity_ned_m_s.tolist(), e.omega_frd_rad_s.tolist()
    return mav.MAVLink_odometry_message(
        _us(p.time_s), mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_NED, x[0], x[1], x[2], e.q_ned_frd.tolist(),
        v[0], v[1], v[2], w[0], w[1], w[2], _UNKNOWN_COVARIANCE, _UNKNOWN_COVARIANCE, 0,
        mav.MAV_ESTIMATOR_TYPE_NAIVE)


def highres_imu(p: Published) -> mav.MAVLink_highres_imu_message:
    a, w = p.est.specific_force_frd_m_s2, p.est.omega_frd_rad_s
    m = wire.rotation_from_quat(p.est.q_ned_frd).T @ MAG_FIELD_NED_GAUSS
    alt = p.home.altitude_m - float(p.est.position_ned_m[2])
    pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
    return mav.MAVLink_highres_imu_message(_us(p.time_s), a[0], a[1], a[2], w[0], w[1], w[2], m[0], m[1], m[2],
                                           pressure_hpa, 0.0, alt, 25.0, 0x1FFF)


def global_position_int(p: Published) -> mav.MAVLink_global_position_int_message:
    x, v = p.est.position_ned_m, p.est.velocity_ned_m_s
    lat, lon, alt = geodetic_from_ned(p.home, x)
    home_d = float(p.home_ned_m[2]) if p.home_ned_m is not None else 0.0
    yaw = float(wire.euler_zyx_from_quat(p.est.q_ned_frd)[2])
    hdg = round(float(math.degrees(yaw) * 100.0)) % 36000
    return mav.MAVLink_global_position_int_message(
        _ms(p.time_s), round(float(lat * 1e7)), round(float(lon * 1e7)), round(float(alt * 1e3)),
        round(float((home_d - x[2]) * 1e3)), _cm(v[0]), _cm(v[1]), _cm(v[2]), hdg)


def _cm(v: float) -> int:
    return int(max(-32767, min(32767, round(v * 100.0))))


def gps_raw_int(p: Published) -> mav.MAVLink_gps_raw_int_message:
    x, v = p.est.position_ned_m, p.est.velocity_ned_m_s
    lat, lon, alt = geodetic_from_ned(p.home, x)
    fix = mav.GPS_FIX_TYPE_3D_FIX if p.position_valid else mav.GPS_FIX_TYPE_NO_FIX
    speed = math.hypot(v[0], v[1])
    cog = round(float(math.degrees(math.atan2(v[1], v[0])) * 100.0)) % 36000 if speed > 0.1 else 65535
    return mav.MAVLink_gps_raw_int_message(_us(p.time_s), fix, round(float(lat * 1e7)), round(float(lon * 1e7)),
                                           round(float(alt * 1e3)), 80, 120, round(float(speed * 100.0)), cog, 12)


def home_position(p: Published) -> mav.MAVLink_home_position_message:
    h = p.home_ned_m if p.home_ned_m is not None else np.zeros(3)
    lat, lon, alt = geodetic_from_ned(p.home, h)
    return mav.MAVLink_home_position_message(round(float(lat * 1e7)), round(float(lon * 1e7)), round(float(alt * 1e3)),
                                             h[0], h[1], h[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                             _us(p.time_s))


def sys_status(p: Published, battery_v: float, current_a: float, remaining_pct: int,
               drop_rate_pct: float) -> mav.MAVLink_sys_status_message:
    """SYS_STATUS: the sensors and controllers present, enabled and healthy. No geofence: its bit is clear in
    present and enabled and set in health (no error; MAVProxy reports a clear health bit as a fence breach)."""
    health = SENSORS_PRESENT | mav.MAV_SYS_STATUS_GEOFENCE
    if not p.position_valid:
        health &= ~(POSITION_BITS | mav.MAV_SYS_STATUS_PREARM_CHECK)
    return mav.MAVLink_sys_status_message(SENSORS_PRESENT, SENSORS_PRESENT, health, 250, int(battery_v * 1e3),
                                          int(current_a * 100.0), remaining_pct,
                                          int(min(drop_rate_pct, 100.0) * 100.0), 0, 0, 0, 0, 0)


def battery_status(cfg: Battery, voltage_v: float, current_a: float, consumed_mah: float,
                   remaining_pct: int) -> mav.MAVLink_battery_status_message:
    cells = [65535] * 10
    for i in range(min(cfg.cells, 10)):
        cells[i] = int(voltage_v / cfg.cells * 1e3)
    return mav.MAVLink_battery_status_message(0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767,
                                              cells, int(current_a * 100.0), int(consumed_mah), -1,
                                              remaining_pct)


def extended_sys_state(landed_state: int) -> mav.MAVLink_extended_sys_state_message:
    return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, landed_state)


def attitude_target(time_s: float, q_sp: np.ndarray, rate_sp: np.ndarray,
                    thrust: float) -> mav.MAVLink_attitude_target_message:
    return mav.MAVLink_attitude_target_message(_ms(time_s), 0, list(q_sp), rate_sp[0], rate_sp[1], rate_sp[2],
                                               thrust)


def autopilot_version(system_id: int) -> mav.MAVLink_autopilot_version_message:
    caps = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
    return mav.MAVLink_autopilot_version_message(caps, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                 0, 0, 0x5349_4D00_0000_0000 | system_id)


# MAVLink FTP (https://mavlink.io/en/services/ftp.html): the payload's header and the codes the emulator answers with
FTP_OPEN_FILE_RO = 4
FTP_NAK = 129
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_ERR_FILE_NOT_FOUND = 10


def ftp_nak(request_payload: list[int] | bytes, target_system: int,
            target_component: int) -> mav.MAVLink_file_transfer_protocol_message:
    """The NAK answering a MAVLink FTP request (the emulator has no files): sequence number + 1, the request's
    session, opcode Nak, req_opcode the request's, one data byte: ERR_FileNotFound for OpenFileRO (so a client
    that opens a file, MAVProxy's parameter download, gives up at once), ERR_UnknownCommand otherwise."""
    req = bytes(request_payload[:12]).ljust(12, b"\0")
    seq = (req[0] | req[1] << 8) + 1
    opcode = req[3]
    error = FTP_ERR_FILE_NOT_FOUND if opcode == FTP_OPEN_FILE_RO else FTP_ERR_UNKNOWN_COMMAND
    payload = [seq & 0xFF, (seq >> 8) & 0xFF, req[2], FTP_NAK, 1, opcode, 0, 0, 0, 0, 0, 0, error]
    return mav.MAVLink_file_transfer_protocol_message(0, target_system, target_component,
                                                      payload + [0] * (251 - len(payload)))
