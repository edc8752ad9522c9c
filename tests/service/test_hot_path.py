"""The fused step of the hot case (``offboard.service.hot_path``) against the service's Python path.

The stream is the pinned one of ``test_step_pinned`` (tilt and thrust saturate part of the time, the twist in body
axes every third sample), packed as the vehicle sends it; the Python path is decode → sample → control step →
SET_ATTITUDE_TARGET's encoder, as the service runs it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import replace

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from offboard.link.codec import decode_fast, encode, encode_set_attitude_target, new_codec
from offboard.service import hot_path
from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
from offboard.service.hot_path import AttitudeHotPath, peek_time_s
from offboard.service.phases import Phase
from offboard.service.runner import build_service
from offboard.service.state import sample_from_odometry
from offboard.service.step import attitude_target_fields, control_step
from tests.service.conftest import new_service, quick_config, run
from tests.service.fake_vehicle import FakePx4
from tests.service.test_service_behaviour import _fly_to_the_end
from tests.service.test_step_pinned import N_STEPS, _odometry


@pytest.fixture(scope="module")
def service():
    return build_service(load_service_config(DEFAULT_SERVICE_CONFIG), None, say=lambda _: None)


def _python_path(cfg, controller, mav, frame: bytes, learning: bool) -> bytes:
    s = sample_from_odometry(decode_fast(frame), 0.0)
    assert s is not None
    out = control_step(Phase.TRAJECTORY, cfg, s, controller, airborne=True, learning=learning)
    return encode_set_attitude_target(mav, *attitude_target_fields(out.setpoint, s.t_s, cfg.target_system,
                                                                   cfg.target_component))


def _fused_or_python(cfg, hot, controller, mav, frame: bytes, learning: bool) -> bytes:
    """What the service sends: the fused step's frame, or the Python path's when it declines."""
    controller.freeze_learning = not learning
    t_s = peek_time_s(frame)
    answer = hot.run(cfg, controller, frame, t_s, cfg.target_component, mav.seq)
    if answer is None:
        return _python_path(cfg, controller, mav, frame, learning)
    mav.seq = (mav.seq + 1) % 256
    controller.finish_compiled_update(t_s)
    return answer[0]


def _pair(service):
    cfg = service.cfg
    ref = service.reference_template
    python, fused = service.make_controller(), service.make_controller()
    python.set_reference(ref)
    fused.set_reference(ref)
    return cfg, ref, python, fused


def test_the_fused_step_sends_the_python_paths_frames_byte_for_byte(service):
    cfg, ref, python, fused = _pair(service)
    vehicle = new_codec(cfg.target_system, cfg.target_component, None)
    mav_python, mav_fused = (new_codec(cfg.system_id, cfg.component_id, None) for _ in range(2))
    hot = AttitudeHotPath(cfg.system_id, cfg.component_id)
    for k in range(N_STEPS):
        frame = encode(vehicle, _odometry(k, ref))
        learning = k % 40 < 30
        if k == N_STEPS // 2:  # the mission applies the vehicle's parameters: the limits follow
            cfg = replace(cfg, vehicle=replace(cfg.vehicle, hover_thrust=0.6), thrust_at_current_tilt=True,
                          feedforward_rates=not cfg.feedforward_rates)
        expected = _python_path(cfg, python, mav_python, frame, learning)
        assert _fused_or_python(cfg, hot, fused, mav_fused, frame, learning) == expected, f"step {k}"
    # both paths were taken: the stream saturates part of the time
    assert hot.answered > N_STEPS // 3 and hot.declined > N_STEPS // 10
    assert np.array_equal(python._work, fused._work)  # the law's whole state, learned weights included


def test_the_fused_step_flies_the_frozen_law_as_the_python_path():
    frozen = build_service(load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(controller="nab-frozen"), None,
                           say=lambda _: None)
    cfg, ref, python, fused = _pair(frozen)
    vehicle = new_codec(cfg.target_system, cfg.target_component, None)
    mav_python, mav_fused = (new_codec(cfg.system_id, cfg.component_id, None) for _ in range(2))
    hot = AttitudeHotPath(cfg.system_id, cfg.component_id)
    for k in range(40):
        frame = encode(vehicle, _odometry(k, ref))
        assert (_fused_or_python(cfg, hot, fused, mav_fused, frame, True)
                == _python_path(cfg, python, mav_python, frame, True)), f"step {k}"
    assert hot.answered > 0


def _odometry_at_rest(t_us: int, **changes: object) -> mavlink2.MAVLink_odometry_message:
    nan21 = [math.nan] * 21
    fields = dict(time_usec=t_us, frame_id=mavlink2.MAV_FRAME_LOCAL_NED, child_frame_id=mavlink2.MAV_FRAME_LOCAL_NED,
                  x=0.0, y=0.0, z=-1.0, q=[1.0, 0.0, 0.0, 0.0], vx=0.0, vy=0.0, vz=0.0, rollspeed=0.0,
                  pitchspeed=0.0, yawspeed=0.0, pose_covariance=nan21, velocity_covariance=nan21, reset_counter=0,
                  estimator_type=0, quality=100)
    fields.update(changes)
    return mavlink2.MAVLink_odometry_message(**fields)


def _engaged(service):
    """A fused step on a law that has made its first update (at rest, on the hover reference)."""
    from offboard.references import hover

    cfg = service.cfg
    controller = service.make_controller()
    controller.set_reference(hover(np.array([0.0, 0.0, 1.0])))
    vehicle = new_codec(cfg.target_system, cfg.target_component, None)
    frame = encode(vehicle, _odometry_at_rest(1_000_000))
    controller.update(1.0, sample_from_odometry(decode_fast(frame), 0.0).paper_state)
    return cfg, controller, vehicle, AttitudeHotPath(cfg.system_id, cfg.component_id)


def _declines(cfg, hot, controller, frame: bytes, t_s: float, component: int) -> int:
    before = controller._work.copy()
    assert hot.run(cfg, controller, frame, t_s, component, 0) is None
    assert np.array_equal(controller._work, before)  # nothing changed: the Python path starts from the same law
    return hot.last_status


def test_the_fused_step_answers_an_odometry_at_rest(service):
    cfg, controller, vehicle, hot = _engaged(service)
    frame = encode(vehicle, _odometry_at_rest(1_004_000))
    assert hot.run(cfg, controller, frame, peek_time_s(frame), cfg.target_component, 0) is not None


@pytest.mark.parametrize("field, value", [("x", math.nan), ("vz", math.inf), ("q", [0.1, 0.0, 0.0, 0.0])])
def test_a_non_finite_or_degenerate_state_falls_back_unchanged(service, field, value):
    cfg, controller, vehicle, hot = _engaged(service)
    frame = encode(vehicle, _odometry_at_rest(1_004_000, **{field: value}))
    assert _declines(cfg, hot, controller, frame, peek_time_s(frame), cfg.target_component) == hot_path.STATE_INVALID


def test_a_frame_it_does_not_handle_falls_back_unchanged(service):
    cfg, controller, vehicle, hot = _engaged(service)
    good = encode(vehicle, _odometry_at_rest(1_004_000))
    t_s = peek_time_s(good)
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    assert _declines(cfg, hot, controller, bad_crc, t_s, cfg.target_component) == hot_path.FRAME_NOT_HANDLED
    signed = good[:2] + bytes([mavlink2.MAVLINK_IFLAG_SIGNED]) + good[3:]
    assert _declines(cfg, hot, controller, signed, t_s, cfg.target_component) == hot_path.FRAME_NOT_HANDLED
    heartbeat = encode(vehicle, mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    assert _declines(cfg, hot, controller, heartbeat, t_s, cfg.target_component) == hot_path.FRAME_NOT_HANDLED
    assert _declines(cfg, hot, controller, good, t_s, cfg.target_component + 1) == hot_path.OTHER_SENDER
    global_frame = encode(vehicle, _odometry_at_rest(1_004_000, frame_id=mavlink2.MAV_FRAME_GLOBAL))
    assert _declines(cfg, hot, controller, global_frame, t_s, cfg.target_component) == hot_path.POSE_FRAME


def test_a_saturated_setpoint_falls_back_unchanged(service):
    cfg, controller, vehicle, hot = _engaged(service)
    frame = encode(vehicle, _odometry_at_rest(1_004_000, x=60.0))  # 60 m off: the tilt saturates
    assert _declines(cfg, hot, controller, frame, peek_time_s(frame), cfg.target_component) == hot_path.SATURATED


def test_in_flight_the_fused_step_answers_the_laws_samples_and_every_step_is_recorded(make_controller, tmp_path):
    service = new_service(quick_config(), make_controller, tmp_path)
    fake = FakePx4()
    result = run(_fly_to_the_end(service, fake))
    assert result.ok, result.message
    hot = service.hot_path
    assert hot is not None and hot.answered > service.law_setpoints_sent // 2
    assert all(sp.get_type() == "SET_ATTITUDE_TARGET" for sp in fake.setpoints)
    # every step, fused or not, has its CSV row; the tlog holds what was received and sent, in order
    rows = list(csv.DictReader((tmp_path / "controller.csv").open()))
    assert len(rows) == service.stats.steps
    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    kinds = []
    while (m := log.recv_match()) is not None:
        kinds.append(m.get_type())
    answers = [i for i, k in enumerate(kinds) if k == "SET_ATTITUDE_TARGET"]
    assert len(answers) >= hot.answered and all(kinds[i - 1] == "ODOMETRY" for i in answers[-hot.answered:])
