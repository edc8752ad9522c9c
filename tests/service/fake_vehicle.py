"""A scripted PX4-like peer for the service's behaviour tests (not an emulator: it does not fly).

It heartbeats as PX4, answers commands like PX4's commander (OFFBOARD refused unless setpoints arrived in the last
0.5 s, or while ``refuse_offboard`` > 0), and publishes ODOMETRY of a vehicle standing still at ``position_ned``,
2 m up by default (in the air: the service engages it there; a vehicle standing on the ground would wait for a
lift-off this peer never makes) — which a test can change, make NaN, or stop.
"""

from __future__ import annotations

import asyncio
import math
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard.link import Link, open_link
from offboard.service.autopilot import PX4

OFFBOARD = PX4.offboard.custom_mode
HOLD = PX4.hold.custom_mode
LAND = PX4.land.custom_mode
POSCTL = 3 << 16


class FakePx4:
    def __init__(self, system_id: int = 1, rate_hz: float = 100.0) -> None:
        self.system_id = system_id
        self.rate_hz = rate_hz
        self.link: Link | None = None
        self.mode = POSCTL
        self.armed = False
        self.refuse_offboard = 0
        self.refusal_text = ""  # a STATUSTEXT sent with each OFFBOARD refusal (as PX4's commander says why)
        self.drop_mode_acks = False     # switch modes but never acknowledge DO_SET_MODE (ACKs lost)
        self.ignore_modes: set[int] = set()  # DO_SET_MODE to these: neither switched nor acknowledged (lost)
        self.publish = True
        self.nan_state = False
        self.position_ned = np.array([0.0, 0.0, -2.0])
        self.intervals: dict[int, float] = {}
        self.interval_history: list[tuple[int, float]] = []  # every SET_MESSAGE_INTERVAL, in order
        self.commands: list[tuple[int, tuple[float, ...]]] = []
        self.setpoints: list[mavlink2.MAVLink_message] = []
        self.heartbeats_from_service: list[mavlink2.MAVLink_heartbeat_message] = []
        self.texts_from_service: list[str] = []
        self.last_setpoint_wall = -math.inf
        self._t0 = time.monotonic()
        self._timers: list[asyncio.TimerHandle] = []
        self._cmd_src = (0, 0)

    async def start(self, service_port: int) -> None:
        self.link = await open_link(f"udpout://127.0.0.1:{service_port}", system_id=self.system_id,
                                    component_id=1, on_message=self._on_message)
        self._heartbeat()
        self._odometry()

    async def stop(self) -> None:
        for t in self._timers:
            t.cancel()
        if self.link is not None:
            await self.link.close()

    def _later(self, delay: float, fn) -> None:
        self._timers = [t for t in self._timers if not t.cancelled()]
        self._timers.append(asyncio.get_running_loop().call_later(delay, fn))

    def text(self, text: str) -> None:
        """A STATUSTEXT to the service."""
        if self.link is not None:
            self.link.send(mavlink2.MAVLink_statustext_message(mavlink2.MAV_SEVERITY_WARNING, text.encode()))

    def _heartbeat(self) -> None:
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        self.link.send(mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
                                                          base, self.mode, mavlink2.MAV_STATE_ACTIVE, 3))
        self._later(0.05, self._heartbeat)

    def _odometry(self) -> None:
        if self.publish:
            t_us = int((time.monotonic() - self._t0) * 1e6)
            p = self.position_ned if not self.nan_state else np.full(3, np.nan)
            self.link.send(mavlink2.MAVLink_odometry_message(
                t_us, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD, float(p[0]), float(p[1]),
                float(p[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [math.nan] * 21,
                [math.nan] * 21, 0, mavlink2.MAV_ESTIMATOR_TYPE_VIO, 100))
        self._later(1.0 / self.rate_hz, self._odometry)

    def _ack(self, command: int, result: int) -> None:
        src = self._cmd_src
        self.link.send(mavlink2.MAVLink_command_ack_message(command, result, 0, 0, src[0], src[1]))

    def _on_message(self, msg: mavlink2.MAVLink_message, link: Link) -> None:
        mid = msg.get_msgId()
        if mid == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            self.heartbeats_from_service.append(msg)
        elif mid == mavlink2.MAVLINK_MSG_ID_STATUSTEXT:
            self.texts_from_service.append(msg.text if isinstance(msg.text, str) else msg.text.decode())
        elif mid in (mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, mavlink2.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET):
            self.setpoints.append(msg)
            self.last_setpoint_wall = time.monotonic()
        elif mid == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG:
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            self.commands.append((msg.command, params))
            self._cmd_src = (msg.get_srcSystem(), msg.get_srcComponent())
            if msg.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.intervals[int(msg.param1)] = msg.param2
                self.interval_history.append((int(msg.param1), msg.param2))
                self._ack(msg.command, mavlink2.MAV_RESULT_ACCEPTED)
            elif msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = msg.param1 == 1.0
                self._ack(msg.command, mavlink2.MAV_RESULT_ACCEPTED)
            elif msg.command == mavlink2.MAV_CMD_DO_SET_MODE:
                custom = (int(msg.param2) << 16) | (int(msg.param3) << 24)
                if custom in self.ignore_modes:
                    return
                if custom == OFFBOARD:
                    fresh = time.monotonic() - self.last_setpoint_wall < 0.5
                    if self.refuse_offboard > 0 or not fresh:
                        self.refuse_offboard = max(0, self.refuse_offboard - 1)
                        if self.refusal_text:
                            self.text(self.refusal_text)
                        self._ack(msg.command, mavlink2.MAV_RESULT_TEMPORARILY_REJECTED)
                        return
                self.mode = custom
                if not self.drop_mode_acks:
                    self._ack(msg.command, mavlink2.MAV_RESULT_ACCEPTED)
            else:
                self._ack(msg.command, mavlink2.MAV_RESULT_UNSUPPORTED)
