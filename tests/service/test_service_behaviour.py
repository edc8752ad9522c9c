"""The service against a scripted PX4 peer over loopback UDP: discovery, filtering, handshake, failsafes."""

from __future__ import annotations

import asyncio
import csv
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from offboard.frames import euler_zyx_from_quat
from offboard.service.logs import CSV_COLUMNS
from offboard.service.service import Phase

from .conftest import new_service, quick_config, run, until
from .fake_vehicle import HOLD, OFFBOARD, FakePx4


async def _started(service, *fakes: FakePx4):
    await service.open("udpin://127.0.0.1:0")
    port = service.link.local_address[1]
    for f in fakes:
        await f.start(port)
    return port


async def _fly_to_the_end(service, fake: FakePx4):
    """Open the service on the fake vehicle, fly the whole mission, close both; the mission's result."""
    await _started(service, fake)
    result = await service.fly()
    await service.close()
    await fake.stop()
    return result


def _mode_commands(fake: FakePx4) -> list[int]:
    return [(int(p[1]) << 16) | (int(p[2]) << 24) for c, p in fake.commands if c == mavlink2.MAV_CMD_DO_SET_MODE]


async def _fly_with(service, fake: FakePx4, during):
    """Fly the mission; once the trajectory has started, ``await during()`` (what the vehicle does to the
    flight); close both; the mission's result."""
    await _started(service, fake)
    task = asyncio.get_running_loop().create_task(service.fly())
    assert await until(lambda: service.phase == Phase.TRAJECTORY)
    await during()
    result = await task
    await service.close()
    await fake.stop()
    return result


def test_flight_discovers_px4_requests_odometry_and_ends_in_hold(make_controller, tmp_path: Path) -> None:
    messages: list[str] = []
    service = new_service(quick_config(), make_controller, tmp_path, messages)
    fake = FakePx4()

    result = run(_fly_to_the_end(service, fake))
    assert result.ok, result.message
    assert service.flavor.name == "PX4" and service.vehicle_component == 1
    odometry = [v for mid, v in fake.interval_history if mid == mavlink2.MAVLINK_MSG_ID_ODOMETRY]
    assert odometry[0] == pytest.approx(1e4)
    # on exit every stream the service changed is back at the autopilot's default (interval 0)
    assert fake.intervals and all(v == 0.0 for v in fake.intervals.values())
    assert fake.armed and fake.mode == HOLD
    assert _mode_commands(fake) == [OFFBOARD, HOLD]
    hb = fake.heartbeats_from_service[0]
    assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER and hb.get_srcComponent() == 191
    assert all(sp.get_type() == "SET_ATTITUDE_TARGET" for sp in fake.setpoints)
    # logs: the CSV has the documented columns and rows of every phase; the tlog reads back in pymavlink
    rows = list(csv.DictReader((tmp_path / "controller.csv").open()))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert {"prestream", "trajectory", "hold"} <= {r["phase"] for r in rows}
    traj = [r for r in rows if r["phase"] == "trajectory"]
    assert float(traj[-1]["x_ref_m"]) > 0.4  # the reference moved toward the end point
    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    types = set()
    while (m := log.recv_match()) is not None:
        types.add(m.get_type())
    assert {"HEARTBEAT", "ODOMETRY", "SET_ATTITUDE_TARGET", "COMMAND_LONG", "COMMAND_ACK"} <= types
    assert result.metrics["rms_x_m"] > 0.0 and "latency_us_p50" in result.metrics["loop"]


def test_setpoints_stream_before_offboard_is_requested(make_controller) -> None:
    service = new_service(quick_config(), make_controller)
    fake = FakePx4()
    seen_at_request: list[int] = []
    original = fake._on_message

    def spy(msg, link):
        if msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG and msg.command == mavlink2.MAV_CMD_DO_SET_MODE:
            seen_at_request.append(len(fake.setpoints))
        original(msg, link)

    fake._on_message = spy

    async def main():
        await _started(service, fake)
        fake.link.set_on_message(spy)
        result = await service.fly()
        await service.close()
        await fake.stop()
        return result

    assert run(main()).ok
    assert seen_at_request[0] >= 15  # 0.2 s of vehicle time at 100 Hz, at least


def test_offboard_switch_refused_is_retried_with_a_clear_message(make_controller) -> None:
    messages: list[str] = []
    service = new_service(quick_config(), make_controller, None, messages)
    fake = FakePx4()
    fake.refuse_offboard = 2

    async def main():
        await _started(service, fake)
        result = await service.fly()
        await service.close()
        await fake.stop()
        return result

    assert run(main()).ok
    refusals = [m for m in messages if "OFFBOARD refused (TEMPORARILY_REJECTED" in m]
    assert len(refusals) == 2 and "retrying" in refusals[0]
    assert _mode_commands(fake)[:3] == [OFFBOARD, OFFBOARD, OFFBOARD]


def test_offboard_refused_every_time_fails_cleanly(make_controller) -> None:
    service = new_service(quick_config(offboard_retries=2), make_controller)
    fake = FakePx4()
    fake.refuse_offboard = 10

    result = run(_fly_to_the_end(service, fake))
    assert not result.ok and "OFFBOARD refused 2 times" in result.message


def test_an_offboard_refusal_quotes_the_vehicle_message_sent_with_it_not_an_older_one(make_controller) -> None:
    def refused(refusal_text: str) -> str:
        service = new_service(quick_config(offboard_retries=2), make_controller)
        fake = FakePx4()
        fake.refuse_offboard = 10
        fake.refusal_text = refusal_text

        async def main():
            await _started(service, fake)
            fake.text("Takeoff detected")  # long before the request, about something else
            assert await until(lambda: service.last_text == "Takeoff detected")
            result = await service.fly()
            await service.close()
            await fake.stop()
            return result

        result = run(main())
        assert not result.ok
        return result.message

    assert refused("") == "OFFBOARD refused 2 times; is the setpoint stream reaching the vehicle?"
    assert refused("Offboard not available: no setpoints") == (
        "OFFBOARD refused 2 times (last vehicle message: Offboard not available: no setpoints); is the setpoint "
        "stream reaching the vehicle?")


def test_other_systems_are_ignored_and_counted(make_controller) -> None:
    service = new_service(quick_config(), make_controller)
    ours, other = FakePx4(system_id=1), FakePx4(system_id=2)
    other.position_ned = np.array([50.0, 50.0, -50.0])

    async def main():
        await _started(service, ours, other)
        assert await until(lambda: service.ignored_other_system > 20 and service.last_sample is not None)
        await service.close()
        await ours.stop()
        await other.stop()

    run(main())
    assert service.flavor is not None
    np.testing.assert_allclose(service.last_sample.position_m,  # the paper frame: north, east, up
                               [ours.position_ned[0], ours.position_ned[1], -ours.position_ned[2]])
    assert other.setpoints == []


def test_stale_state_holds_level_hover_then_commands_hold(make_controller) -> None:
    messages: list[str] = []
    cfg = quick_config(resume_after_loss=False)
    service = new_service(cfg, make_controller, None, messages)
    fake = FakePx4()

    async def main():
        await _started(service, fake)
        task = asyncio.get_running_loop().create_task(service.fly())
        assert await until(lambda: service.phase == Phase.TRAJECTORY)
        stale_before = service.stats.stale_events  # a busy machine may have stalled the stream once already
        fake.publish = False
        n = len(fake.setpoints)
        assert await until(lambda: HOLD in _mode_commands(fake))
        hover = fake.setpoints[n + 2:]
        result = await task
        await service.close()
        await fake.stop()
        return result, hover, stale_before

    result, hover, stale_before = run(main())
    assert len(hover) >= 3
    for sp in hover:
        roll, pitch, _ = euler_zyx_from_quat(np.array(sp.q))
        assert abs(roll) < 1e-6 and abs(pitch) < 1e-6 and sp.thrust == pytest.approx(0.5)
    assert service.stats.stale_events == stale_before + 1 and service.stats.failsafe_setpoints >= 3
    assert any("state lost" in m for m in messages) and any("commanding hold" in m for m in messages)
    assert not result.ok and fake.mode == HOLD


def test_nan_state_is_counted_and_answered_with_level_hover(make_controller) -> None:
    service = new_service(quick_config(), make_controller)
    fake = FakePx4()

    async def main():
        await _started(service, fake)
        task = asyncio.get_running_loop().create_task(service.fly())
        assert await until(lambda: service.phase == Phase.TRAJECTORY)
        fake.nan_state = True
        n = len(fake.setpoints)
        assert await until(lambda: len(fake.setpoints) > n + 5)
        frozen = not service.learning_allowed()
        fake.nan_state = False
        result = await task
        await service.close()
        await fake.stop()
        return result, frozen, fake.setpoints[n + 1:n + 5]

    result, frozen, during = run(main())
    assert service.stats.invalid_samples > 0 and frozen
    assert all(sp.thrust == pytest.approx(0.5) for sp in during)
    assert result.ok  # state came back within failsafe_after_s... or the vehicle was resumed


def test_cancel_leaves_vehicle_in_hold_acknowledged(make_controller) -> None:
    messages: list[str] = []
    service = new_service(quick_config(), make_controller, None, messages)
    fake = FakePx4()

    async def main():
        await _started(service, fake)
        task = asyncio.get_running_loop().create_task(service.fly())
        assert await until(lambda: service.phase == Phase.TRAJECTORY)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        await service.close()
        await fake.stop()

    run(main())
    assert fake.mode == HOLD and _mode_commands(fake)[-1] == HOLD
    assert any("stopped by the user: vehicle left in AUTO.LOITER (acknowledged)" in m for m in messages)
    assert not any("failsafe" in m for m in messages)  # the user's stop is not reported as a failsafe


def test_no_autopilot_is_a_clear_timeout(make_controller) -> None:
    service = new_service(quick_config(discovery_timeout_s=0.5), make_controller)

    async def main():
        await service.open("udpin://127.0.0.1:0")
        result = await service.fly()
        await service.close()
        return result

    result = run(main())
    assert not result.ok and "PX4 or ArduPilot heartbeat from system 1" in result.message


class _FailingLaw:
    """The real law, until ``fail_after_s`` of trajectory time: then a degenerate demand on every update."""

    def __init__(self, inner, fail_after_s: float) -> None:
        self.inner, self.fail_after_s, self.t0 = inner, fail_after_s, None
        self.freeze_learning = False

    def set_reference(self, ref) -> None:
        self.inner.set_reference(ref)

    def restart(self) -> None:
        self.inner.restart()

    def update(self, t_s, state):
        self.t0 = t_s if self.t0 is None else self.t0
        self.inner.freeze_learning = self.freeze_learning
        if t_s - self.t0 > self.fail_after_s:
            raise ValueError("desired force has no upward component")
        return self.inner.update(t_s, state)


def test_lasting_law_failure_holds_level_then_commands_hold(make_controller) -> None:
    messages: list[str] = []
    cfg = quick_config(max_resumes=0, failsafe_after_s=0.3)
    service = new_service(cfg, lambda: _FailingLaw(make_controller(), 0.2), None, messages)
    fake = FakePx4()

    result = run(_fly_to_the_end(service, fake))
    assert not result.ok and "after 0 resumptions" in result.message
    assert fake.mode == HOLD and _mode_commands(fake) == [OFFBOARD, HOLD]
    assert any("no usable command from the law for 0.3 s: commanding hold" in m for m in messages)
    assert service.stats.invalid_commands > 10 and service.stats.failsafe_setpoints > 10


class _RecordingLaw:
    """The real law; records restarts and the body-rate feed-forward of every command."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.freeze_learning = False
        self.restarts = 0
        self.rates: list[np.ndarray] = []

    def set_reference(self, ref) -> None:
        self.inner.set_reference(ref)

    def restart(self) -> None:
        self.restarts += 1
        self.inner.restart()

    def set_output_saturation(self, force_axes=None, torque_axes=None) -> None:
        self.inner.set_output_saturation(force_axes, torque_axes)

    def set_integral_force(self, force_paper_n) -> None:
        self.inner.set_integral_force(force_paper_n)

    def update(self, t_s, state):
        self.inner.freeze_learning = self.freeze_learning
        cmd = self.inner.update(t_s, state)
        self.rates.append(np.array(cmd.body_rates_desired_frd_rad_s, dtype=np.float32))
        return cmd


def test_time_gap_restarts_the_same_law_keeping_it_instead_of_a_fresh_one(make_controller) -> None:
    made: list[_RecordingLaw] = []

    def make():
        made.append(_RecordingLaw(make_controller()))
        return made[-1]

    messages: list[str] = []
    cfg = quick_config(hold_s=0.5, max_state_age_s=0.15, failsafe_after_s=2.0)
    service = new_service(cfg, make, None, messages)
    fake = FakePx4()

    async def main():
        await _started(service, fake)
        task = asyncio.get_running_loop().create_task(service.fly())
        assert await until(lambda: service.phase == Phase.TRAJECTORY)
        await asyncio.sleep(0.2)
        flying, n_made = service.controller, len(made)
        restarts_before = flying.restarts  # the engagement's (the law starts afresh once OFFBOARD is on)
        fake.publish = False  # the vehicle's clock runs on while no state arrives: a gap in vehicle time
        await asyncio.sleep(0.4)
        fake.publish = True
        assert await until(lambda: service.stats.time_gaps >= 1)
        result = await task
        await service.close()
        await fake.stop()
        return result, flying, n_made, restarts_before

    result, flying, n_made, restarts_before = run(main())
    assert result.ok, result.message
    assert service.stats.time_gaps >= 1 and any("law restarts on the same reference" in m for m in messages)
    assert service.controller is flying and len(made) == n_made  # restarted, not replaced
    assert flying.restarts - restarts_before == service.stats.time_gaps


@pytest.mark.parametrize("feedforward", [True, False])
def test_feedforward_switch_sends_the_laws_body_rates_without_the_rate_ignore_bits(make_controller,
                                                                                  feedforward: bool) -> None:
    laws: list[_RecordingLaw] = []

    def make():
        laws.append(_RecordingLaw(make_controller()))
        return laws[-1]

    service = new_service(quick_config(feedforward_rates=feedforward, hold_s=0.5), make)
    fake = FakePx4()

    result = run(_fly_to_the_end(service, fake))
    assert result.ok, result.message
    law_rates = {tuple(r) for law in laws for r in law.rates}
    moving = [r for r in law_rates if max(abs(x) for x in r) > 1e-6]
    assert moving  # the law asked for some rotation along the move
    with_rates = [sp for sp in fake.setpoints if sp.type_mask & 0b111 == 0]
    if not feedforward:
        assert with_rates == [] and all(sp.type_mask == 0b111 for sp in fake.setpoints)
        return
    assert len(with_rates) > 20
    sent = [tuple(np.float32([sp.body_roll_rate, sp.body_pitch_rate, sp.body_yaw_rate])) for sp in with_rates]
    assert all(s in law_rates for s in sent)  # exactly the law's feed-forward, in FRD
    assert any(max(abs(x) for x in s) > 1e-6 for s in sent)


def test_mode_switch_without_ack_succeeds_when_the_heartbeat_shows_the_mode(make_controller) -> None:
    service = new_service(quick_config(command_timeout_s=0.5, command_deadline_s=10.0), make_controller)
    fake = FakePx4()
    fake.drop_mode_acks = True

    result = run(_fly_to_the_end(service, fake))
    assert result.ok, result.message
    assert fake.mode == HOLD and _mode_commands(fake)[0] == OFFBOARD and _mode_commands(fake)[-1] == HOLD


def test_mode_command_is_retried_until_its_total_deadline_then_fails_with_a_clear_message(make_controller) -> None:
    service = new_service(quick_config(command_timeout_s=0.25, command_deadline_s=1.5), make_controller)
    fake = FakePx4()
    fake.ignore_modes = {HOLD}

    result = run(_fly_to_the_end(service, fake))
    assert not result.ok
    assert "no COMMAND_ACK" in result.message and "heartbeat does not show AUTO.LOITER" in result.message
    assert "in 1.5 s" in result.message
    hold_tries = _mode_commands(fake).count(HOLD)
    assert hold_tries >= 2 * 4  # the end action and the exit action, each retried every 0.25 s for 1.5 s
    assert fake.mode == OFFBOARD


def test_rejection_counters_are_reported_in_a_status_line_and_a_statustext(make_controller) -> None:
    import socket

    messages: list[str] = []
    service = new_service(quick_config(status_period_s=0.2, hold_s=1.0), make_controller, None, messages)
    fake = FakePx4()

    async def main():
        port = await _started(service, fake)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(3):  # a frame with a bad CRC each, and a heartbeat of another system
                frame = bytearray(mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(
                    mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)))
                frame[-1] ^= 0xFF
                s.sendto(bytes(frame), ("127.0.0.1", port))
                s.sendto(mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(
                    mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)), ("127.0.0.1", port))
        result = await service.fly()
        await service.close()
        await fake.stop()
        return result

    result = run(main())
    assert result.ok, result.message
    r = service.rejections()
    assert r["bad_crc"] == 3 and r["other_system"] == 3
    status = [m for m in messages if m.startswith("status: ")]
    assert len(status) >= 3
    counts = status[-1].split(": ", 1)[1].split()  # only the counts that are not zero
    assert "bad_crc=3" in counts and f"other_system={r['other_system']}" in counts
    assert all(not c.endswith("=0") for c in counts), status[-1]
    assert f"rejected {sum(r.values())}:" in status[-1]  # the last line is written at close, with the totals
    texts = [t for t in fake.texts_from_service if t.startswith("offb rej ")]
    assert texts and all(len(t) <= 50 for t in texts)
    assert " crc3 " in texts[-1] and " sys3 " in texts[-1] and int(texts[-1].split()[2]) >= 6


def test_reengaging_offboard_abandons_a_failsafe_command_still_being_retried(make_controller) -> None:
    from .fake_vehicle import POSCTL

    messages: list[str] = []
    cfg = quick_config(command_timeout_s=0.2, command_deadline_s=30.0, failsafe_after_s=0.2, hold_s=0.3)
    service = new_service(cfg, make_controller, None, messages)
    fake = FakePx4()

    def offboard_requests() -> int:
        return _mode_commands(fake).count(OFFBOARD)

    async def main():
        await _started(service, fake)
        task = asyncio.get_running_loop().create_task(service.fly())
        assert await until(lambda: service.phase == Phase.TRAJECTORY)
        fake.ignore_modes = {HOLD}  # the failsafe's Hold is lost, again and again
        fake.publish = False
        assert await until(lambda: HOLD in _mode_commands(fake))
        fake.mode = POSCTL  # the vehicle's own offboard-loss failsafe
        assert await until(lambda: service.phase == Phase.LEFT_OFFBOARD)
        fake.publish = True
        assert await until(lambda: offboard_requests() >= 2 and fake.mode == OFFBOARD)
        holds_at_resume = _mode_commands(fake).count(HOLD)
        fake.ignore_modes = set()  # a Hold sent from now on would be obeyed
        result = await task
        await service.close()
        await fake.stop()
        return result, holds_at_resume

    result, holds_at_resume = run(main())
    assert result.ok, result.message
    assert any("failsafe command abandoned" in m for m in messages)
    assert service.resumes == 1 and offboard_requests() == 2
    assert _mode_commands(fake).count(HOLD) == holds_at_resume + 1  # only the end action after the resumption
    assert fake.mode == HOLD


def test_a_pilot_mode_switch_while_setpoints_flow_is_respected(make_controller) -> None:
    """The vehicle leaves OFFBOARD for Position with fresh state and no failsafe announced: a pilot took it. The
    service does not re-engage, commands no mode, and ends the flight saying so."""
    from .fake_vehicle import POSCTL

    messages: list[str] = []
    service = new_service(quick_config(), make_controller, None, messages)
    fake = FakePx4()

    before: list[int] = []

    async def pilot_switch() -> None:
        before.extend(_mode_commands(fake))
        fake.mode = POSCTL  # the pilot's RC mode switch

    result = run(_fly_with(service, fake, pilot_switch))
    later = _mode_commands(fake)[len(before):]
    assert not result.ok and "a pilot or a ground station switched the vehicle to POSCTL" in result.message
    assert later == [], f"the service sent mode commands to a vehicle a pilot had taken: {later}"
    assert fake.mode == POSCTL


def test_a_loss_of_offboard_announced_by_the_vehicle_is_resumed(make_controller) -> None:
    """The vehicle says its offboard-loss failsafe fired (uplink loss: our state stayed fresh): the flight resumes."""
    from .fake_vehicle import POSCTL

    messages: list[str] = []
    service = new_service(quick_config(), make_controller, None, messages)
    fake = FakePx4()

    async def announced_failsafe() -> None:
        fake.link.send(mavlink2.MAVLink_statustext_message(mavlink2.MAV_SEVERITY_WARNING,
                                                           b"Failsafe activated: no offboard"))
        await asyncio.sleep(0.1)
        fake.mode = POSCTL

    result = run(_fly_with(service, fake, announced_failsafe))
    assert result.ok, result.message
    assert service.resumes == 1 and any("offboard-loss failsafe" in m for m in messages)


def test_vehicle_telemetry_before_its_first_heartbeat_is_not_counted_as_rejected(make_controller) -> None:
    import socket

    service = new_service(quick_config(), make_controller)

    async def main():
        await service.open("udpin://127.0.0.1:0")
        port = service.link.local_address[1]
        vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i in range(5):  # the vehicle's ODOMETRY stream, before any HEARTBEAT of it
                s.sendto(mavlink2.MAVLink_odometry_message(
                    1000 * (i + 1), 1, 8, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    [float("nan")] * 21, [float("nan")] * 21, 0, 0, 0).pack(vehicle), ("127.0.0.1", port))
            # and a component that is not the vehicle's autopilot: that one is ignored and counted
            s.sendto(mavlink2.MAVLink_odometry_message(
                9000, 1, 8, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                [float("nan")] * 21, [float("nan")] * 21, 0, 0, 0).pack(
                    mavlink2.MAVLink(None, srcSystem=1, srcComponent=42)), ("127.0.0.1", port))
        assert await until(lambda: service.before_heartbeat + service.ignored_other_component >= 6, 5.0)
        line = service.status_line()
        await service.close()
        return line

    line = run(main())
    assert service.before_heartbeat == 5
    assert service.rejections()["other_component"] == 1 and "rejected 1:" in line


def test_a_loss_seen_before_the_jump_of_the_vehicle_clock_is_still_an_outage(make_controller) -> None:
    """In lockstep an outage costs vehicle time, not wall time: the heartbeat with the failsafe mode may come
    before the first sample after the outage, which shows the clock's jump. The flight resumes."""
    from .fake_vehicle import POSCTL

    messages: list[str] = []
    # the state may be a second old in wall time: the outage is in vehicle time, and a busy machine may take longer
    # than quick_config's 0.15 s between the last sample and the heartbeat with the failsafe mode
    service = new_service(quick_config(max_state_age_s=1.0), make_controller, None, messages)
    fake = FakePx4()

    async def outage_in_vehicle_time() -> None:
        fake.publish = False
        fake.mode = POSCTL  # the failsafe's mode, seen first
        assert await until(lambda: service.phase == Phase.LEFT_OFFBOARD)
        fake._t0 -= 2.0  # then the vehicle's clock: 2 s later than the last sample
        fake.publish = True

    result = run(_fly_with(service, fake, outage_in_vehicle_time))
    assert result.ok, result.message
    assert service.resumes == 1 and service.stats.stale_events == 0


def test_a_flight_that_ends_far_from_the_end_point_is_not_reported_complete(make_controller) -> None:
    """The fake vehicle never moves: the hold ends 0.71 m from the end point of the 0.5 m move."""
    service = new_service(quick_config(end_tolerance_m=0.2), make_controller)
    fake = FakePx4()
    result = run(_fly_to_the_end(service, fake))
    assert not result.ok and "0.71 m from the end point (mission.end_tolerance_m = 0.2)" in result.message
    assert fake.mode == HOLD  # left in the exit action, acknowledged


def test_a_vehicle_that_disarms_in_flight_ends_the_flight_as_failed(make_controller) -> None:
    """PX4's land detector (or a kill switch) disarms the vehicle mid-trajectory: not a completed flight."""
    service = new_service(quick_config(), make_controller)
    fake = FakePx4()

    async def land_detector_disarms() -> None:
        fake.link.send(mavlink2.MAVLink_statustext_message(mavlink2.MAV_SEVERITY_INFO, b"Disarmed by landing"))
        await asyncio.sleep(0.05)
        fake.armed = False

    result = run(_fly_with(service, fake, land_detector_disarms))
    assert not result.ok and result.message == "the vehicle disarmed during the flight (vehicle says: Disarmed by " \
        "landing)"
