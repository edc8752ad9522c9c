"""A fixed flight of the vehicle core, without sockets, reduced to the bytes it publishes.

``python -m tests.sim.flight_trace [CONFIG ...]`` prints, per config, the SHA-256 of every message the vehicle
sent (encoded as one MAVLink 2 stream) and of its true state at every step. A refactoring that must not change
behaviour (the vehicle split into commander, inner loops, physics and telemetry) is checked by running it
before and after: the digests must be equal.

The flight: arm, take off, hold, offboard attitude setpoints (with rates and thrust), offboard position
setpoints, offboard actuator setpoints, offboard loss (the failsafe), land, disarm, and message-interval
changes, with ODOMETRY forced at every step as in lockstep.
"""

from __future__ import annotations

import hashlib
import math
import sys

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sim_bridge.config import load_sim_config
from sim_bridge.vehicle import Vehicle

_GCS = (255, 190)


def _from_gcs(msg: mav.MAVLink_message) -> mav.MAVLink_message:
    msg._header = mav.MAVLink_header(msg.id, srcSystem=_GCS[0], srcComponent=_GCS[1])
    return msg


def flight_trace(config_path: str | None, seconds: float = 40.0, fused: bool = True) -> tuple[str, str]:
    """``(sha256 of the published bytes, sha256 of the true states)`` of the fixed flight on ``config_path``;
    ``fused=False`` flies the inner loops' Python composition instead of their compiled step."""
    cfg = load_sim_config(config_path, overrides={"vehicle": {"estimator_init_s": 0.5}})
    v = Vehicle(cfg)
    v.loops.fused = fused and v.loops.fused
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    out = hashlib.sha256()
    truth = hashlib.sha256()

    def send(msgs: list[mav.MAVLink_message]) -> None:
        for m in msgs:
            out.update(m.pack(enc))

    def cmd(command: int, *params: float) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        send(v.handle(_from_gcs(mav.MAVLink_command_long_message(1, 1, command, 0, *p))))

    n_steps = round(seconds / v.dt_s)
    for k in range(n_steps):
        t = k * v.dt_s
        if k == round(0.6 / v.dt_s):
            cmd(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE_TARGET, 20_000)
            cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            cmd(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
        if 6.0 <= t < 12.0:  # attitude + rates + thrust
            roll = 0.1 * math.sin(2.0 * t)
            q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
            send(v.handle(_from_gcs(mav.MAVLink_set_attitude_target_message(
                round(t * 1e3), 1, 1, 0, q, 0.2 * math.cos(2.0 * t), 0.05, 0.1, 0.52))))
            if k == round(6.1 / v.dt_s):
                cmd(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
        if 12.0 <= t < 20.0:  # position + velocity + yaw
            send(v.handle(_from_gcs(mav.MAVLink_set_position_target_local_ned_message(
                round(t * 1e3), 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b0000_1001_1100_0000,
                2.0 * math.sin(0.5 * t), 1.0, -4.0, math.cos(0.5 * t), 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0))))
        if 20.0 <= t < 23.0:  # actuator controls near hover
            send(v.handle(_from_gcs(mav.MAVLink_set_actuator_control_target_message(
                round(t * 1e6), 0, 1, 1, [0.01, -0.01, 0.0, 0.49, 0.0, 0.0, 0.0, 0.0]))))
        if k == round(30.0 / v.dt_s):
            cmd(mav.MAV_CMD_NAV_LAND)
        if k == round(31.0 / v.dt_s):
            cmd(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ODOMETRY, 0)
        v.step()
        s = v.true_state()
        truth.update(np.concatenate((s.position_ned_m, s.velocity_ned_m_s, s.q_ned_frd, s.omega_frd_rad_s,
                                     s.specific_force_frd_m_s2, [s.thrust_n], s.torque_frd_nm)).tobytes())
        send(v.poll(force=("ODOMETRY",)))
    out.update(repr(sorted(v.counters.items())).encode())
    out.update(f"{v.mode} {v.armed} {v.landed} {v.offboard_loss_events}".encode())
    return out.hexdigest(), truth.hexdigest()


def main(argv: list[str]) -> int:
    for path in argv or ["configs/vehicles/default.yaml", "configs/vehicles/gusty.yaml"]:
        published, true_states = flight_trace(path)
        print(f"{path}: published {published} truth {true_states}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
