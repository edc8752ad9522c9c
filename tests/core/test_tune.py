"""``offboard tune``: gains from a vehicle file, their hover poles where asked, Theorem 1, the learning rates
normalized by mass and inertia, the written file accepted by ``offboard check``, and each vehicle flown with them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from offboard.analysis import check_controller, nominal_plant, position_loop_poles, torque_output_poles
from offboard.baselines import load_gains
from offboard.config import load_controller_config, network_scales
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.evaluation.flight import flight_controller, fly
from offboard.missions import load_mission
from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
from offboard.tune import ENVELOPE_MAX_TILT_RAD, SEPARATION, BandwidthError, design, tune
from offboard.vehicles import load_vehicle_description, load_vehicle_file, service_vehicle

ROOT = Path(__file__).resolve().parents[2]
VEHICLES = ROOT / "configs" / "vehicles"
OFFBOARD = str(Path(sys.executable).with_name("offboard"))
NAMES = ("paper", "micro_30g", "x500_2kg")


def offboard(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([OFFBOARD, *map(str, args)], capture_output=True, text=True, timeout=120)


def description(name: str) -> Path:
    return VEHICLES / f"{name}.yaml"


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("output", ["attitude", "torque"])
def test_tuned_gains_put_the_position_loop_at_the_bandwidth_and_satisfy_theorem_1(tmp_path, name, output):
    d, _ = tune(description(name), tmp_path / "c.yaml", output)
    ctrl = load_controller_config(tmp_path / "c.yaml", output=output)  # Theorem 1 is checked on loading
    # the margin: the attitude loop at least SEPARATION[output] times the position loop
    assert d.attitude_bandwidth_rad_s >= SEPARATION[output] * d.position_bandwidth_rad_s * (1 - 1e-9)
    # with F1 = 0 the position loop's poles are -Lambda1 and the roots of m s^2 + (K_r1 - m Lambda1) s + K_i1:
    # all three at -w_p (a triple pole, which numerical eigenvalues split by ~1e-2 relative)
    poles, _ = position_loop_poles(ctrl.law._replace(gain1=0.0 * ctrl.law.gain1))
    assert np.allclose(poles.real, -d.position_bandwidth_rad_s, rtol=0.05)
    report = check_controller(ctrl, output, d.attitude_bandwidth_rad_s)
    assert report.ok, report.verdict()
    assert report.margin1 > 0.0 and report.margin2 > 0.0
    assert ctrl.envelope_max_tilt_rad == ENVELOPE_MAX_TILT_RAD


def test_the_attitude_loop_triple_pole_sits_at_its_bandwidth_with_torque_output(tmp_path):
    d, _ = tune(description("x500_2kg"), tmp_path / "c.yaml", "torque")
    # 1/(4 (0.02 s motor + 0.01 s period)) = 8.33 rad/s; the position loop a third of it
    assert d.attitude_bandwidth_rad_s == pytest.approx(1.0 / (4.0 * 0.03))
    assert d.position_bandwidth_rad_s == pytest.approx(d.attitude_bandwidth_rad_s / 3.0)
    ctrl = load_controller_config(tmp_path / "c.yaml", output="torque")
    law = ctrl.law._replace(gain1=0.0 * ctrl.law.gain1, gain2=0.0 * ctrl.law.gain2)
    poles, _ = torque_output_poles(law, nominal_plant(ctrl))
    # the whole torque loop at hover: stable, no pole slower than half the position bandwidth
    assert poles[0].real < -0.5 * d.position_bandwidth_rad_s


def test_one_setting_means_the_same_on_a_30_g_and_a_2_kg_vehicle(tmp_path):
    micro, _ = tune(description("micro_30g"), tmp_path / "micro.yaml", "attitude")
    x500, _ = tune(description("x500_2kg"), tmp_path / "x500.yaml", "attitude")
    a = load_controller_config(tmp_path / "micro.yaml", output="attitude")
    b = load_controller_config(tmp_path / "x500.yaml", output="attitude")
    # the same poles, the gains in proportion to the mass
    assert micro.position_bandwidth_rad_s == x500.position_bandwidth_rad_s
    assert np.allclose(a.law.k_r1 / a.law.mass_kg, b.law.k_r1 / b.law.mass_kg)
    # the same normalized learning rate in the file; the law's F1 = f1 m, F2 = f2 trace(Sigma)/3
    fa = yaml.safe_load((tmp_path / "micro.yaml").read_text())["controller"]
    assert fa["learning_rates"] == "normalized"
    assert np.allclose(a.law.gain1, fa["F1"] * 0.03 * np.eye(10))
    assert np.allclose(a.law.gain2, fa["F2"] * network_scales(0.03, a.sigma_kg_m2)[1] * np.eye(10))
    assert np.allclose(a.law.gain1 / a.law.mass_kg, b.law.gain1 / b.law.mass_kg)
    # kappa and the weight bound per unit mass and inertia
    assert a.law.weight_scale1 == pytest.approx(0.03) and b.law.weight_scale1 == pytest.approx(2.0)
    assert a.law.weight_scale2 == pytest.approx(np.trace(a.sigma_kg_m2) / 3.0)


@pytest.mark.parametrize("name", NAMES)
def test_offboard_tune_writes_a_config_offboard_check_accepts(tmp_path, name):
    out = tmp_path / f"{name}.yaml"
    r = offboard("tune", description(name), "--out", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"wrote {out}: attitude output, position loop 1.857 rad/s")
    assert r.stdout.splitlines()[-1].strip().startswith("OK: Theorem 1 holds")
    text = out.read_text()
    assert "Theorem 1" in text and "Margins" in text and "#   OK: Theorem 1 holds" in text
    for output in ("attitude", "torque"):
        c = offboard("check", out, "--output", output)
        assert c.returncode == 0, c.stdout + c.stderr
    # checked against the vehicle file's own attitude loop, as the written file says
    assert f"--vehicle {description(name)}" in text
    c = offboard("check", out, "--output", "attitude", "--vehicle", description(name))
    assert c.returncode == 0 and f"6.5 rad/s (MC_ROLL_P, MC_PITCH_P of {description(name)})" in c.stdout, c.stderr
    both = _one_line(offboard("check", out, "--vehicle", description(name), "--inner-bandwidth", "5"))
    assert "--inner-bandwidth and --vehicle" in both


def test_tune_help_names_the_vehicle_and_its_options():
    r = offboard("tune", "--help")
    assert r.returncode == 0
    for word in ("VEHICLE", "--output", "--bandwidth", "--out"):
        assert word in r.stdout


def test_tune_output_torque_and_bandwidth_reach_the_file(tmp_path):
    out = tmp_path / "t.yaml"
    r = offboard("tune", description("x500_2kg"), "--output", "torque", "--bandwidth", "2.0", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "torque output, position loop 2 rad/s, attitude loop 8.333 rad/s" in r.stdout
    ctrl = load_controller_config(out, output="torque")
    assert np.allclose(np.diag(ctrl.law.lambda1), 2.0) and np.allclose(np.diag(ctrl.law.lambda2), 1 / 0.12)


def _one_line(r: subprocess.CompletedProcess[str]) -> str:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_tune_refuses_bad_input_in_one_line_naming_the_key(tmp_path):
    fast = _one_line(offboard("tune", description("micro_30g"), "--bandwidth", "5", "--out", tmp_path / "c.yaml"))
    assert "--bandwidth" in fast and "at most 1.86 rad/s" in fast
    zero = _one_line(offboard("tune", description("micro_30g"), "--bandwidth", "0", "--out", tmp_path / "c.yaml"))
    assert "--bandwidth" in zero and "> 0" in zero
    bad = tmp_path / "v.yaml"
    bad.write_text("plant:\n  rigid_body:\n    mass_kg: 1.5\n    inertia_kg_m2: [1, 1]\n")
    assert "plant.rigid_body.inertia_kg_m2" in _one_line(offboard("tune", bad, "--out", tmp_path / "c.yaml"))
    bad.write_text("plant:\n  rigid_body:\n    mass_kg: -1\n")
    assert "plant.rigid_body.mass_kg: must be > 0" in _one_line(offboard("tune", bad, "--out", tmp_path / "c.yaml"))
    bad.write_text("plant:\n  rigid_body:\n    mass_kgs: 1.5\n")
    assert "plant.rigid_body.mass_kgs: unknown key" in _one_line(offboard("tune", bad, "--out", tmp_path / "c.yaml"))
    bad.write_text("vehicle:\n  params:\n    MC_ROLL_P: 99\n")
    assert "MC_ROLL_P" in _one_line(offboard("tune", bad, "--out", tmp_path / "c.yaml"))
    assert "--out" in _one_line(offboard("tune", description("micro_30g"), "--out", tmp_path / "no" / "c.yaml"))
    assert "file not found" in _one_line(offboard("tune", tmp_path / "none.yaml", "--out", tmp_path / "c.yaml"))
    assert not (tmp_path / "c.yaml").exists()


def test_tune_takes_the_told_mass_the_attitude_loop_and_the_estimator_of_the_vehicle_file(tmp_path):
    # configs/vehicles/default.yaml: 1.65 kg flown, 1.5 kg told; estimator 100 Hz, 10 ms late
    v = load_vehicle_description(VEHICLES / "default.yaml")
    assert v.mass_kg == 1.5 and v.inertia_kg_m2[0, 0] == 0.029 and v.name == "quad-1.5kg"
    assert v.attitude_bandwidth_rad_s == 6.5 and v.motor_time_constant_s == 0.02
    assert v.control_rate_hz == 100.0 and v.state_delay_s == 0.01
    slow = tmp_path / "slow.yaml"
    slow.write_text(yaml.safe_dump({"vehicle": {"params": {"MC_ROLL_P": 8.0, "MC_PITCH_P": 4.5}},
                                    "estimator": {"rate_hz": 50.0}}))
    s = load_vehicle_description(slow)
    assert s.attitude_bandwidth_rad_s == 4.5 and s.control_rate_hz == 50.0
    assert design(s).position_bandwidth_rad_s == pytest.approx(4.5 / 3.5)
    tune(slow, tmp_path / "c.yaml")
    text = (tmp_path / "c.yaml").read_text()
    assert "attitude loop first order at 4.5 rad/s" in text and "the law at 50 Hz" in text
    assert f"--vehicle {slow}" in text
    # the paper's plant: its mass and inertia, its step as the motors' lag
    p = load_vehicle_description(VEHICLES / "paper.yaml")
    assert p.mass_kg == 1.0 and p.inertia_kg_m2[0, 0] == 5.0 and p.motor_time_constant_s == 0.01


def test_the_vehicle_file_bandwidth_is_used_and_a_faster_argument_is_refused():
    v = load_vehicle_description(description("x500_2kg"))
    assert design(v).position_bandwidth_rad_s == pytest.approx(6.5 / 3.5)
    assert design(v, position_bandwidth_rad_s=1.0).position_bandwidth_rad_s == 1.0
    with pytest.raises(BandwidthError, match="--bandwidth: 3 rad/s is faster"):
        design(v, position_bandwidth_rad_s=3.0)


# Flown offline on each vehicle's emulator (no wind, told the true mass), figure-eight, tuned gains. Measured RMS,
# attitude output: paper 1 kg (the paper's plant) 0.33 cm, 30 g 0.21 cm, 2 kg 0.20 cm (max 0.71, 0.43, 0.44 cm);
# torque output: paper 1 kg 0.018 cm (max 0.04 cm), 30 g 0.08 cm, 2 kg 0.12 cm (max 0.12, 0.17 cm).
FLIGHTS = [("paper", "attitude", 0.0075),
           ("micro_30g", "attitude", 0.0045),
           ("x500_2kg", "attitude", 0.0045),
           ("paper", "torque", 0.0006),
           ("micro_30g", "torque", 0.0025),
           ("x500_2kg", "torque", 0.0035)]


@pytest.mark.parametrize("name, output, rms_bound_m", FLIGHTS)
def test_each_tuned_vehicle_tracks_the_figure_eight_within_2_cm_on_its_emulator(tmp_path, name, output, rms_bound_m):
    tune(description(name), tmp_path / "c.yaml", output)
    ctrl = load_controller_config(tmp_path / "c.yaml", output=output)
    reference, _ = load_mission(ROOT / "configs" / "missions" / "figure8.yaml")
    svc = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(
        vehicle=service_vehicle(load_vehicle_file(description(name))))
    m = fly(NeuroAdaptiveBackstepping(ctrl.law, reference), reference, sim_config=description(name), output=output,
            hold_s=2.0, service_config=svc).metrics()
    print(f"{name} {output}: RMS {m['rms_m'] * 100:.3f} cm, max {m['max_error_m'] * 100:.3f} cm")
    assert m["ok"], m["failure"]
    assert m["rms_m"] < rms_bound_m < 0.02
    assert m["max_error_m"] < 3 * rms_bound_m and m["saturated_s"] == 0.0


def test_offboard_run_flies_the_tuned_30_g_vehicle_against_offboard_sim_within_2_cm(tmp_path):
    # the console scripts, one vehicle file: `offboard tune V`, then `offboard run --vehicle V --controller-config
    # tuned --mission figure8 --arm` against `offboard sim --lockstep --vehicle V`.
    # Measured: RMS 0.22 cm, max 0.57 cm (the climb to the start included).
    from tests.cli.conftest import SERVICE_YAML
    from tests.cli.conftest import fly as fly_against_sim

    vehicle = VEHICLES / "micro_30g.yaml"
    tuned = tmp_path / "micro_30g.yaml"
    assert offboard("tune", vehicle, "--out", tuned).returncode == 0
    mission = ROOT / "configs" / "missions" / "figure8.yaml"
    service = yaml.safe_load(SERVICE_YAML.read_text())
    service["mission"]["trajectory_start"] = "config"
    (tmp_path / "service.yaml").write_text(yaml.safe_dump(service))
    f = fly_against_sim(tmp_path, ["--arm", "--mission", mission, "--controller-config", tuned,
                                   "--vehicle", vehicle], sim_config=vehicle, config=tmp_path / "service.yaml",
                        timeout_s=300.0)
    assert f.run.returncode == 0, f.output
    assert "flight complete" in f.output
    m = json.loads((f.log_dir / "metrics.json").read_text())
    print(f"micro 30 g through offboard run: RMS {m['rms_norm_m'] * 100:.2f} cm, max {m['max_error_m'] * 100:.2f} cm")
    assert m["rms_norm_m"] < 0.007 and m["max_error_m"] < 0.018


# Measured (figure-eight, 2 m/s wind, the state 40 ms late, tune's w_p 1.34 rad/s): 30 % lighter than told, the law
# 1.71 cm RMS, max tilt 5.5 deg, never saturated, SE(3)+I with the shipped gains 3.54 cm (11.95 cm on its tilt limit
# with the gains tuned on a heavier vehicle only); told the true mass 0.69 against 0.78 cm; 30 % heavier 1.64
# against 3.76 cm. At ω_i / 3 (before the margins took
# the delay and a lighter vehicle into account) the law rode the tilt limit 30 % lighter: 16 cm RMS, 19.5 s saturated.
def test_the_2_kg_vehicle_with_the_state_40_ms_late_flies_tunes_gains_off_the_tilt_limit(tmp_path):
    data = yaml.safe_load(description("x500_2kg").read_text())
    data["estimator"]["delay_s"] = 0.04
    vehicle = tmp_path / "x500_late.yaml"
    vehicle.write_text(yaml.safe_dump(data))
    d, _ = tune(vehicle, tmp_path / "late.yaml", "attitude")
    assert d.position_bandwidth_rad_s < 6.5 / 4.4  # the delay slows the loop the margin is taken from
    ctrl = load_controller_config(tmp_path / "late.yaml", output="attitude")
    reference = load_mission(ROOT / "configs" / "missions" / "figure8.yaml")[0]
    own = service_vehicle(load_vehicle_file(vehicle))
    svc = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(vehicle=own)
    se3_gains = load_gains(ROOT / "configs" / "baselines" / "gains.yaml")["se3-integral"]
    for mass_factor in (0.7, 1.0, 1.3):
        overrides = {"plant": {"wind": {"constant_ned_m_s": [2.0, 0.0, 0.0]},
                               "rigid_body": {"mass_kg": 2.0 * mass_factor},
                               "told": {"mass_kg": 2.0, "inertia_kg_m2": [0.0217, 0.0217, 0.040]}}}
        law = fly(NeuroAdaptiveBackstepping(ctrl.law, reference), reference, sim_config=vehicle,
                  sim_overrides=overrides, output="attitude", hold_s=2.0, service_config=svc).metrics()
        se3 = fly(flight_controller("se3-integral", ctrl, reference, se3_gains), reference, sim_config=vehicle,
                  sim_overrides=overrides, output="attitude", hold_s=2.0, service_config=svc).metrics()
        print(f"mass x{mass_factor:g}: law {law['rms_m'] * 100:.2f} cm (tilt {law['max_tilt_deg']:.1f} deg), "
              f"SE(3)+I {se3['rms_m'] * 100:.2f} cm (tilt {se3['max_tilt_deg']:.1f} deg)")
        assert law["ok"] and law["saturated_s"] == 0.0 and law["max_tilt_deg"] < 15.0
        assert law["rms_m"] <= 1.1 * se3["rms_m"]


# Measured (2026-12-25, figure-eight, 2 m/s wind): the 2 kg vehicle with MC_ROLLRATE_K = MC_PITCHRATE_K = 0.3 (0.56
# shipped). The separation rule alone gives w_p 1.86 rad/s: it rides the tilt limit at the told mass (16 cm RMS, 8 s on
# the limit) and 30 % lighter (30 cm). Keeping the margins as flown lowers it to 1.23 rad/s: 2.1 / 0.8 / 2.0 cm RMS at
# 0.7 / 1.0 / 1.3 times the told mass, never on a limit.
def test_tune_lowers_the_bandwidth_until_the_margins_hold_as_flown_through_a_softer_rate_loop(tmp_path):
    from offboard.evaluation.agreement import SweepCase, run_case
    from offboard.tune import REQUIRED_DELAY_MARGIN_S, REQUIRED_MASS_RANGE

    data = yaml.safe_load(description("x500_2kg").read_text())
    data["vehicle"]["params"].update({"MC_ROLLRATE_K": 0.3, "MC_PITCHRATE_K": 0.3})
    vehicle = tmp_path / "x500_soft.yaml"
    vehicle.write_text(yaml.safe_dump(data))
    rule, _ = tune(description("x500_2kg"), tmp_path / "rule.yaml", "attitude")
    d, lines = tune(vehicle, tmp_path / "soft.yaml", "attitude")
    assert d.position_bandwidth_rad_s < 0.8 * rule.position_bandwidth_rad_s
    flown = check_controller(load_controller_config(tmp_path / "soft.yaml", output="attitude"), "attitude",
                             control_rate_hz=100.0, loop_delay_s=0.004,
                             inner_loop=load_vehicle_description(vehicle).inner_loop()).as_flown
    assert flown is not None and flown.delay_margin_s >= REQUIRED_DELAY_MARGIN_S
    assert flown.mass_range[0] <= REQUIRED_MASS_RANGE[0] and flown.mass_range[1] >= REQUIRED_MASS_RANGE[1]
    assert any("through PX4's attitude and rate loops" in line for line in lines)
    faster = rule.position_bandwidth_rad_s / d.position_bandwidth_rad_s  # the rule's gains on the soft vehicle
    for mass_factor in (0.7, 1.0, 1.3):
        ok = run_case(tmp_path / "soft.yaml", vehicle, SweepCase(0, 1.0, mass_factor, 0.0, (2.0, 0.0, 0.0)))
        print(ok.line())
        assert ok.predicted_stable and ok.flies and ok.flight["rms_m"] < 0.06
    bad = run_case(tmp_path / "soft.yaml", vehicle, SweepCase(1, faster, 1.0, 0.0, (2.0, 0.0, 0.0)))
    print(bad.line())
    assert not bad.predicted_stable and not bad.flies


def test_the_shipped_tuned_file_is_what_tune_writes_for_its_vehicle(tmp_path):
    shipped = ROOT / "configs" / "controllers" / "default.yaml"
    p = subprocess.run([str(Path(sys.executable).with_name("offboard")), "tune", "configs/vehicles/default.yaml",
                        "--out", tmp_path / "default.yaml"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "default.yaml").read_text() == shipped.read_text(), (
        "configs/controllers/default.yaml is stale: rerun `offboard tune configs/vehicles/default.yaml --out "
        "configs/controllers/default.yaml`")
