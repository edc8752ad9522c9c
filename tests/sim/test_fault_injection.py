"""The seeded fault injector (a link tx/rx filter) and its use in the emulator."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge import Emulator
from sim_bridge.config import DirectionFaults
from sim_bridge.fault_injection import DOWNLINK, UPLINK, FaultInjector

from .conftest import async_test, sim_config
from .udp_client import UdpGcs

PACKETS = [bytes([i % 256]) * 40 for i in range(2000)]


def run(faults: DirectionFaults, seed: int = 1, direction: int = UPLINK, now=lambda: 0.0):
    inj = FaultInjector(faults, seed, direction, now)
    return inj, [inj(p) for p in PACKETS]


def test_no_faults_pass_everything_through_unchanged():
    _, out = run(DirectionFaults())
    assert out == [[(0.0, p)] for p in PACKETS]


def test_drop_probability_drops_about_that_fraction():
    inj, out = run(DirectionFaults(drop_probability=0.25))
    dropped = sum(1 for o in out if not o)
    assert dropped == inj.counters["dropped"]
    assert 0.20 < dropped / len(PACKETS) < 0.30


def test_faults_are_seeded_and_differ_per_direction():
    f = DirectionFaults(drop_probability=0.3, jitter_s=0.01, duplicate_probability=0.1, corrupt_probability=0.1)
    assert run(f, 7)[1] == run(f, 7)[1]
    assert run(f, 7)[1] != run(f, 8)[1]
    assert run(f, 7, UPLINK)[1] != run(f, 7, DOWNLINK)[1]


def test_delay_with_jitter_stays_in_its_window():
    _, out = run(DirectionFaults(delay_s=0.05, jitter_s=0.02))
    delays = np.array([o[0][0] for o in out])
    assert delays.min() >= 0.05 and delays.max() <= 0.07
    assert delays.std() > 0.004


def test_duplication_sends_two_copies():
    inj, out = run(DirectionFaults(duplicate_probability=0.5))
    doubles = [o for o in out if len(o) == 2]
    assert len(doubles) == inj.counters["duplicated"]
    assert 0.4 < len(doubles) / len(PACKETS) < 0.6
    assert all(o[0][1] == o[1][1] for o in doubles)


def test_reordering_delays_a_datagram_so_later_ones_overtake_it():
    inj, out = run(DirectionFaults(reorder_probability=0.2, reorder_delay_s=0.1))
    arrival = sorted((i * 0.001 + o[0][0], i) for i, o in enumerate(out))
    order = [i for _, i in arrival]
    assert order != sorted(order)
    assert inj.counters["reordered"] == sum(1 for o in out if o[0][0] == pytest.approx(0.1))


def test_corruption_changes_the_requested_number_of_bytes_at_most():
    _, out = run(DirectionFaults(corrupt_probability=1.0, corrupt_bytes=3))
    for p, o in zip(PACKETS, out, strict=True):
        diff = sum(a != b for a, b in zip(p, o[0][1], strict=True))
        assert 1 <= diff <= 3


def test_outage_windows_drop_everything_inside_simulated_time_window():
    t = {"now": 0.0}
    inj = FaultInjector(DirectionFaults(outages_s=((1.0, 2.0),)), 0, UPLINK, lambda: t["now"])
    results = []
    for now in (0.5, 1.0, 1.5, 1.999, 2.0, 3.0):
        t["now"] = now
        results.append(bool(inj(b"x")))
    assert results == [True, False, False, False, True, True]
    assert inj.counters["outage_dropped"] == 3


@async_test
async def test_emulator_survives_a_corrupting_lossy_uplink_and_counts_it():
    cfg = sim_config(faults={"seed": 3, "uplink": {"drop_probability": 0.2, "corrupt_probability": 0.3,
                                                   "duplicate_probability": 0.2, "jitter_s": 0.005}})
    async with Emulator(cfg, link_url="udpin://127.0.0.1:0", clock="realtime", speed=2.0) as emu:
        gcs = await UdpGcs.open(emu.local_address)
        try:
            for _ in range(200):
                gcs.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5))
            assert await emu.wait_for(lambda v: v.counters["rx_setpoints"] > 50, 20.0)
            await gcs.recv("HEARTBEAT", timeout_s=10.0)
            c = emu.counters()
            assert c["uplink.dropped"] > 10 and c["uplink.corrupted"] > 10 and c["uplink.duplicated"] > 10
            assert c["link.rx_bad_crc"] + c["link.rx_bad_frames"] + c["link.rx_garbage_bytes"] > 0
            assert c.get("rx_bad_setpoint", 0) == 0
            assert c["rx_setpoints"] < 200 * 1.3
        finally:
            gcs.close()


@async_test
async def test_downlink_outage_silences_telemetry_for_its_window():
    cfg = sim_config(faults={"downlink": {"outages_s": [[0.0, 2.0]]}})
    async with Emulator(cfg, link_url="udpin://127.0.0.1:0", clock="realtime", speed=4.0) as emu:
        gcs = await UdpGcs.open(emu.local_address)
        try:
            gcs.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            hb = await gcs.recv("HEARTBEAT", timeout_s=20.0)
            assert hb is not None and emu.time_s >= 2.0
            assert emu.counters()["downlink.outage_dropped"] > 0
        finally:
            gcs.close()


def test_control_loop_traffic_meets_the_same_faults_whatever_other_traffic_goes_by():
    from sim_bridge.fault_injection import LOOP, OTHER

    f = DirectionFaults(drop_probability=0.3, jitter_s=0.01, duplicate_probability=0.1)
    quiet, busy = FaultInjector(f, 3, UPLINK), FaultInjector(f, 3, UPLINK)
    loop_quiet, loop_busy = [], []
    for i, p in enumerate(PACKETS[:500]):
        loop_quiet.append(quiet(p, LOOP))
        for _ in range(i % 3):  # heartbeats and commands in between, as many as the wall clock made
            busy(b"other", OTHER)
        loop_busy.append(busy(p, LOOP))
    assert loop_quiet == loop_busy
    assert sum(1 for o in loop_quiet if not o) > 100
