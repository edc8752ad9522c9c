"""Loopback SITL flights under link faults: the shortened flights of ``offboard faults``.

Each scenario flies the rigid-body emulator with the service over real UDP sockets, in lockstep on the vehicle's
own clock (a lost setpoint leaves the last one in force while time goes on; delays are virtual), and checks,
against the emulator's true state: no crash, the flight completes, the position error and the drop below the path
stay within the scenario's stated bound, and the logs parse and reach the fault. Beyond the law's margin (a 300 ms
delay, 95 % loss) the same checks must fail.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from offboard.faults import Outcome, run_scenario, scenarios

pytestmark = pytest.mark.sitl

_BY_NAME = {s.name: s for s in scenarios()}


def _fly(name: str, tmp_path: Path) -> Outcome:
    messages: list[str] = []
    o = run_scenario(_BY_NAME[name], tmp_path, quick=True, say=messages.append)
    detail = f"{o.message}; problems {o.log_problems}; last messages {messages[-8:]}"
    assert not o.crashed, detail
    assert o.logs_complete, detail
    assert o.ok, detail
    assert o.max_error_m <= o.scenario.max_error_m, f"max error {o.max_error_m:.3f} m; {detail}"
    assert o.rms_error_m <= o.scenario.max_rms_m, f"RMS {o.rms_error_m:.4f} m; {detail}"
    assert o.min_altitude_margin_m >= -o.scenario.max_drop_m, f"margin {o.min_altitude_margin_m:.3f} m; {detail}"
    assert o.passed
    return o


def test_a_clean_flight_tracks_within_its_bounds_and_rejects_nothing(tmp_path: Path) -> None:
    o = _fly("clean", tmp_path)
    assert o.rms_error_m <= o.scenario.max_rms_m and o.failsafe_s == 0.0
    assert o.rejected_service == 0 and o.rejected_emulator == 0


@pytest.mark.parametrize("name", ["loss 5% each way", "loss 20% each way", "loss 50% each way"])
def test_packet_loss_each_way_stays_on_path(name: str, tmp_path: Path) -> None:
    o = _fly(name, tmp_path)
    assert o.fault_counters.get("uplink.dropped", 0) > 0 and o.fault_counters.get("downlink.dropped", 0) > 0


def test_delay_20_ms_with_jitter_stays_on_path(tmp_path: Path) -> None:
    o = _fly("delay 20 ms + jitter", tmp_path)
    assert o.fault_counters.get("uplink.delayed", 0) > 0 and o.fault_counters.get("downlink.delayed", 0) > 0


@pytest.mark.parametrize("name", ["delay 100 ms + jitter", "delay 300 ms + jitter", "loss 95% each way"])
def test_beyond_the_margin_the_same_checks_fail_without_a_crash(name: str, tmp_path: Path) -> None:
    # A simulator that hid the delay or the loss (a vehicle that waits for every setpoint) would pass these.
    o = run_scenario(_BY_NAME[name], tmp_path, quick=True)
    assert not o.crashed, o.message
    assert not o.passed and o.as_expected, (o.message, o.max_error_m)
    bound = o.scenario.max_error_m
    assert o.max_error_m > bound or not o.ok, f"max error {o.max_error_m:.3f} m within {bound} m and {o.message}"


def test_duplicated_datagrams_are_ignored_and_the_flight_stays_on_path(tmp_path: Path) -> None:
    o = _fly("duplication 30 %", tmp_path)
    assert o.fault_counters["downlink.duplicated"] > 0
    # duplicated state samples: counted as repeats of the instant last stepped, never stepped twice, not rejected
    assert o.results[-1].metrics["loop"]["repeated_samples"] > 0


def test_reordered_datagrams_stay_on_path(tmp_path: Path) -> None:
    o = _fly("reordering 20 %", tmp_path)
    assert o.fault_counters["uplink.reordered"] > 0 and o.rejected_service > 0  # stale samples dropped


def test_two_second_outage_fails_safe_and_resumes(tmp_path: Path) -> None:
    o = _fly("outage 2 s", tmp_path)
    # 2 s of virtual time without a state sample: the service sends nothing in them (it answers samples), the
    # vehicle's offboard-loss failsafe takes it, and the flight resumes after the outage
    assert o.fault_counters["downlink.outage_dropped"] > 0
    assert o.results[-1].metrics["resumes"] >= 1
    # the vehicle flew its failsafe for part of the outage (after COM_OF_LOSS_T), timed apart from the tracking
    assert 0.0 < o.failsafe_s < 2.0


def test_emulator_restart_mid_flight_is_found_again_and_resumed(tmp_path: Path) -> None:
    o = _fly("emulator restart", tmp_path)
    # the law restarted over the gap: on the same reference (the first new sample came before the heartbeat
    # showing the vehicle's failsafe mode) or on a resumed one (the heartbeat came first)
    m = o.results[-1].metrics
    assert m["loop"]["time_gaps"] + m["resumes"] >= 1


def test_service_restart_mid_flight_resumes_from_hold(tmp_path: Path) -> None:
    o = _fly("service restart", tmp_path)
    assert len(o.results) == 2 and o.results[-1].ok
