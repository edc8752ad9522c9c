"""Loopback SITL: the emulator (sim_bridge) and the service over real UDP sockets, in lockstep, bounded in time."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from offboard.config import load_config
from offboard.configtools import REPO_ROOT
from offboard.service.demo import fly_demo
from offboard.simulation import run_replication

pytestmark = pytest.mark.sitl


def _trajectory_rows(out: Path) -> list[dict[str, str]]:
    with (out / "logs" / "trajectory.csv").open() as f:
        return list(csv.DictReader(f))


def _flight_positions(out: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = _trajectory_rows(out)
    t = np.array([float(r["t"]) for r in rows])
    p = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
    return t, p


def test_torque_mode_on_paper_plant_reproduces_the_offline_replication(tmp_path: Path) -> None:
    # the paper's flight: the law flies the reference from the ground as written (mission.takeoff reference)
    report = fly_demo(tmp_path, output="torque", figures=False, quiet=True,
                      service_overrides={"hold_s": 0.0, "end_action": "hold", "trajectory_start": "config",
                                         "takeoff": "reference"})
    assert report["ok"], report["message"]
    t_flight, p_flight = _flight_positions(tmp_path)
    cfg = load_config(REPO_ROOT / "configs" / "paper.yaml").with_mode("paper")
    rep = run_replication(cfg)
    assert rep.failure is None
    idx = np.rint(t_flight / cfg.dt_s).astype(int)
    keep = (idx >= 0) & (idx < len(rep.t_s)) & (np.abs(t_flight - idx * cfg.dt_s) < 1e-6)
    assert keep.sum() >= 5900  # the whole 60 s, sample by sample
    diff = np.abs(p_flight[keep] - rep.state[idx[keep], 0:3])
    worst_t = t_flight[keep][diff.max(axis=1).argmax()]
    assert diff.max() <= 0.01, f"max position difference {diff.max():.4f} m at t = {worst_t:.2f} s"


def test_attitude_mode_on_the_non_ideal_rigid_body_tracks_within_its_measured_rms(tmp_path: Path) -> None:
    report = fly_demo(tmp_path, output="attitude", figures=False, quiet=True)
    assert report["ok"], report["message"]
    for axis in "xyz":
        # about 3x the RMS measured on configs/vehicles/default.yaml (x 0.103, y 0.035, z 0.087 m: wind, gusts, +10 %
        # mass, noise, estimator delay)
        bound = {"x": 0.3, "y": 0.1, "z": 0.25}[axis]
        assert report[f"rms_{axis}_m"] <= bound, f"RMS {axis} = {report[f'rms_{axis}_m']:.3f} m"
    assert report["trajectory_samples"] >= 5900  # 60 s of the estimator's 100 Hz samples
    assert not report["armed_at_end"]  # landed and auto-disarmed


def test_link_loss_mid_flight_failsafes_and_resumes(tmp_path: Path) -> None:
    messages: list[str] = []
    outage = [[20.0, 21.5]]  # simulated seconds, both directions: longer than COM_OF_LOSS_T = 1 s
    sim = {"faults": {"seed": 3, "uplink": {"outages_s": outage}, "downlink": {"outages_s": outage}}}
    report = fly_demo(tmp_path, output="attitude", figures=False, quiet=False, sim_overrides=sim,
                      service_overrides={"hold_s": 1.0}, say=messages.append)
    assert report["ok"], report["message"]
    text = "\n".join(messages)
    # the vehicle's own failsafe (COM_OBL_RC_ACT = 0: Position) took it out of OFFBOARD during the outage (the
    # service sees POSCTL, or, when its retried Hold lands before the next heartbeat, AUTO.LOITER) ...
    assert report["vehicle_offboard_losses"] >= 1
    # PX4's offboard-loss action without manual control is Hold (or the service's own failsafe got there first)
    assert "vehicle left OFFBOARD for AUTO.LOITER" in text
    # (no state sample reaches the service in the outage, so it has nothing to answer: only downlink drops)
    assert report["emulator"]["downlink.outage_dropped"] > 0
    # ... and the service: on the vehicle's clock (lockstep) the outage passes at once in wall time, so the service
    # sees it as a 1.5 s jump of the vehicle's time (its wall-clock staleness watchdog, when the outage takes wall
    # time); then offboard re-engaged and the trajectory resumed from where the vehicle was, to the end point and a
    # landing
    assert "vehicle time jumped" in text or "state lost" in text
    assert report["loop"]["time_gaps"] + report["loop"]["stale_events"] >= 1
    assert text.count("OFFBOARD engaged") == 2 and "resumed at" in text
    assert text.index("vehicle left OFFBOARD") < text.index("resumed at")
    assert not report["armed_at_end"]
    _, p = _flight_positions(tmp_path)
    last = _trajectory_rows(tmp_path)[-1]
    end = np.array([float(last["xd"]), float(last["yd"]), float(last["zd"])])  # (20, 5, 10) m from the take-off
    assert np.linalg.norm(end - p[0] - [20.0, 5.0, 10.0]) < 0.5
    assert np.linalg.norm(p[-1] - end) < 0.5  # it got to the end point after all


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_offboard_run_flies_offboard_sim_with_px4_default_gains_through_the_whole_trajectory(tmp_path: Path) -> None:
    """The two console commands as a user runs them, in two processes: ``offboard sim`` (its default vehicle,
    PX4's default attitude gains, nothing stiffened) and ``offboard run --udp`` with the shipped settings
    (airframe gains), lockstep so that the 60 s trajectory takes seconds."""
    import os
    import subprocess
    import sys

    from sim_bridge import load_sim_config

    sim_yaml = REPO_ROOT / "configs" / "vehicles" / "default.yaml"
    params = load_sim_config(sim_yaml).vehicle.params
    assert params.get("MC_ROLL_P", 6.5) == 6.5 and params.get("MC_PITCH_P", 6.5) == 6.5  # PX4's defaults
    assert "SIM_RATE_P" not in params
    # The shipped settings with a loose wall-clock state age (lockstep on a busy machine) and a short hold.
    shipped = (REPO_ROOT / "configs" / "service.yaml").read_text()
    configs = REPO_ROOT / "configs"
    cfg_text = (shipped.replace("controller_config: airframe.yaml", f"controller_config: {configs / 'airframe.yaml'}")
                .replace("max_state_age_s: 0.2", "max_state_age_s: 1.0").replace("hold_s: 5.0", "hold_s: 1.0"))
    assert cfg_text.count(str(REPO_ROOT)) == 1 and "max_state_age_s: 1.0" in cfg_text
    (tmp_path / "service.yaml").write_text(cfg_text)
    port = _free_udp_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cli = [sys.executable, "-m", "offboard.cli"]
    sim = subprocess.Popen([*cli, "sim", "--vehicle", str(sim_yaml), "--lockstep", "--udp-out", f"127.0.0.1:{port}",
                            "--udp-in", "127.0.0.1:0"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    try:
        run = subprocess.run([*cli, "run", "--udp", f"127.0.0.1:{port}", "--config", str(tmp_path / "service.yaml"),
                              "--arm", "--rate", "250", "--end", "hold", "--log-dir", str(tmp_path / "logs")],
                             capture_output=True, text=True, timeout=300, env=env)
    finally:
        sim.terminate()
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "flight complete" in run.stdout and "AUTO.LOITER acknowledged" in run.stdout
    with (tmp_path / "logs" / "trajectory.csv").open() as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    p = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
    ref = np.array([[float(r["xd"]), float(r["yd"]), float(r["zd"])] for r in rows])
    assert t[-1] >= 60.0 and len(t) >= 60 * 95  # the whole trajectory, at the estimator's 100 Hz
    err = np.linalg.norm(p - ref, axis=1)
    # the non-ideal default vehicle (wind, gusts, +10 % mass, noise): 0.48 m measured, at the start's transient
    assert err.max() <= 1.0, f"max tracking error {err.max():.3f} m at t = {t[err.argmax()]:.2f} s"
    # at the end point (start: where it stood); in wind and gusts, and not the same flight from run to run on a
    # loaded machine: 0.117 m once on a busy CI machine
    assert np.linalg.norm(p[-1] - (p[0] + [20.0, 5.0, 10.0])) < 0.3
