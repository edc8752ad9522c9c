"""MAVSDK-Python 4.x (the native binding from PyPI) flies the emulator exactly as a stock user writes it.

Written from MAVSDK's documentation and the installed package's API: ``mavsdk.asyncio`` provides the
asyncio ``Mavsdk``/``System`` wrappers, and the ``*Async`` plugins take that ``System``.
"""

from __future__ import annotations

import asyncio
import math

import pytest

from sim_bridge import Emulator

from .conftest import async_test, free_udp_port, sim_config

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync  # noqa: E402

pytestmark = pytest.mark.interop


async def first_matching(gen, predicate=lambda x: True, timeout_s: float = 20.0):
    async def _scan():
        async for item in gen:
            if predicate(item):
                return item
    return await asyncio.wait_for(_scan(), timeout_s)


@async_test
async def test_mavsdk_discovers_arms_flies_offboard_holds_lands_and_sees_disarm():
    port = free_udp_port()
    cfg = sim_config(vehicle={"params": {"MPC_LAND_SPEED": 1.5}})
    async with Emulator(cfg, link_url=f"udpout://127.0.0.1:{port}?follow=1", clock="realtime",
                        speed=2.0) as emu:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await sdk.first_autopilot(timeout_s=20.0)
            assert system is not None, "MAVSDK did not discover the emulator as an autopilot"
            telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)

            assert await first_matching(telemetry.subscribe_health_all_ok(), lambda ok: ok)
            position = await first_matching(telemetry.subscribe_position())
            assert position.latitude_deg == pytest.approx(47.397742, abs=1e-6)
            assert position.longitude_deg == pytest.approx(8.545594, abs=1e-6)
            assert position.relative_altitude_m == pytest.approx(-emu.true_state().position_ned_m[2], abs=0.05)
            q = await first_matching(telemetry.subscribe_attitude_quaternion())
            truth_q = emu.true_state().q_ned_frd
            assert [q.w, q.x, q.y, q.z] == pytest.approx(list(truth_q), abs=1e-3)
            assert await first_matching(telemetry.subscribe_landed_state()) == LandedState.ON_GROUND

            await action.arm()
            assert await first_matching(telemetry.subscribe_armed(), lambda a: a)

            await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.65))  # hover is ~0.49
            await offboard.start()
            assert await first_matching(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)
            climbing = await first_matching(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 2.0)
            velocity = await first_matching(telemetry.subscribe_velocity_ned())
            assert velocity.down_m_s < -0.5
            assert emu.true_state().position_ned_m[2] < -climbing.relative_altitude_m + 1.0
            assert await first_matching(telemetry.subscribe_in_air(), lambda a: a)

            await offboard.stop()
            assert await first_matching(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)

            await action.land()
            assert await first_matching(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.LAND)
            assert await first_matching(telemetry.subscribe_armed(), lambda a: not a, timeout_s=60.0) is False
            assert await first_matching(telemetry.subscribe_landed_state(),
                                        lambda s: s == LandedState.ON_GROUND)
            assert abs(emu.true_state().position_ned_m[2]) < 0.003  # resting on its gear
            assert not emu.vehicle.armed
            c = emu.counters()
            assert c["rx_setpoints"] > 10
            assert c.get("rx_bad_setpoint", 0) == 0 and c["link.rx_bad_crc"] == 0
            assert math.isfinite(emu.time_s)
