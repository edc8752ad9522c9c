"""Bounded property tests of every input path: bytes at the socket's entry point of a live
service and a live emulator. Zero crashes, nothing non-finite reaches the controller or the plant, and every
input decodes or is counted. The longer campaign is ``python bench/fuzz_campaign.py``."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from offboard.config import load_config
from offboard.configtools import REPO_ROOT
from offboard.service.runner import controller_factory
from tests.reliability.hostile import (
    KINDS,
    EmulatorTarget,
    ServiceTarget,
    encode,
    frame_v2,
    hostile_input,
)

EXAMPLES = 150


@pytest.fixture(scope="module")
def service():
    target = ServiceTarget(controller_factory(load_config(REPO_ROOT / "configs" / "paper.yaml")))
    yield target
    target.close()


@pytest.fixture(scope="module")
def emulator():
    target = EmulatorTarget()
    yield target
    target.close()


def _assert_clean(verdict) -> None:
    assert not verdict.crashed, verdict.crashed
    assert not verdict.non_finite, verdict.non_finite
    assert verdict.uncounted == 0, "an input was neither decoded nor counted as a rejection"


@settings(max_examples=EXAMPLES)
@given(data=st.binary(min_size=1, max_size=512))
def test_service_survives_random_bytes(service, data: bytes) -> None:
    _assert_clean(service.check(data))
    _assert_clean(service.check(service.good_odometry()))  # and still flies on the next good sample


@settings(max_examples=EXAMPLES)
@given(kind=st.sampled_from(KINDS), seed=st.integers(0, 2**32 - 1))
def test_service_survives_hostile_frames(service, kind: str, seed: int) -> None:
    rng = random.Random(seed)
    _assert_clean(service.check(hostile_input(kind, rng, service.vehicle, service.t_usec + 5000)))
    _assert_clean(service.check(service.good_odometry()))


@settings(max_examples=EXAMPLES)
@given(data=st.binary(min_size=1, max_size=512))
def test_emulator_survives_random_bytes(emulator, data: bytes) -> None:
    _assert_clean(emulator.check(data))


@settings(max_examples=EXAMPLES)
@given(kind=st.sampled_from(KINDS), seed=st.integers(0, 2**32 - 1))
def test_emulator_survives_hostile_frames(emulator, kind: str, seed: int) -> None:
    _assert_clean(emulator.check(hostile_input(kind, random.Random(seed), (1, 191), 0)))


_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38, -3.4e38]) | st.floats(width=32)


@settings(max_examples=EXAMPLES)
@given(values=st.lists(_FLOATS, min_size=13, max_size=13), bad=st.integers(0, 12))
def test_service_counts_odometry_with_a_non_finite_field_and_never_steps_on_it(service, values, bad) -> None:
    values[bad] = math.nan
    p, q, v, w = values[0:3], values[3:7], values[7:10], values[10:13]
    msg = mav.MAVLink_odometry_message(service.t_usec + 5000, 1, 1, *p, q, *v, *w, [math.nan] * 21,
                                       [math.nan] * 21, 0, 0, 0)
    before = service.service.stats.invalid_samples
    calls = sum(c.calls for c in service.checking)
    _assert_clean(service.check(encode(msg, *service.vehicle)))
    assert service.service.stats.invalid_samples == before + 1
    assert sum(c.calls for c in service.checking) == calls


@settings(max_examples=EXAMPLES)
@given(values=st.lists(_FLOATS, min_size=4, max_size=4), bad=st.integers(0, 3))
def test_emulator_counts_a_non_finite_setpoint_and_never_applies_it(emulator, values, bad) -> None:
    values[bad] = math.nan
    sp = mav.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [*values, 0, 0, 0, 0])
    before = emulator.emu.vehicle.counters["rx_bad_setpoint"]
    _assert_clean(emulator.check(encode(sp, 1, 191)))
    assert emulator.emu.vehicle.counters["rx_bad_setpoint"] == before + 1


def test_each_rejection_lands_in_its_counter(service) -> None:
    st_ = service.link.stats
    good = service.good_odometry()
    before = dict(vars(st_))
    service.check(good[:20])                                                    # truncated
    service.check(good[:-1] + bytes([good[-1] ^ 0xFF]))                        # bad CRC
    service.check(frame_v2(0xABCDE, b"\x01\x02", 0, *service.vehicle))        # unknown id, valid CRC
    service.check(b"\x00\x11\x22\x33")                                         # garbage
    after = vars(st_)
    assert after["rx_bad_frames"] - before["rx_bad_frames"] >= 2  # the truncated frame and the garbage run
    assert after["rx_bad_crc"] == before["rx_bad_crc"] + 1
    assert after["rx_unknown_id"] == before["rx_unknown_id"] + 1
    assert after["rx_garbage_bytes"] - before["rx_garbage_bytes"] >= 4


def test_mavlink1_frames_are_decoded_without_signing(service) -> None:
    beats = service.service.heartbeats
    hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 217, 6 << 16,
                                       mav.MAV_STATE_ACTIVE, 3)
    v1 = encode(hb, *service.vehicle, mavlink1=True)
    assert v1[0] == 0xFE
    _assert_clean(service.check(v1))
    assert service.service.heartbeats == beats + 1
