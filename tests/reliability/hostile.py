"""Hostile MAVLink input for the fuzz tests and ``bench/fuzz_campaign.py``, and the two input paths under test.

Frame builders take a ``random.Random`` (the campaign) or values drawn by hypothesis (the tests). The
targets feed bytes exactly where the socket would (``Link._on_data``) of a live service and a live emulator,
and check the invariants: nothing raised out of the callbacks, no non-finite value reached the controller
or the plant, and every input either decoded into messages or was counted as a rejection.
"""

from __future__ import annotations

import asyncio
import math
import random
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from offboard.control.trajectory import hover

SERVICE_SYSID, SERVICE_COMPID = 1, 191
VEHICLE_SYSID, VEHICLE_COMPID = 1, 1
REJECTION_COUNTERS = ("rx_bad_crc", "rx_bad_frames", "rx_unknown_id", "rx_bad_signature")
HOSTILE_FLOATS = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e30, -1e30, 1e-45, 0.0, -0.0, 1.0)
KINDS = ("random_bytes", "truncated", "oversized", "bad_crc", "hostile_payload", "wrong_length", "unknown_id",
         "mavlink1")


def codec(system_id: int, component_id: int) -> mav.MAVLink:
    m = mav.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    m.robust_parsing = True
    return m


def encode(msg: mav.MAVLink_message, system_id: int, component_id: int, seq: int = 0,
           mavlink1: bool = False) -> bytes:
    m = codec(system_id, component_id)
    m.seq = seq % 256
    return bytes(msg.pack(m, force_mavlink1=mavlink1))


def frame_v2(msgid: int, payload: bytes, crc_extra: int, system_id: int, component_id: int, seq: int = 0) -> bytes:
    """A MAVLink 2 frame around any payload, with a *valid* checksum for ``crc_extra``."""
    from pymavlink.generator.mavcrc import x25crc

    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq % 256, system_id, component_id,
                         msgid & 0xFFFF, msgid >> 16)
    crc = x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", crc_extra))
    return header + payload + struct.pack("<H", crc.crc)


def _f(rng: random.Random) -> float:
    return rng.choice(HOSTILE_FLOATS) if rng.random() < 0.6 else rng.uniform(-1e6, 1e6)


def hostile_message(rng: random.Random, t_usec: int) -> mav.MAVLink_message:
    """A well-formed message the service or the vehicle reads, with hostile field values."""
    f = lambda: _f(rng)  # noqa: E731
    kind = rng.randrange(8)
    if kind == 0:
        return mav.MAVLink_odometry_message(t_usec, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_NED, f(), f(), f(),
                                            [f(), f(), f(), f()], f(), f(), f(), f(), f(), f(),
                                            [math.nan] * 21, [math.nan] * 21, 0, 0, 0)
    if kind == 1:
        return mav.MAVLink_local_position_ned_message(t_usec // 1000 & 0xFFFFFFFF, f(), f(), f(), f(), f(), f())
    if kind == 2:
        return mav.MAVLink_attitude_quaternion_message(t_usec // 1000 & 0xFFFFFFFF, f(), f(), f(), f(), f(), f(), f(),
                                                       [f(), f(), f(), f()])
    if kind == 3:
        return mav.MAVLink_set_attitude_target_message(0, VEHICLE_SYSID, VEHICLE_COMPID, rng.randrange(256),
                                                       [f(), f(), f(), f()], f(), f(), f(), f())
    if kind == 4:
        return mav.MAVLink_set_position_target_local_ned_message(
            0, VEHICLE_SYSID, VEHICLE_COMPID, rng.choice([1, 7, 8, 9]), rng.randrange(65536), f(), f(), f(), f(), f(),
            f(), f(), f(), f(), f(), f())
    if kind == 5:
        return mav.MAVLink_set_actuator_control_target_message(0, rng.randrange(4), VEHICLE_SYSID, VEHICLE_COMPID,
                                                               [f() for _ in range(8)])
    if kind == 6:
        return mav.MAVLink_command_long_message(VEHICLE_SYSID, VEHICLE_COMPID, rng.choice(
            [400, 176, 511, 512, 22, 21, 520, 246, rng.randrange(65536)]), rng.randrange(256), f(), f(), f(), f(),
            f(), f(), f())
    return mav.MAVLink_param_set_message(VEHICLE_SYSID, VEHICLE_COMPID, rng.choice(
        [b"COM_OF_LOSS_T", b"MPC_THR_HOVER", b"SIM_THR_MAX_N", bytes(rng.randrange(256) for _ in range(16))]),
        f(), rng.randrange(1, 11))


def hostile_input(kind: str, rng: random.Random, src: tuple[int, int], t_usec: int) -> bytes:
    """One datagram of the given ``kind`` (see :data:`KINDS`) from ``src`` = (system, component)."""
    sysid, compid = src
    if kind == "random_bytes":
        n = rng.randrange(1, 400)
        data = bytearray(rng.randrange(256) for _ in range(n))
        if rng.random() < 0.5:  # start markers inside the garbage
            for _ in range(rng.randrange(1, 4)):
                data[rng.randrange(n)] = rng.choice((0xFD, 0xFE))
        return bytes(data)
    frame = encode(hostile_message(rng, t_usec), sysid, compid, rng.randrange(256))
    if kind == "truncated":
        return frame[:rng.randrange(1, len(frame))]
    if kind == "oversized":
        return frame + bytes(rng.randrange(256) for _ in range(rng.randrange(1, 600)))
    if kind == "bad_crc":
        i = rng.randrange(len(frame) - 2, len(frame))
        return frame[:i] + bytes([frame[i] ^ rng.randrange(1, 256)]) + frame[i + 1:]
    if kind == "hostile_payload":
        return frame
    if kind == "wrong_length":
        msgid = rng.choice([mav.MAVLINK_MSG_ID_ODOMETRY, mav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
                            mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_COMMAND_LONG,
                            mav.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET])
        payload = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 256)))
        return frame_v2(msgid, payload, mav.mavlink_map[msgid].crc_extra, sysid, compid)
    if kind == "unknown_id":
        msgid = rng.randrange(1 << 24)
        while msgid in mav.mavlink_map:
            msgid = rng.randrange(1 << 24)
        return frame_v2(msgid, bytes(rng.randrange(256) for _ in range(rng.randrange(0, 60))), rng.randrange(256),
                        sysid, compid)
    if kind == "mavlink1":
        msg = hostile_message(rng, t_usec)
        while msg.get_msgId() > 255:  # MAVLink 1 carries 8-bit ids only
            msg = hostile_message(rng, t_usec)
        return encode(msg, sysid, compid, rng.randrange(256), mavlink1=True)
    raise ValueError(f"unknown kind {kind!r}")


# ---------------------------------------------------------------------------------------------- targets


class CheckingController:
    """Wraps the law: records every state it is given and fails loudly (in ``bad``) on a non-finite one."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self.calls = 0
        self.bad: list[str] = []

    @property
    def freeze_learning(self) -> bool:
        return self._inner.freeze_learning

    @freeze_learning.setter
    def freeze_learning(self, value: bool) -> None:
        self._inner.freeze_learning = value

    def set_reference(self, ref: Any) -> None:
        self._inner.set_reference(ref)

    def restart(self) -> None:
        self._inner.restart()

    def set_output_saturation(self, force_axes: Any = None, torque_axes: Any = None) -> None:
        self._inner.set_output_saturation(force_axes=force_axes, torque_axes=torque_axes)

    def update(self, t_s: float, state: Any) -> Any:
        self.calls += 1
        packed = state.as_array() if hasattr(state, "as_array") else np.asarray(state, dtype=float)
        x = np.concatenate([packed, [t_s]])
        if not np.all(np.isfinite(x)):
            self.bad.append(f"non-finite state reached the controller: {x}")
        return self._inner.update(t_s, state)


@dataclass
class Verdict:
    """The invariants after one input."""

    crashed: list[str] = field(default_factory=list)
    non_finite: list[str] = field(default_factory=list)
    uncounted: int = 0


class ServiceTarget:
    """A live service (link open on an ephemeral port) that has found its vehicle and flies a hover, fed by
    hand at the socket's entry point."""

    def __init__(self, make_controller: Any) -> None:
        from offboard.service.config import ServiceConfig
        from offboard.service.service import OffboardService

        self.loop = asyncio.new_event_loop()
        self.checking: list[CheckingController] = []

        def factory() -> CheckingController:
            c = CheckingController(make_controller())
            self.checking.append(c)
            return c

        cfg = ServiceConfig(max_rate_hz=1000.0, max_state_age_s=10.0, read_vehicle_params=False)
        self.service = OffboardService(cfg, hover(np.zeros(3)), factory, None, lambda _m: None)
        self.loop.run_until_complete(self.service.open("udpin://127.0.0.1:0"))
        self.link = self.service.link
        self.t_usec = 1_000_000
        # the vehicle, found, and the law flying (as mid-flight)
        self.feed(encode(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 217,
                                                       6 << 16, mav.MAV_STATE_ACTIVE, 3), *self.vehicle))
        from offboard.service.service import Phase

        svc = self.service
        for phase in (Phase.PRESTREAM, Phase.ENGAGING, Phase.TRAJECTORY):
            svc.phases.to(phase)
        svc._active_reference = hover(np.array([0.0, 0.0, 1.0]))
        svc.controller.set_reference(svc._active_reference)
        svc.engaged = True

    vehicle = (VEHICLE_SYSID, VEHICLE_COMPID)

    def good_odometry(self) -> bytes:
        self.t_usec += 10_000
        return encode(mav.MAVLink_odometry_message(self.t_usec, 1, 1, 0.0, 0.0, -1.0, [1.0, 0.0, 0.0, 0.0], 0.0,
                                                   0.0, 0.0, 0.0, 0.0, 0.0, [math.nan] * 21, [math.nan] * 21, 0, 0,
                                                   0), *self.vehicle)

    def feed(self, data: bytes) -> None:
        async def go() -> None:
            self.link._on_data(data, ("127.0.0.1", 14580), True)
            await asyncio.sleep(0)

        self.loop.run_until_complete(go())

    def check(self, data: bytes) -> Verdict:
        st = self.link.stats
        before = (st.rx_messages, sum(getattr(st, k) for k in REJECTION_COUNTERS))
        self.feed(data)
        v = Verdict()
        after = (st.rx_messages, sum(getattr(st, k) for k in REJECTION_COUNTERS))
        if after == before:
            v.uncounted = 1
        if st.rx_callback_errors:
            v.crashed.append(f"service on_message raised {st.rx_callback_errors} times")
        for c in self.checking:
            v.non_finite.extend(c.bad)
            c.bad.clear()
        return v

    def close(self) -> None:
        self.loop.run_until_complete(self.service.close())
        self.loop.close()


class EmulatorTarget:
    """A live emulator (lockstep, rigid body), armed and flying in OFFBOARD, fed at the socket's entry point."""

    def __init__(self) -> None:
        from sim_bridge import Emulator, load_sim_config

        self.loop = asyncio.new_event_loop()
        self.emu = Emulator(load_sim_config(None, {}), link_url="udpin://127.0.0.1:0", clock="lockstep",
                            lockstep_timeout_s=3600.0)
        self.loop.run_until_complete(self.emu.start())
        self.link = self.emu.link
        v = self.emu.vehicle
        for _ in range(300):  # estimator up
            v.step()
        gcs = (255, 190)
        arm = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        sp = mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.6)
        off = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
        for i, m in enumerate((arm, sp, off, sp, sp)):
            self.feed(encode(m, *gcs, seq=i))
        self.steps = 0

    def feed(self, data: bytes) -> None:
        async def go() -> None:
            self.link._on_data(data, ("127.0.0.1", 14540), True)
            await asyncio.sleep(0)

        self.loop.run_until_complete(go())

    def check(self, data: bytes) -> Verdict:
        st = self.link.stats
        c = self.emu.vehicle.counters
        before = (st.rx_messages, sum(getattr(st, k) for k in REJECTION_COUNTERS))
        self.feed(data)
        self.emu.vehicle.step()
        v = Verdict()
        after = (st.rx_messages, sum(getattr(st, k) for k in REJECTION_COUNTERS))
        if after == before:
            v.uncounted = 1
        if st.rx_callback_errors or c.get("rx_error", 0):
            v.crashed.append(f"emulator raised: callback errors {st.rx_callback_errors}, rx_error {c.get('rx_error')}")
        x = np.asarray(self.emu.vehicle.plant.x, dtype=float)
        if not np.all(np.isfinite(x)):
            v.non_finite.append(f"non-finite plant state: {x}")
        return v

    def close(self) -> None:
        self.loop.run_until_complete(self.emu.stop())
        self.loop.close()
