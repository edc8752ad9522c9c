"""``offboard run``: each option flown once through the console script against ``offboard sim --lockstep``.

The flights are short (tests/cli/data: a 3 s leg of (1, 0.5, 1) m, 0.3 s of pre-stream, 0.5 s hold). What is
checked is what the option does: what the vehicle did (its own .tlog), what the service wrote (its log
directory), what its metrics say.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import tty

import numpy as np
import pytest

from tests.cli.conftest import (
    MAV_LANDED_STATE_ON_GROUND,
    PX4_HOLD,
    PX4_LAND,
    PX4_OFFBOARD_MAIN,
    REPO,
    Process,
    StreamRelay,
    csv_rows,
    fly,
    free_udp_port,
    key_file,
    offboard,
    one_line_error,
    scenario_config,
    service_config,
    sim_config,
    vehicle_log,
)

# the first flight must not wait for two processes compiling the kernels at once
pytestmark = pytest.mark.usefixtures("compiled_kernels")


def _flown_leg(log_dir) -> np.ndarray:
    """The reference's displacement over the flight: its last point minus its first (trajectory.csv)."""
    rows = [r for r in csv_rows(log_dir / "trajectory.csv")]
    first, last = rows[0], rows[-1]
    return np.array([float(last[k]) - float(first[k]) for k in ("xd", "yd", "zd")])


def _metrics(log_dir) -> dict:
    return json.loads((log_dir / "metrics.json").read_text())


def _rate_hz(log_dir) -> float:
    m = _metrics(log_dir)
    return m["trajectory_samples"] / m["trajectory_sim_s"]


def test_run_with_arm_and_end_land_flies_the_config_and_leaves_the_vehicle_landed_and_disarmed(tmp_path) -> None:
    """--udp, --config (its controller_config: the 3 s leg), --arm, --end land, --log-dir."""
    f = fly(tmp_path, ["--arm", "--end", "land"])
    assert f.run.returncode == 0, f.output
    assert "flight complete" in f.run.stdout and "landed and disarmed" in f.run.stdout
    # --log-dir: every log of the flight is there
    for name in ("flight.tlog", "controller.csv", "trajectory.csv", "metrics.json"):
        assert (f.log_dir / name).stat().st_size > 0, name
    # --config: the leg of tests/cli/data/scenario.yaml (from where the vehicle was after its take-off)
    assert np.allclose(_flown_leg(f.log_dir), [1.0, 0.5, 1.0], atol=1e-6)
    v = vehicle_log(f.sim_tlog)
    # --arm: the vehicle was armed by us; it took off and flew OFFBOARD; --end land: the law landed it (not PX4's
    # Land) and disarmed it on the ground
    assert v.ever_armed and any(main == PX4_OFFBOARD_MAIN for main, _ in v.modes)
    assert PX4_LAND not in v.modes and not v.armed[-1]
    assert v.landed_states[-1] == MAV_LANDED_STATE_ON_GROUND
    assert "touchdown at t =" in f.run.stdout and "landed and disarmed" in f.run.stdout
    assert _rate_hz(f.log_dir) > 75.0  # one step per state sample, well above the 50 Hz of the test of --rate
    # it ends with the flight's figures, one line per window, as the demo does (from the vehicle's estimate)
    tail = f.run.stdout[f.run.stdout.index("flight complete"):]
    for window in ("take-off climb", "trajectory and hold", "landing descent"):
        assert f"{window} (the vehicle's estimate): RMS " in tail, tail
    # a clean loopback flight rejects nothing (the same instant in two message kinds is not out of order)
    loop = _metrics(f.log_dir)["loop"]
    assert loop["out_of_order"] == 0 and loop["invalid_samples"] == 0, loop


def test_run_without_arm_waits_for_the_pilot_and_never_arms(tmp_path) -> None:
    """No --arm: the service streams and waits; the vehicle stays disarmed until Ctrl-C (bounded)."""
    sim_port, run_port = free_udp_port(), free_udp_port()
    sim = Process(["sim", "--lockstep", "--vehicle", sim_config(tmp_path),
                   "--udp-out", f"127.0.0.1:{run_port}", "--udp-in", f"127.0.0.1:{sim_port}",
                   "--tlog", tmp_path / "emulator.tlog"], tmp_path, "sim")
    run = None
    try:
        assert sim.wait_for_output("Ctrl-C stops", 120.0), sim.stderr
        run = Process(["run", "--udp", f"127.0.0.1:{run_port}", "--config", service_config(tmp_path),
                       "--log-dir", tmp_path / "logs"], tmp_path, "run")
        assert run.wait_for_output("waiting for the vehicle to be armed", 120.0), run.stdout + run.stderr
        rc = run.stop(signal.SIGINT)
        assert rc == 130 and "stopped by SIGINT" in run.stdout, (rc, run.stdout)  # as a shell reports Ctrl-C
    finally:
        if run is not None:
            run.stop(signal.SIGKILL)
        sim.stop()
    v = vehicle_log(tmp_path / "emulator.tlog")
    assert v.armed and not v.ever_armed
    assert v.received.get("SET_ATTITUDE_TARGET", 0) > 0  # it did stream (the pre-stream), never armed


def test_run_rate_caps_the_control_rate_and_udp_out_and_signing_key_fly_a_signed_vehicle(tmp_path) -> None:
    """--rate 50, --udp-out (the emulator listens), --signing-key on both ends."""
    key = key_file(tmp_path / "key")
    sim_cfg = sim_config(tmp_path, clock={"lockstep_timeout_s": 0.004})  # 4 of 5 steps wait for no setpoint
    f = fly(tmp_path, ["--arm", "--rate", "50", "--signing-key", key], link="udp-out", sim_config=sim_cfg,
            sim_args=["--signing-key", key])
    assert f.run.returncode == 0, f.output
    assert "(signed)" in f.run.stdout
    t = np.array([float(r["t_s"]) for r in csv_rows(f.log_dir / "controller.csv") if r["phase"] == "trajectory"])
    # the control steps' own vehicle times: intervals over their span (measured: 50.0 Hz from the 100 Hz samples)
    rate = (len(t) - 1) / (t[-1] - t[0])
    print(f"control rate over the trajectory: {rate:.2f} Hz")
    assert 40.0 < rate <= 50.5, rate
    assert np.min(np.diff(t)) > 0.015  # never two control steps closer than 1/50 s (less a quarter period)
    v = vehicle_log(f.sim_tlog)
    # the emulator (signing on: it refuses unsigned frames) took our commands and setpoints, all of them signed
    assert v.ever_armed and v.received["SET_ATTITUDE_TARGET"] > 100
    assert v.signed_received == sum(v.received.values())
    assert "rx_bad_signature" not in f.sim_stdout


def test_run_torque_faithful_target_system_2_controller_config_and_end_hold(tmp_path) -> None:
    """--output torque, --mode faithful, --target-system 2, --controller-config, --end hold."""
    sim_cfg = sim_config(tmp_path, base=REPO / "configs" / "vehicles" / "paper.yaml",
                         vehicle={"system_id": 2, "estimator_init_s": 0.0})
    leg = scenario_config(tmp_path, "leg.yaml", trajectory={"end_m": [0.5, -0.5, 0.8], "tf_s": 2.0},
                          controller={"K_r1": 15.0, "K_i1": 5.0}, simulation={"duration_s": 2.0})
    landing = service_config(tmp_path, mission={"end_action": "land"})  # --end hold must override it
    f = fly(tmp_path, ["--arm", "--output", "torque", "--mode", "faithful", "--target-system", "2",
                       "--controller-config", leg, "--end", "hold"], sim_config=sim_cfg, config=landing)
    assert f.run.returncode == 0, f.output
    assert "law in faithful mode" in f.run.stdout and "system 2" in f.run.stdout
    assert np.allclose(_flown_leg(f.log_dir), [0.5, -0.5, 0.8], atol=1e-6)  # --controller-config's leg
    v = vehicle_log(f.sim_tlog, system_id=2)
    assert v.received.get("SET_ACTUATOR_CONTROL_TARGET", 0) > 100  # --output torque
    assert v.received.get("SET_ATTITUDE_TARGET", 0) == 0
    assert v.modes[-1] == PX4_HOLD and v.armed[-1]  # --end hold: left hovering in Hold, armed
    assert _metrics(f.log_dir)["output"] == "torque"


def test_run_ignores_a_vehicle_of_another_system_id(tmp_path) -> None:
    """--target-system (default 1) against a vehicle with system id 2: nothing is sent to it, the run fails."""
    sim_cfg = sim_config(tmp_path, vehicle={"system_id": 2})
    cfg = service_config(tmp_path, mission={"discovery_timeout_s": 3.0})
    f = fly(tmp_path, ["--arm"], sim_config=sim_cfg, config=cfg)
    assert f.run.returncode == 1, f.output
    assert "heartbeat from system 1" in f.run.stdout, f.run.stdout
    v = vehicle_log(f.sim_tlog, system_id=2)
    assert not v.ever_armed and "COMMAND_LONG" not in v.received and "SET_ATTITUDE_TARGET" not in v.received


def test_mode_faithful_with_a_desired_yaw_is_refused_naming_the_flag(tmp_path) -> None:
    yawed = scenario_config(tmp_path, trajectory={"yaw_rad": 0.5})
    err = one_line_error(offboard("run", "--udp", f"127.0.0.1:{free_udp_port()}", "--config",
                                  service_config(tmp_path), "--controller-config", yawed, "--mode", "faithful",
                                  "--log-dir", tmp_path / "logs", timeout_s=120.0))
    assert "--mode" in err and "yaw" in err


def test_run_over_tcp(tmp_path) -> None:
    """--tcp HOST:PORT: the service connects to a loopback TCP server that relays to the emulator."""
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    relay = None
    try:
        sim_port_file = tmp_path / "sim_port"

        def start_relay() -> None:
            nonlocal relay
            relay = StreamRelay(int(sim_port_file.read_text()), tcp_listener=listener)
            relay.start()

        f = _fly_through(tmp_path, ["--tcp", f"127.0.0.1:{port}"], start_relay)
    finally:
        if relay is not None:
            relay.close()
        listener.close()
    assert f.run.returncode == 0, f.output
    assert relay.connections >= 1 and relay.frames_to_vehicle > 100
    assert vehicle_log(f.sim_tlog).ever_armed


def test_run_over_a_serial_port(tmp_path) -> None:
    """--serial DEVICE:BAUD on a pseudo-terminal whose other side is relayed to the emulator."""
    master, slave = os.openpty()
    tty.setraw(slave)
    device = os.ttyname(slave)
    relay = None
    try:
        def start_relay() -> None:
            nonlocal relay
            relay = StreamRelay(int((tmp_path / "sim_port").read_text()), fd=master)
            relay.start()

        f = _fly_through(tmp_path, ["--serial", f"{device}:921600"], start_relay)
    finally:
        if relay is not None:
            relay.close()
        os.close(slave)
        os.close(master)
    assert f.run.returncode == 0, f.output
    assert relay.frames_to_vehicle > 100 and vehicle_log(f.sim_tlog).ever_armed


def _fly_through(tmp_path, link_args, start_relay):
    """A flight whose link the caller relays: the emulator listens on UDP, ``start_relay`` is called once
    its port is known (fly() writes it before starting the emulator)."""
    import threading

    started = threading.Event()

    def watch() -> None:
        for _ in range(600):
            if (tmp_path / "sim_port").exists():
                start_relay()
                started.set()
                return
            started.wait(0.05)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        return fly(tmp_path, [*link_args, "--arm"], link="none")
    finally:
        watcher.join(5.0)


def test_signing_key_refuses_an_unsigned_vehicle_with_a_clear_message(tmp_path) -> None:
    key = key_file(tmp_path / "key")
    cfg = service_config(tmp_path, mission={"discovery_timeout_s": 3.0})
    f = fly(tmp_path, ["--arm", "--signing-key", key], config=cfg)
    assert f.run.returncode == 1, f.output
    assert "failed the signature check" in f.run.stdout and "unsigned" in f.run.stdout, f.run.stdout
    v = vehicle_log(f.sim_tlog)
    assert not v.ever_armed and v.received == {}


def test_signing_key_refuses_a_vehicle_signed_with_another_key(tmp_path) -> None:
    ours, theirs = key_file(tmp_path / "ours"), key_file(tmp_path / "theirs", bytes(range(100, 132)))
    cfg = service_config(tmp_path, mission={"discovery_timeout_s": 3.0})
    f = fly(tmp_path, ["--arm", "--signing-key", ours], config=cfg, sim_args=["--signing-key", theirs])
    assert f.run.returncode == 1, f.output
    assert "signed with another key" in f.run.stdout, f.run.stdout
    v = vehicle_log(f.sim_tlog)
    assert not v.ever_armed and v.received == {}  # nothing of the vehicle got through: no peer to talk to


def test_run_without_a_key_against_a_signing_vehicle_says_to_give_the_key(tmp_path) -> None:
    """The vehicle signs, the service does not: its commands are refused; the message says why."""
    key = key_file(tmp_path / "key")
    f = fly(tmp_path, ["--arm"], sim_args=["--signing-key", key])
    assert f.run.returncode == 1, f.output
    assert "system 1 signs its frames and this link does not" in f.run.stdout, f.run.stdout
    assert "--signing-key" in f.run.stdout and not vehicle_log(f.sim_tlog).ever_armed


def test_run_takeoff_reference_flies_the_leg_from_the_ground_after_the_spool_up(tmp_path) -> None:
    """--takeoff reference: no thrust ramp or climb of the service's own; the law flies the leg from the ground."""
    f = fly(tmp_path, ["--arm", "--end", "land", "--takeoff", "reference", "--trajectory-start", "config"])
    assert f.run.returncode == 0, f.output
    assert "take-off by the reference: 1 s spool-up" in f.run.stdout and "lift-off at t =" not in f.run.stdout
    rows = csv_rows(f.log_dir / "trajectory.csv")
    assert abs(float(rows[0]["z"])) < 0.05  # the trajectory's first sample: on the ground
    v = vehicle_log(f.sim_tlog)
    assert v.ever_armed and not v.armed[-1] and v.landed_states[-1] == MAV_LANDED_STATE_ON_GROUND


def test_run_flies_the_controller_file_offboard_tune_writes_as_it_is(tmp_path) -> None:
    """`offboard tune V --out C`, then `offboard run --controller-config C`: the file has only a controller section
    (the plant is the one it is told, the trajectory the mission's)."""
    tuned = tmp_path / "tuned.yaml"
    written = offboard("tune", REPO / "configs" / "vehicles" / "paper.yaml", "--out", tuned)
    assert written.returncode == 0, written.stderr
    mission = REPO / "tests" / "campaigns" / "data" / "short_move.yaml"
    f = fly(tmp_path, ["--arm", "--end", "land", "--controller-config", tuned, "--mission", mission])
    assert f.run.returncode == 0, f.output
    assert "flight complete" in f.run.stdout and "landed and disarmed" in f.run.stdout
    assert str(tuned) in f.run.stdout  # what flew is named
