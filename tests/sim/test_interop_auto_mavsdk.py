"""A stock MAVSDK 4 script (the native binding's ``mavsdk.asyncio``) flies ``offboard sim`` in a subprocess through
PX4's auto modes: arm, takeoff, goto_location, then return_to_launch or land, until it disarms. What the vehicle
did is read back from MAVSDK's telemetry and the emulator's own log of the status texts it sent."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import pytest

from .conftest import free_udp_port
from .sim_process import offboard_sim

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync  # noqa: E402

pytestmark = pytest.mark.interop

EARTH_RADIUS_M = 6_378_137.0  # the emulator's flat earth (WGS-84 equatorial radius)
SPEED = 2.0  # twice real time: MAVSDK's timeouts are wall-clock, its telemetry keeps up
FLIGHT_TIMEOUT_S = 300.0  # wall-clock bound of one whole flight on a slow, busy machine


def north_east_m(home: Any, lat_deg: float, lon_deg: float) -> tuple[float, float]:
    north = math.radians(lat_deg - home.latitude_deg) * EARTH_RADIUS_M
    east = math.radians(lon_deg - home.longitude_deg) * EARTH_RADIUS_M * math.cos(math.radians(home.latitude_deg))
    return north, east


async def first_matching(gen: AsyncIterator[Any], predicate: Callable[[Any], bool] = lambda x: True,
                         timeout_s: float = 60.0) -> Any:
    async def _scan() -> Any:
        async for item in gen:
            if predicate(item):
                return item
    return await asyncio.wait_for(_scan(), timeout_s)


class Recorder:
    """Everything MAVSDK's telemetry says during the flight, as ``(wall time, value)`` lists."""

    def __init__(self, tel: TelemetryAsync) -> None:
        self.series: dict[str, list[tuple[float, Any]]] = {}
        self._tasks = [asyncio.ensure_future(self._record(name, gen)) for name, gen in (
            ("position", tel.subscribe_position()), ("velocity", tel.subscribe_velocity_ned()),
            ("mode", tel.subscribe_flight_mode()), ("landed", tel.subscribe_landed_state()),
            ("armed", tel.subscribe_armed()))]

    async def _record(self, name: str, gen: AsyncIterator[Any]) -> None:
        out = self.series.setdefault(name, [])
        async for item in gen:
            out.append((time.monotonic(), item))

    def since(self, name: str, t0: float) -> list[Any]:
        return [v for t, v in self.series.get(name, []) if t >= t0]

    def last(self, name: str) -> Any:
        return self.series[name][-1][1]

    async def until(self, predicate: Callable[[Recorder], bool], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate(self):
            assert time.monotonic() < deadline, "the vehicle did not get there in time"
            await asyncio.sleep(0.05)

    def stop(self) -> None:
        for task in self._tasks:
            task.cancel()


async def _take_off_and_goto(tmp_path: Path, north_m: float, finish: str) -> dict[str, Any]:
    """The flight, from connection to disarm; returns what was measured."""
    port = free_udp_port()
    out: dict[str, Any] = {}
    with offboard_sim(port, tmp_path / "sim.log", speed=SPEED) as sim:
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await sdk.first_autopilot(timeout_s=60.0)
            assert system is not None, "MAVSDK did not discover the emulator as an autopilot"
            tel, act = TelemetryAsync(system), ActionAsync(system)
            assert await first_matching(tel.subscribe_health_all_ok(), lambda ok: ok)
            home = await first_matching(tel.subscribe_home())
            rec = Recorder(tel)
            try:
                await rec.until(lambda r: r.series.get("position"), 30.0)
                await act.arm()
                t_takeoff = time.monotonic()
                await act.takeoff()
                await rec.until(lambda r: r.last("mode") == FlightMode.HOLD and r.since("mode", t_takeoff)
                                and r.last("position").relative_altitude_m > 2.0, 60.0)
                await asyncio.sleep(3.0)  # settling in Hold at the takeoff altitude
                out["takeoff_height_m"] = rec.last("position").relative_altitude_m
                out["takeoff_modes"] = set(rec.since("mode", t_takeoff))

                lat = home.latitude_deg + math.degrees(north_m / EARTH_RADIUS_M)
                t_goto = time.monotonic()
                await act.goto_location(lat, home.longitude_deg, home.absolute_altitude_m + 2.5, 0.0)

                def there(r: Recorder) -> bool:
                    p = r.last("position")
                    n, e = north_east_m(home, p.latitude_deg, p.longitude_deg)
                    return math.hypot(n - north_m, e) < 0.3

                await rec.until(there, 60.0)
                await asyncio.sleep(3.0)  # settled at the point
                p = rec.last("position")
                n, e = north_east_m(home, p.latitude_deg, p.longitude_deg)
                out["goto_error_m"] = math.hypot(n - north_m, e)
                out["goto_height_m"] = p.relative_altitude_m
                out["goto_max_speed_m_s"] = max(math.hypot(v.north_m_s, v.east_m_s) for v in rec.since("velocity",
                                                                                                      t_goto))

                t_finish = time.monotonic()
                await (act.return_to_launch() if finish == "rtl" else act.land())
                await rec.until(lambda r: r.since("armed", t_finish) and not r.last("armed"), 120.0)
                p = rec.last("position")
                out["landed_north_east_m"] = north_east_m(home, p.latitude_deg, p.longitude_deg)
                out["landed_height_m"] = p.relative_altitude_m
                out["finish_modes"] = set(rec.since("mode", t_finish))
                out["finish_landed_states"] = set(rec.since("landed", t_finish))
                out["finish_max_height_m"] = max(q.relative_altitude_m for q in rec.since("position", t_finish))
                out["finish_min_height_before_top_m"] = _min_before_top(rec.since("position", t_finish))
            finally:
                rec.stop()
        out["status_texts"] = sim.status_texts()
    return out


def _min_before_top(positions: list[Any]) -> float:
    heights = [p.relative_altitude_m for p in positions]
    top = heights.index(max(heights))
    return min(heights[: top + 1])


def test_mavsdk_takeoff_goto_and_return_to_launch_climbs_to_the_cone_comes_home_lands_and_disarms(tmp_path):
    out = asyncio.run(asyncio.wait_for(_take_off_and_goto(tmp_path, 8.0, "rtl"), FLIGHT_TIMEOUT_S))
    assert out["takeoff_height_m"] == pytest.approx(2.5, abs=0.15)  # MIS_TAKEOFF_ALT
    assert FlightMode.TAKEOFF in out["takeoff_modes"]
    assert out["goto_error_m"] < 0.2 and out["goto_height_m"] == pytest.approx(2.5, abs=0.15)
    assert 4.0 < out["goto_max_speed_m_s"] < 5.8  # MPC_XY_CRUISE (a triangle: 8 m at 3 m/s² peaks at 4.9 m/s)
    # 8 m from home (within RTL_MIN_DIST): the 45° cone's 8 m, not RTL_RETURN_ALT's 30 m
    assert out["finish_max_height_m"] == pytest.approx(8.0, abs=0.5)
    assert out["finish_min_height_before_top_m"] > 2.2  # it does not descend before it is home
    assert {FlightMode.RETURN_TO_LAUNCH} <= out["finish_modes"]
    assert LandedState.LANDING in out["finish_landed_states"]
    north, east = out["landed_north_east_m"]
    assert math.hypot(north, east) < 0.5 and abs(out["landed_height_m"]) < 0.2
    texts = out["status_texts"]
    assert any(t.startswith("RTL: start return at") for t in texts) and "RTL: land at destination" in texts
    assert "Disarmed by landing" in texts


def test_mavsdk_takeoff_goto_and_land_lands_where_it_is_and_disarms(tmp_path):
    out = asyncio.run(asyncio.wait_for(_take_off_and_goto(tmp_path, 10.0, "land"), FLIGHT_TIMEOUT_S))
    assert out["takeoff_height_m"] == pytest.approx(2.5, abs=0.15)
    assert out["goto_error_m"] < 0.2
    assert 4.5 < out["goto_max_speed_m_s"] < 5.8  # MPC_XY_CRUISE, reached on a 10 m line
    assert FlightMode.LAND in out["finish_modes"] and LandedState.LANDING in out["finish_landed_states"]
    north, east = out["landed_north_east_m"]
    assert math.hypot(north - 10.0, east) < 0.5 and abs(out["landed_height_m"]) < 0.2
    assert out["finish_max_height_m"] < 2.8
    texts = out["status_texts"]
    assert "Landing at current position" in texts and "Disarmed by landing" in texts
