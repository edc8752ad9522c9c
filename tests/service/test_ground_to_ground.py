"""Flights from the ground to the ground: ``offboard demo`` and ``offboard run`` through the console script against
the emulator (the law's take-off and landing, or PX4's), and offline flights that start on the ground on heavier
vehicles; each checked on what the vehicle truly did (the emulator's true state, its .tlog)."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from offboard.baselines.factory import load_gains
from offboard.config import load_config
from offboard.configtools import REPO_ROOT
from offboard.evaluation.flight import flight_controller, flight_sim_config, fly, service_config_for
from offboard.missions import load_mission
from offboard.service.state import RateGate, make_sample
from offboard.service.step import law_setpoint, prestream_setpoint, setpoint_message
from sim_bridge.px4 import Mode
from sim_bridge.vehicle import Vehicle
from tests.cli.conftest import FLIGHT_TIMEOUT_S, offboard, vehicle_log
from tests.service.emulated_run import fly as fly_run

pytestmark = pytest.mark.sitl

MISSIONS = REPO_ROOT / "configs" / "missions"
HERE = Path(__file__).resolve().parent
GAINS = load_gains(REPO_ROOT / "configs" / "baselines" / "gains.yaml")
DEFAULT_VEHICLE = REPO_ROOT / "configs" / "vehicles" / "default.yaml"


def _demo(tmp_path: Path, *flags: str) -> tuple[dict, str]:
    out = tmp_path / "demo"
    proc = offboard("demo", "--out", out, "--no-figures", *flags, timeout_s=FLIGHT_TIMEOUT_S + 60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads((out / "metrics.json").read_text()), proc.stdout


def test_demo_flies_the_paper_trajectory_ground_to_ground_within_5_cm_never_tilted_on_the_ground(tmp_path) -> None:
    m, out = _demo(tmp_path)
    true = m["true"]
    # measured (the default non-ideal vehicle, the gains tuned 20 % lighter and heavier than told): 2.2 cm RMS, at
    # most 7.6 cm, from lift-off to touchdown
    assert m["ok"] and true["flight"]["rms_m"] <= 0.05 and true["flight"]["max_error_m"] <= 0.20, true
    assert true["mission"]["samples"] > 0.5 * true["flight"]["samples"]
    assert true["takeoff"]["samples"] > 0 and true["landing"]["samples"] > 0
    assert true["ground_setpoint_tilt_max_deg"] <= 2.0  # level before lift-off (measured 0.00°)
    assert true["ground_tilt_max_deg"] < 1.0 and not m["crashed"]
    assert 0.0 < m["liftoff_t_s"] < m["touchdown_t_s"]
    assert not m["armed_at_end"] and m["final_mode"] == "OFFBOARD"  # landed by the law, disarmed in OFFBOARD
    assert "ground to ground (lift-off to touchdown): RMS" in out and "lift-off at t =" in out
    assert "touchdown at t =" in out and "landed and disarmed" in out
    v = vehicle_log(tmp_path / "demo" / "logs" / "emulator.tlog")
    assert v.received.get("SET_ATTITUDE_TARGET", 0) > 5000


def test_demo_figure_eight_the_law_is_not_worse_than_se3_with_an_integral(tmp_path) -> None:
    rms = {}
    for name in ("nab", "se3-integral"):
        d = tmp_path / name
        m, _ = _demo(d, "--mission", str(MISSIONS / "figure8.yaml"), "--controller", name)
        assert m["ok"], m["message"]
        rms[name] = m["true"]["mission"]["rms_m"]
    print(f"figure-eight, true RMS: {rms}")  # measured 1.41 cm and 1.79 cm
    assert rms["nab"] <= rms["se3-integral"] and rms["nab"] < 0.03


def test_demo_flies_an_airframe_with_the_law_offboard_tune_wrote_for_it(tmp_path) -> None:
    """`offboard tune` for the 2 kg X500-like vehicle file, then `offboard demo --vehicle --controller-config` with the
    same file along the figure-eight, ground to ground: the law told the vehicle's mass flies it (measured 1.5 mm
    RMS, 1.7 cm max)."""
    vehicle = REPO_ROOT / "configs" / "vehicles" / "x500_2kg.yaml"
    tuned = tmp_path / "x500.yaml"
    written = offboard("tune", vehicle, "--out", tuned)
    assert written.returncode == 0, written.stderr
    m, out = _demo(tmp_path, "--vehicle", str(vehicle), "--controller-config", str(tuned),
                   "--mission", str(MISSIONS / "figure8.yaml"))
    assert m["ok"] and not m["armed_at_end"], m["message"]
    assert "x500_2kg.yaml" in out and str(tuned) in out
    assert m["true"]["mission"]["rms_m"] < 0.01 and m["true"]["flight"]["max_error_m"] < 0.06


def test_a_new_airframe_in_one_file_flies_the_figure_eight_within_2_cm_with_the_gains_tune_writes(tmp_path) -> None:
    """A 1.5 kg quadrotor of its own (tests/service/data/own_quad_1500g.yaml: wind and gusts, sensor noise, the
    estimator 10 ms late, the motors' thrust curve): `offboard tune FILE`, then `offboard demo --vehicle FILE
    --controller-config` along the figure-eight, ground to ground. Measured: 7.1 mm RMS, 1.6 cm max."""
    vehicle = HERE / "data" / "own_quad_1500g.yaml"
    tuned = tmp_path / "own.yaml"
    written = offboard("tune", vehicle, "--out", tuned)
    assert written.returncode == 0, written.stderr
    assert "for my-quad-1.5kg (m = 1.5 kg)" in tuned.read_text()
    m, _ = _demo(tmp_path, "--vehicle", str(vehicle), "--controller-config", str(tuned),
                 "--mission", str(MISSIONS / "figure8.yaml"))
    print(f"own 1.5 kg airframe: RMS {m['true']['mission']['rms_m'] * 100:.2f} cm")
    assert m["ok"] and not m["armed_at_end"], m["message"]
    assert m["true"]["mission"]["rms_m"] < 0.02 and m["true"]["flight"]["max_error_m"] < 0.06


def test_demo_takeoff_by_the_reference_flies_the_papers_climb_from_the_ground_on_the_papers_plant(tmp_path) -> None:
    m, out = _demo(tmp_path, "--output", "torque", "--takeoff", "reference")
    assert m["ok"] and not m["armed_at_end"], m["message"]
    assert "take-off by the reference: 1 s spool-up" in out and "lift-off at t =" not in out
    assert m["true"]["takeoff"] == {}  # no climb of the service's own: the trajectory starts on the ground
    # measured: 9.5 µm RMS from the ground (the trajectory starts there) to the end of the hold, the paper's flight
    # (offboard replicate: 17 µm with the listing's backward-difference ė2)
    assert m["true"]["mission"]["rms_m"] < 1e-4
    rows = (tmp_path / "demo" / "logs" / "trajectory.csv").read_text().splitlines()
    assert abs(float(rows[1].split(",")[3])) < 0.02  # the trajectory's first sample: up, on the ground


def test_demo_takeoff_and_landing_by_px4_fly_auto_takeoff_then_offboard_then_auto_land(tmp_path) -> None:
    m, out = _demo(tmp_path, "--takeoff", "px4", "--landing", "px4", "--mission", str(MISSIONS / "figure8.yaml"))
    assert m["ok"] and not m["armed_at_end"], m["message"]
    assert "take-off by the vehicle (AUTO.TAKEOFF)" in out and "AUTO.LAND acknowledged" in out
    assert m["true"]["takeoff"] == {} and m["true"]["landing"] == {}  # the vehicle flew them, not the service
    assert m["true"]["mission"]["rms_m"] < 0.05
    modes = vehicle_log(tmp_path / "demo" / "logs" / "emulator.tlog").modes  # (main, sub) of each heartbeat
    takeoff, offboard_mode, land = (4, 2), (6, 0), (4, 6)
    assert modes.index(takeoff) < modes.index(offboard_mode) < modes.index(land)
    # the mode the vehicle takes once disarmed (PX4: the last mode it can arm in) is not reported as news
    assert "mode:" not in out[out.index("landed and disarmed"):], out


def test_run_lands_with_the_law_and_with_px4_from_an_offboard_sim_flight(tmp_path: Path) -> None:
    for who in ("law", "px4"):
        d = tmp_path / who
        d.mkdir()
        f = asyncio.run(fly_run(d, "--arm", "--end", "land", "--takeoff", who, "--landing", who,
                                timeout_s=FLIGHT_TIMEOUT_S))
        assert f.rc == 0 and "flight complete" in f.out, f.out
        assert not f.armed and max(f.up_m) > 2.0 and abs(f.up_m[-1]) < 0.01  # took off, and back on its gear
        if who == "px4":
            assert Mode.AUTO_TAKEOFF in f.modes and Mode.AUTO_LAND in f.modes
        else:
            assert Mode.AUTO_TAKEOFF not in f.modes and Mode.AUTO_LAND not in f.modes
            assert "lift-off at t =" in f.out and "touchdown at t =" in f.out


HEAVY = {"plant": {"rigid_body": {"mass_kg": 1.95, "inertia_kg_m2": [0.0377, 0.0377, 0.0715]}}}  # +30 % on 1.5 kg


@pytest.mark.parametrize("name", ["nab", "nab-frozen", "se3", "se3-integral", "px4-position"])
def test_the_paper_segment_from_the_ground_flies_every_controller_on_a_30_percent_heavier_vehicle(name) -> None:
    reference, _ = load_mission(MISSIONS / "paper_segment.yaml")
    scenario = load_config(REPO_ROOT / "configs" / "airframe.yaml").with_reference(reference, "paper segment")
    result = fly(flight_controller(name, scenario, reference, GAINS.get(name)), reference, sim_overrides=HEAVY)
    # measured: 1.1 cm (nab, nab-frozen), 1.4 (px4-position), 4.2 (se3-integral), 10.7 (se3: no integral)
    assert result.ok, result.failure
    assert result.rms_norm_m < (0.3 if name == "se3" else 0.15)


def _old_ground_flight(vehicle: Vehicle, controller, reference, seconds: float) -> float:
    """The law flying ``reference`` from the ground at once, as the service did before its ground phases (and as the
    paper's simulation does): OFFBOARD on the ground, then the law's setpoints from the first sample (each in
    effect 4 ms later). Returns the largest attitude-setpoint tilt sent while a foot touched the ground (°)."""
    cfg = service_config_for(vehicle, "attitude", 100.0)
    pending: list[tuple[float, object]] = []

    def sample(t_s: float):
        e = vehicle.estimate
        return make_sample(t_s, 0.0, e.position_ned_m, e.velocity_ned_m_s, e.q_ned_frd, e.omega_frd_rad_s, "odometry")

    def send(sp, t_s: float) -> None:
        pending.append((vehicle.time_s + 0.004, setpoint_message(sp, t_s, 1, 1)))

    def step() -> None:
        while pending and pending[0][0] <= vehicle.time_s + 1e-9:
            vehicle.handle(pending.pop(0)[1], vehicle.time_s)
        vehicle.step()

    while not vehicle.armed:
        if vehicle.position_valid:
            vehicle.arm()
        step()
    end = vehicle.time_s + 0.2
    while vehicle.time_s < end:
        if vehicle.state_sample_ready:
            send(prestream_setpoint(cfg, sample(vehicle.time_s), False), vehicle.time_s)
        step()
    assert vehicle.set_mode(Mode.OFFBOARD) == mav.MAV_RESULT_ACCEPTED
    controller.set_reference(reference)
    engaged, gate, tilt = vehicle.time_s, RateGate(100.0), 0.0
    while vehicle.time_s < engaged + seconds and vehicle.armed:
        if vehicle.state_sample_ready and gate.admit(vehicle.estimator.sample_time_s):
            t = reference.t0_s + (vehicle.estimator.sample_time_s - engaged)
            sp = law_setpoint(cfg, sample(t), controller, True).setpoint
            send(sp, t)
            if vehicle.plant.on_ground():
                q = sp.q_ned_frd
                tilt = max(tilt, math.degrees(math.acos(1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2))))
        step()
    return tilt


def test_the_old_ground_behaviour_tips_a_heavy_vehicle_over_and_the_ground_phases_do_not() -> None:
    reference, _ = load_mission(MISSIONS / "paper_segment.yaml")
    scenario = load_config(REPO_ROOT / "configs" / "airframe.yaml").with_reference(reference, "paper segment")
    heavy = {"plant": {"rigid_body": {"mass_kg": 2.85}}}  # 90 % more than the 1.5 kg it is told; 30 N still lift it
    vehicle = Vehicle(flight_sim_config(reference, DEFAULT_VEHICLE, heavy))
    tilt = _old_ground_flight(vehicle, flight_controller("nab", scenario, reference, GAINS["nab"]), reference, 20.0)
    # the law's integrators wind up while it sits on the ground and the reference moves on: the setpoint leans
    # more and more, until the vehicle tips over on its gear (measured: crashed at t = 8.7 s, setpoints to 24°)
    assert vehicle.crashed.startswith("tipped over on the ground") and not vehicle.armed
    assert tilt > 15.0
    result = fly(flight_controller("nab", scenario, reference, GAINS["nab"]), reference, sim_overrides=heavy)
    # the ground phases: level until lift-off, then the law (measured 5.6 cm RMS, mostly Up: the thrust near its
    # limit for 8 s; max 0.11 m)
    assert result.ok, result.failure
    assert result.rms_norm_m < 0.15
    np.testing.assert_array_less(result.max_abs_m, 0.3)
