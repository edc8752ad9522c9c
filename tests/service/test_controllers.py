"""Every controller through the service: ``offboard run --controller`` (and ``demo --controller``, the
``loop.controller`` / ``loop.gains`` keys) against the in-process lockstep emulator, checked on what the vehicle did
(its true track, the setpoint messages its .tlog received)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from pymavlink.dialects.v20 import common as mav

from offboard.references import hover
from offboard.service.config import ServiceConfig
from offboard.service.phases import Phase
from offboard.service.position_target import HOLD_MASK, TRACK_MASK, PositionTargetSetpoint, PositionTargetStreamer
from offboard.service.runner import controller_factory
from offboard.service.state import make_sample
from offboard.service.step import control_step, hover_setpoint, prestream_setpoint, setpoint_message, warm_up
from sim_bridge.px4 import Mode
from tests.cli.conftest import FLIGHT_TIMEOUT_S, offboard, one_line_error
from tests.service.emulated_run import CLI_DATA, fly

pytestmark = pytest.mark.sitl

HERE = Path(__file__).resolve().parent
MISSION = HERE / "data" / "little_square.yaml"  # climb to 1.5 m, a 1.5 m square, 16 s
SOFT_GAINS = {"controllers": {"se3": {"gains": {"k_x_1_s2": [0.6, 0.6, 1.0], "k_v_1_s": [1.2, 1.2, 1.6]}}}}


def _metrics(tmp_path: Path) -> dict:
    return json.loads((tmp_path / "logs" / "metrics.json").read_text())


def _service_yaml(tmp_path: Path, **loop: object) -> Path:
    cfg = yaml.safe_load((CLI_DATA / "service.yaml").read_text())
    cfg["controller_config"] = str(CLI_DATA / "scenario.yaml")
    cfg["loop"].update(loop)
    path = tmp_path / "service.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_run_controller_se3_integral_flies_the_mission_offboard_with_attitude_targets(tmp_path: Path) -> None:
    f = asyncio.run(fly(tmp_path, "--arm", "--controller", "se3-integral", "--mission", str(MISSION),
                        "--trajectory-start", "config", timeout_s=FLIGHT_TIMEOUT_S))
    assert f.rc == 0, f.out
    assert "output attitude" in f.out and "controller se3-integral (" in f.out and "flight complete" in f.out
    assert Mode.OFFBOARD in f.modes
    kinds = {m.get_type() for m in f.received(tmp_path / "emulator.tlog")}
    assert "SET_ATTITUDE_TARGET" in kinds and "SET_POSITION_TARGET_LOCAL_NED" not in kinds
    m = _metrics(tmp_path)
    # measured: RMS 3.4-3.8 cm, at most 6-10 cm (the square at 1.5 m)
    print(f"se3-integral: RMS {m['rms_norm_m'] * 100:.2f} cm, max {m['max_error_m'] * 100:.2f} cm")
    assert m["rms_norm_m"] < 0.12 and m["max_error_m"] < 0.3
    assert max(f.up_m) == pytest.approx(1.5, abs=0.15) and max(f.north_m) == pytest.approx(1.5, abs=0.15)


def test_run_controller_px4_position_streams_the_reference_as_position_targets(tmp_path: Path) -> None:
    f = asyncio.run(fly(tmp_path, "--arm", "--controller", "px4-position", "--mission", str(MISSION),
                        "--trajectory-start", "config", timeout_s=FLIGHT_TIMEOUT_S))
    assert f.rc == 0, f.out
    assert "position targets" in f.out and "controller px4-position (" in f.out and "flight complete" in f.out
    assert Mode.OFFBOARD in f.modes
    received = f.received(tmp_path / "emulator.tlog")
    assert not [m for m in received if m.get_type() in ("SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET")]
    targets = [m for m in received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert targets and all(m.coordinate_frame == mav.MAV_FRAME_LOCAL_NED for m in targets)
    # before OFFBOARD: where the vehicle is (on the ground), no velocity: the prestream (acceleration ignored), then
    # the engagement's hover where it is; then the reference with every field
    i_mode = next(i for i, m in enumerate(received) if m.get_type() == "COMMAND_LONG"
                  and m.command == mav.MAV_CMD_DO_SET_MODE and int(m.param2) == 6)
    before = [m for m in received[:i_mode] if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert before[0].type_mask == HOLD_MASK and {m.type_mask for m in before} <= {HOLD_MASK, TRACK_MASK}
    assert all(abs(m.z) < 0.1 and m.vx == m.vy == m.vz == 0.0 for m in before)
    tracking = [m for m in targets if m.type_mask == TRACK_MASK]
    z = np.array([m.z for m in tracking])
    north = np.array([m.x for m in tracking])
    accel = np.array([[m.afx, m.afy, m.afz] for m in tracking])
    speed = np.array([np.hypot(m.vx, m.vy) for m in tracking])
    assert np.min(z) == pytest.approx(-1.5, abs=1e-3) and np.max(north) == pytest.approx(1.5, abs=1e-3)
    assert np.max(speed) > 0.5 and np.max(np.abs(accel)) > 0.3  # velocity and acceleration feed-forward sent
    m = _metrics(tmp_path)
    # measured: RMS 4.7 cm, at most 8.7 cm
    print(f"px4-position: RMS {m['rms_norm_m'] * 100:.2f} cm, max {m['max_error_m'] * 100:.2f} cm")
    assert m["rms_norm_m"] < 0.15 and m["max_error_m"] < 0.3
    assert max(f.up_m) == pytest.approx(1.5, abs=0.15) and max(f.north_m) == pytest.approx(1.5, abs=0.15)


def test_gains_flag_and_loop_keys_choose_the_controller_and_its_gains(tmp_path: Path) -> None:
    gains = tmp_path / "soft.yaml"
    gains.write_text(yaml.safe_dump(SOFT_GAINS))
    rms = {}
    for name, flags, config in (
            ("default", ("--controller", "se3"), CLI_DATA / "service.yaml"),
            ("flag", ("--controller", "se3", "--gains", str(gains)), CLI_DATA / "service.yaml"),
            ("keys", (), _service_yaml(tmp_path, controller="se3", gains=str(gains)))):
        d = tmp_path / name
        d.mkdir()
        f = asyncio.run(fly(d, "--arm", "--mission", str(MISSION), "--trajectory-start", "config", *flags,
                            config=config, timeout_s=FLIGHT_TIMEOUT_S))
        assert f.rc == 0 and "controller se3 (" in f.out and "output attitude" in f.out, f.out
        assert (f", gains {gains})" in f.out) == (name != "default")
        rms[name] = _metrics(d)["rms_norm_m"]
    print({k: f"{v * 100:.2f} cm" for k, v in rms.items()})
    # soft gains track worse than the defaults, whether from the flag or from the file's keys
    assert rms["flag"] > 1.5 * rms["default"] and rms["keys"] > 1.5 * rms["default"]
    assert rms["keys"] == pytest.approx(rms["flag"], rel=0.2)


def test_demo_controller_px4_position_flies_position_targets(tmp_path: Path) -> None:
    r = offboard("demo", "--controller", "px4-position", "--mission", MISSION, "--no-figures", "--out", tmp_path,
                 timeout_s=2 * FLIGHT_TIMEOUT_S)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "controller px4-position, position targets" in r.stdout.splitlines()[0] and "flight complete" in r.stdout
    m = json.loads((tmp_path / "metrics.json").read_text())
    print(f"demo px4-position: RMS {m['rms_norm_m'] * 100:.2f} cm")
    assert m["ok"] and m["rms_norm_m"] < 0.3


@pytest.mark.parametrize(("flags", "words"), [
    (("--controller", "se3", "--gains", "nope.yaml"), "--gains: file not found: nope.yaml"),
    (("--controller", "px4-position", "--gains", str(HERE / "data" / "gains_se3.yaml")),
     "lists no gains for px4-position"),
    (("--controller", "px4-position", "--output", "torque"), "loop.output: px4-position sends position targets"),
    (("--controller", "nab", "--gains", str(HERE / "data" / "gains_se3.yaml")), "lists no gains for nab"),
    (("--controller", "se3", "--mode", "faithful"), "--mode faithful: a mode of the law (nab, nab-frozen)"),
])
def test_run_refuses_a_controller_it_cannot_fly_in_one_line(flags: tuple[str, ...], words: str) -> None:
    err = one_line_error(offboard("run", "--udp-out", "127.0.0.1:9", "--config", CLI_DATA / "service.yaml", *flags))
    assert words in err, err


# ---------------------------------------------------------------------------------------------- the step


def _sample(t_s: float, up_m: float) -> object:
    return make_sample(t_s, 0.0, np.array([1.0, 2.0, -up_m]), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
                       np.zeros(3), "odometry")


def test_px4_position_steps_give_position_targets_in_every_phase() -> None:
    cfg = ServiceConfig(controller="px4-position")
    streamer = PositionTargetStreamer()
    streamer.set_reference(hover(np.array([5.0, 6.0, 7.0]), 0.5))
    s = _sample(1.0, 3.0)
    pre = control_step(Phase.PRESTREAM, cfg, s, streamer, airborne=True, learning=False)
    fly_ = control_step(Phase.TRAJECTORY, cfg, s, streamer, airborne=True, learning=True)
    hold = control_step(Phase.LEFT_OFFBOARD, cfg, s, streamer, airborne=True, learning=False)
    for out in (pre, hold):
        assert isinstance(out.setpoint, PositionTargetSetpoint) and out.setpoint.type_mask == HOLD_MASK
        np.testing.assert_allclose(out.setpoint.position_ned_m, [1.0, 2.0, -3.0])
    sp = fly_.setpoint
    assert isinstance(sp, PositionTargetSetpoint) and sp.type_mask == TRACK_MASK and sp.yaw_rad == pytest.approx(0.5)
    np.testing.assert_allclose(sp.position_ned_m, [5.0, 6.0, -7.0])  # paper (N, E, Up) → NED
    np.testing.assert_allclose(fly_.command.position_error_m, [4.0, 4.0, 4.0])
    msg = setpoint_message(sp, 1.0, 1, 1)
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and (msg.x, msg.y, msg.z) == (5.0, 6.0, -7.0)
    assert isinstance(hover_setpoint(cfg, s), PositionTargetSetpoint)
    assert isinstance(prestream_setpoint(cfg, s, airborne=False), PositionTargetSetpoint)


@pytest.mark.parametrize("name", ["nab-frozen", "se3", "se3-integral", "px4-position"])
def test_every_controller_warms_up_and_restarts_through_the_services_interface(name: str) -> None:
    from offboard.config import load_config

    scenario = load_config(CLI_DATA / "scenario.yaml")
    make = controller_factory(scenario, None, name)
    c = make()
    warm_up(ServiceConfig(controller=name), c)
    c.set_reference(hover(np.array([0.0, 0.0, 1.0])))
    c.restart()  # a vehicle-clock jump: the clock starts afresh, an earlier time is no error
    cmd = c.update(0.0, _sample(0.0, 1.0).paper_state)
    np.testing.assert_allclose(cmd.position_error_m, [-1.0, -2.0, 0.0], atol=1e-12)


def test_the_services_warm_up_loads_the_se3_kernel_before_any_flight() -> None:
    """``python -m offboard.warm`` (and the service's start) warm the SE(3) controller's kernel too: in a fresh
    process, after the service's warm-up, the kernel has its compiled signature without having flown."""
    import subprocess
    import sys

    code = ("from offboard.warm import service_kernels; service_kernels(); "
            "from offboard.baselines.se3 import se3_step; print(len(getattr(se3_step, 'signatures', [None])))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=FLIGHT_TIMEOUT_S)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[-1]) >= 1, r.stdout


@pytest.mark.parametrize("controller", ["se3-integral", "px4-position"])
@pytest.mark.parametrize("event", ["outage 2 s", "emulator restart"])
def test_baselines_fly_through_an_outage_and_a_vehicle_clock_jump_as_the_law(tmp_path: Path, controller: str,
                                                                              event: str) -> None:
    """``offboard faults``' shortened outage and emulator-restart flights with a baseline: it completes within the
    scenario's bounds, resuming after the loss (or restarting over the vehicle's clock jump) as the law does."""
    import dataclasses

    from offboard.faults import run_scenario, scenarios

    sc = dataclasses.replace(next(s for s in scenarios() if s.name == event), controller=controller)
    messages: list[str] = []
    o = run_scenario(sc, tmp_path, quick=True, say=messages.append)
    detail = f"{o.message}; problems {o.log_problems}; last messages {messages[-8:]}"
    print(f"{controller} {event}: max error {o.max_error_m:.3f} m, margin {o.min_altitude_margin_m:+.3f} m")
    assert o.ok and not o.crashed and o.logs_complete, detail
    assert o.max_error_m <= sc.max_error_m and o.min_altitude_margin_m >= -sc.max_drop_m, detail
    m = o.results[-1].metrics
    assert m["resumes"] + m["loop"]["time_gaps"] >= 1, detail
    # it was the baseline that flew: position targets reached the vehicle, or no network ever learned (the law's
    # weights grow from the first second of a trajectory)
    rows = np.genfromtxt(tmp_path / "service1" / "controller.csv", delimiter=",", names=True, dtype=None,
                         encoding="utf-8")
    flown = rows[rows["phase"] == "trajectory"]
    if controller == "px4-position":
        kinds = {m.get_type() for m in _received(tmp_path / "emulator.tlog")}
        assert "SET_POSITION_TARGET_LOCAL_NED" in kinds and "SET_ATTITUDE_TARGET" not in kinds
    else:
        assert len(flown) > 100 and np.all(flown["w1_norm"] == 0.0) and np.all(np.isfinite(flown["u_n"]))


def _received(tlog: Path) -> list:
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match()) is not None:
        if m.get_srcComponent() == 191:
            out.append(m)
    return out


def test_takeover_with_px4_position_prestreams_where_the_airborne_vehicle_is(tmp_path: Path) -> None:
    start_up_m = 3.0
    f = asyncio.run(fly(tmp_path, "--takeover", "--controller", "px4-position", airborne_altitude_m=start_up_m,
                        timeout_s=FLIGHT_TIMEOUT_S))
    assert f.rc == 0 and "taking it over" in f.out and "flight complete" in f.out, f.out
    received = _received(tmp_path / "emulator.tlog")
    i_mode = next(i for i, m in enumerate(received) if m.get_type() == "COMMAND_LONG"
                  and m.command == mav.MAV_CMD_DO_SET_MODE and int(m.param2) == 6)
    before = [m for m in received[:i_mode] if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    # a flying vehicle is only ever asked to stay where it is before the switch (never the ground)
    assert before and all(abs(-m.z - start_up_m) < 0.2 for m in before), [m.z for m in before[:5]]
    # no drop at the switch; the leg (+1 m up) flown from where the vehicle was
    assert min(f.up_m) > start_up_m - 0.3 and abs(f.up_m[-1] - (start_up_m + 1.0)) < 0.3, (min(f.up_m), f.up_m[-1])


@pytest.mark.parametrize(("loop", "words"), [
    ({"controller": "pid"}, "loop.controller"),
    ({"gains": "missing.yaml"}, "loop.gains: file not found"),
])
def test_bad_loop_controller_keys_are_one_line_errors_naming_the_key(tmp_path: Path, loop: dict, words: str) -> None:
    err = one_line_error(offboard("run", "--udp-out", "127.0.0.1:9", "--config", _service_yaml(tmp_path, **loop)))
    assert words in err, err


def test_the_steps_saturation_report_holds_se3_integral_along_the_saturated_axes() -> None:
    """A reference 100 m north saturates the tilt: the service reports it and SE(3)'s integral holds on the flagged
    axes (anti-windup); 1 m straight above, nothing saturates and the integral grows."""
    from offboard.baselines import make_controller
    from offboard.config import load_config
    from offboard.service.step import law_setpoint

    scenario = load_config(CLI_DATA / "scenario.yaml")
    cfg = ServiceConfig()
    far = make_controller("se3-integral", scenario, hover(np.array([100.0, 2.0, 3.0])))
    above = make_controller("se3-integral", scenario, hover(np.array([1.0, 2.0, 4.0])))
    far_out = [law_setpoint(cfg, _sample(0.01 * k, 3.0), far, True) for k in range(5)]
    above_out = [law_setpoint(cfg, _sample(0.01 * k, 3.0), above, True) for k in range(5)]
    assert all(o.saturated and o.setpoint.force_axes_saturated[0] for o in far_out)
    held = np.array(far_out[0].setpoint.force_axes_saturated)
    assert np.all(far.integral_m_s[held] == 0.0)  # 100 m of error for 40 ms, and nothing integrated
    assert not any(o.saturated for o in above_out)
    np.testing.assert_allclose(above.integral_m_s, [0.0, 0.0, -0.04], atol=1e-12)  # ∫(x − x_d): 1 m low, 40 ms
