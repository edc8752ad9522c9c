"""The two clients the latency harness measures beside ``offboard run``, each in its own process.

``python -m bench.clients echo PORT``
    The floor of this stack: a bare pymavlink asyncio echo on ``127.0.0.1:PORT`` that decodes each ODOMETRY with
    pymavlink and answers a fixed SET_ATTITUDE_TARGET (level, thrust 0.5), stamped with the sample's time
    (``time_boot_ms = time_usec / 1000``) so that the stimulus can match it. No law, no state conversion.
``python -m bench.clients raw PORT``
    What the event loop's wake-up and the sockets cost alone: an asyncio echo that decodes nothing, reads the
    sample's time from the datagram's bytes and answers a SET_ATTITUDE_TARGET packed once (its time and CRC
    patched in).
``python -m bench.clients mavsdk PORT DURATION_S``
    MAVSDK 4.x (``TelemetryAsync.subscribe_odometry`` → ``OffboardAsync.set_attitude``) with the project's law
    doing the work: each ODOMETRY becomes a state sample (``offboard.service.state.make_sample``), the control
    step of the trajectory phase (``offboard.service.step.control_step``) and its attitude setpoint in degrees.
    MAVSDK stamps SET_ATTITUDE_TARGET with its own clock, so the sample's id rides in the thrust: the law's
    normalized thrust rounded down to 1e-3, plus ``(time_ms mod 1000) * 1e-6``.
"""

from __future__ import annotations

import asyncio
import math
import sys
import time

from pymavlink.dialects.v20 import common as mavlink2

ID_SCALE = 1e-6  # the MAVSDK client's sample id in the thrust's 1e-6 digits


def thrust_with_id(thrust: float, time_ms: int) -> float:
    """The law's normalized ``thrust`` rounded down to 1e-3 (at most 0.998), carrying ``time_ms mod 1000``."""
    base = min(math.floor(max(thrust, 0.0) * 1000.0), 998) / 1000.0
    return base + (time_ms % 1000) * ID_SCALE


def id_from_thrust(thrust: float) -> int:
    """The sample id (``time_ms mod 1000``) that :func:`thrust_with_id` put in ``thrust`` (float32 on the wire)."""
    return int(round(thrust / ID_SCALE)) % 1000


class Echo(asyncio.DatagramProtocol):
    """Decode ODOMETRY with pymavlink, answer a fixed SET_ATTITUDE_TARGET to the sender."""

    def __init__(self) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        for m in self.mav.parse_buffer(data) or []:
            if m.get_msgId() == mavlink2.MAVLINK_MSG_ID_ODOMETRY:
                reply = mavlink2.MAVLink_set_attitude_target_message(
                    int(round(m.time_usec * 1e-3)) & 0xFFFFFFFF, 1, 1, 0b00000111, [1.0, 0.0, 0.0, 0.0],
                    0.0, 0.0, 0.0, 0.5)
                buf = reply.pack(self.mav)
                self.mav.seq = (self.mav.seq + 1) % 256
                assert self.transport is not None
                self.transport.sendto(buf, addr)


class RawEcho(asyncio.DatagramProtocol):
    """Answer each ODOMETRY datagram with a pre-packed SET_ATTITUDE_TARGET, no decoding."""

    def __init__(self) -> None:
        from pymavlink.generator.mavcrc import x25crc

        self.crc = x25crc
        mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        frame = mavlink2.MAVLink_set_attitude_target_message(
            0xFFFFFFFF, 1, 1, 0b00000111, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5).pack(mav)
        self.frame = bytearray(frame)  # time_boot_ms at bytes 10..13 (non-zero, so never trimmed)
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        if len(data) < 18 or data[0] != 0xFD or (data[7] | data[8] << 8 | data[9] << 16) != 331:
            return
        time_usec = int.from_bytes(data[10:18], "little")
        f = self.frame
        f[10:14] = (int(round(time_usec * 1e-3)) & 0xFFFFFFFF).to_bytes(4, "little")
        f[-2:] = self.crc(bytes(f[1:-2]) + bytes((mavlink2.MAVLink_set_attitude_target_message.crc_extra,))
                          ).crc.to_bytes(2, "little")
        assert self.transport is not None
        self.transport.sendto(bytes(f), addr)


async def echo(port: int, protocol: type[asyncio.DatagramProtocol] = Echo) -> None:
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(protocol, local_addr=("127.0.0.1", port))
    try:
        await asyncio.Event().wait()  # until the harness ends the process
    finally:
        transport.close()


async def mavsdk_client(port: int, duration_s: float) -> None:
    """Discover the vehicle, then answer each ODOMETRY through the law with ``set_attitude``."""
    import numpy as np
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    from offboard.frames import euler_zyx_from_quat
    from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
    from offboard.service.phases import Phase
    from offboard.service.runner import build_service
    from offboard.service.setpoints import AttitudeTarget
    from offboard.service.state import make_sample
    from offboard.service.step import control_step

    # the service's own configuration, law and reference, built as ``offboard run`` builds them
    service = build_service(load_service_config(DEFAULT_SERVICE_CONFIG), None, say=lambda _: None)
    cfg, controller = service.cfg, service.make_controller()
    controller.set_reference(service.reference_template)
    deg = 180.0 / math.pi
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=30.0)
        if system is None:
            raise SystemExit("mavsdk: no autopilot")
        telemetry, offboard = TelemetryAsync(system), OffboardAsync(system)
        end = time.monotonic() + duration_s
        async for odom in telemetry.subscribe_odometry():
            p, v, q, w = odom.position_body, odom.velocity_body, odom.q, odom.angular_velocity_body
            s = make_sample(odom.time_usec * 1e-6, time.perf_counter(), np.array((p.x_m, p.y_m, p.z_m)),
                            np.array((v.x_m_s, v.y_m_s, v.z_m_s)), np.array((q.w, q.x, q.y, q.z)),
                            np.array((w.roll_rad_s, w.pitch_rad_s, w.yaw_rad_s)), "odometry")
            out = control_step(Phase.TRAJECTORY, cfg, s, controller, airborne=True, learning=True)
            sp = out.setpoint
            assert isinstance(sp, AttitudeTarget)
            roll, pitch, yaw = euler_zyx_from_quat(sp.q_ned_frd)
            await offboard.set_attitude(Attitude(float(roll) * deg, float(pitch) * deg, float(yaw) * deg,
                                                 thrust_with_id(float(sp.thrust), round(odom.time_usec / 1000))))
            if time.monotonic() > end:
                break


def main(argv: list[str]) -> int:
    if len(argv) >= 2 and argv[0] in ("echo", "raw"):
        asyncio.run(echo(int(argv[1]), Echo if argv[0] == "echo" else RawEcho))
        return 0
    if len(argv) >= 3 and argv[0] == "mavsdk":
        asyncio.run(mavsdk_client(int(argv[1]), float(argv[2])))
        return 0
    print("usage: python -m bench.clients echo|raw PORT | mavsdk PORT DURATION_S", file=sys.stderr)
    return 2


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except KeyboardInterrupt:
        sys.exit(0)
