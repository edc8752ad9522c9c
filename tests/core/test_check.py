"""Theorem 1 with the controller's J, the law linearized at hover (offboard.analysis), and ``offboard check``,
``offboard replicate --force`` and ``offboard run --force`` through the console script."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from offboard.analysis import (
    FlownLoop,
    InnerLoop,
    attitude_loop_poles,
    attitude_output_poles,
    check_controller,
    nominal_plant,
    position_loop_poles,
    sampled_attitude_output,
    sampled_torque_output,
    torque_output_poles,
)
from offboard.config import controller_inertia, load_config, load_controller_config, theorem1_margins
from offboard.configtools import ConfigError
from offboard.dynamics.paper_plant import CORIOLIS_CHRISTOFFEL

REPO = Path(__file__).resolve().parents[2]
PAPER_YAML = REPO / "configs" / "paper.yaml"
AIRFRAME_YAML = REPO / "configs" / "airframe.yaml"
OFFBOARD = Path(sys.executable).with_name("offboard")
TIMEOUT_S = 300.0  # a first call compiles the closed loop's kernels
FIRST_ORDER = InnerLoop.first_order(6.5)  # PX4's default MC_ROLL_P as a first-order attitude loop


def offboard(*args: object, timeout_s: float = TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(OFFBOARD), *map(str, args)], capture_output=True, text=True, timeout=timeout_s,
                          stdin=subprocess.DEVNULL)


def write_config(tmp_path: Path, controller: dict, *, only_controller: bool = False, name: str = "c.yaml",
                 **sections: dict) -> Path:
    """configs/paper.yaml with ``controller`` keys replaced (and other sections updated), its weights copied."""
    data = yaml.safe_load(PAPER_YAML.read_text())
    data["controller"].update(controller)
    for key, value in sections.items():
        data[key].update(value)
    if only_controller:
        data = {"controller": data["controller"]}
    (tmp_path / "weights").mkdir(exist_ok=True)
    for f in ("v1.csv", "v2.csv"):
        shutil.copy(PAPER_YAML.parent / "weights" / f, tmp_path / "weights" / f)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _sorted(values):
    return np.sort_complex(np.asarray(values, dtype=complex))


# ------------------------------------------------------------------------------------------- Theorem 1


def test_controller_inertia_at_hover_is_the_body_inertia_in_angle_order_z_y_x():
    sigma = np.diag([1.0, 2.0, 3.0])  # Ixx, Iyy, Izz
    np.testing.assert_allclose(controller_inertia(np.zeros(3), sigma), np.diag([3.0, 2.0, 1.0]), atol=1e-15)
    # it does not depend on psi
    for psi in (-3.0, -1.57, 0.7, 2.0):
        np.testing.assert_allclose(controller_inertia(np.array([psi, 0.3, -0.2]), sigma),
                                   controller_inertia(np.array([0.0, 0.3, -0.2]), sigma), atol=1e-14)


def test_theorem1_is_checked_with_the_controllers_j_and_a_set_that_holds_there_is_accepted(tmp_path):
    # K_r2 - J Lambda2 at hover: diag(4, 3, 2) - diag(Izz, Iyy, Ixx) = I > 0. The paper's printed T_eta at
    # psi = 90 deg swaps Iyy and Izz (diag(2, 3, 1)) and would refuse the set ("fails at psi=1.57").
    ctrl = {"sigma_kg_m2": [1.0, 2.0, 3.0], "Lambda2": 1.0, "K_r2": [4.0, 2.5, 2.0],
            "attitude_envelope": {"max_tilt_rad": 0.2}}
    cfg = load_controller_config(write_config(tmp_path, ctrl))
    m1, m2, _ = theorem1_margins(cfg.law.k_r1, cfg.law.lambda1, cfg.law.mass_kg, cfg.law.k_r2, cfg.law.lambda2,
                                 cfg.sigma_kg_m2, 0.2)
    assert m1 == pytest.approx(14.0) and 0.2 < m2 < 0.5, m2


def test_theorem1_failure_names_theta_and_phi_of_the_worst_attitude(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_controller_config(write_config(tmp_path, {"Lambda2": 2.0}))
    msg = str(info.value)
    assert "controller.K_r2: Theorem 1 needs K_r2 - J(eta)*Lambda2 > 0 over |theta|, |phi| <= 1.2 rad" in msg
    assert "phi=" in msg and "psi" not in msg and "\n" not in msg


# ------------------------------------------------------------------------------------------- linearization


def test_position_loop_poles_are_minus_lambda1_and_the_roots_of_its_quadratic():
    law = load_controller_config(AIRFRAME_YAML).law
    law = law._replace(gain1=0.0 * law.gain1)  # the networks off: the loop is the textbook one
    poles, neutral = position_loop_poles(law)
    # m s^2 + (K_r1 - m Lambda1) s + K_i1 = s^2 + 2 s + 0.5, and -Lambda1 = -1, on each of the three axes
    expected = np.repeat(np.concatenate([np.roots([1.0, 2.0, 0.5]), [-1.0]]), 3)
    np.testing.assert_allclose(_sorted(poles), _sorted(expected), atol=1e-6)
    assert neutral == 0


def test_attitude_loop_poles_are_the_roots_of_each_angles_cubic_with_the_hover_inertia():
    law = load_controller_config(PAPER_YAML).law
    law = law._replace(k_r2=np.diag([4.0, 5.0, 6.0]), k_i2=np.diag([1.0, 2.0, 0.5]), lambda2=np.diag([1.0, 0.5, 2.0]))
    sigma = np.diag([0.5, 0.7, 0.9])  # Ixx, Iyy, Izz: psi sees Izz, theta Iyy, phi Ixx
    poles, _ = attitude_loop_poles(law, sigma)
    expected = []
    for j, kr, ki, lam in zip((0.9, 0.7, 0.5), (4.0, 5.0, 6.0), (1.0, 2.0, 0.5), (1.0, 0.5, 2.0), strict=True):
        expected.extend(np.roots([j, kr, kr * lam + ki, ki * lam]))  # J s^3 + K_r s^2 + (K_r L + K_i) s + K_i L
    np.testing.assert_allclose(_sorted(poles), _sorted(expected), atol=1e-9)


def test_torque_output_reproduces_the_unstable_pair_of_seed_notes_item_7_at_lambda_1_5():
    cfg = load_config(PAPER_YAML)
    plant = cfg.plant._replace(uncertainty_xyz_gain=0.0, uncertainty_eta_gain=0.0, coriolis=CORIOLIS_CHRISTOFFEL)
    I3 = np.eye(3)
    for lam, pole in ((1.0, -0.225 + 6.74j), (1.5, 0.168 + 6.91j)):
        law = cfg.law._replace(lambda1=lam * I3, lambda2=lam * I3, gain1=0 * cfg.law.gain1, gain2=0 * cfg.law.gain2)
        poles, _ = torque_output_poles(law, plant)
        assert abs(poles[0] - pole) < 0.01, poles[0]


def test_learning_networks_add_their_outputs_as_states_and_a_neutral_direction_per_axis():
    ctrl = load_controller_config(PAPER_YAML)
    poles, neutral = position_loop_poles(ctrl.law)
    # y1 = W1^T mu0 integrates c r1 beside K_i1's integral, c = mu0^T F1 mu0 = 10 * 0.5^2 * 0.02 = 0.05: the position
    # loop is s^2 + 14 s + (5 + 0.05) and -1, and the split of the steady force between the two is neutral
    assert neutral == 3
    expected = np.repeat([-1.0, *np.roots([1.0, 14.0, 5.05])], 3)
    np.testing.assert_allclose(_sorted(poles), _sorted(expected), atol=1e-6)


def test_attitude_output_is_unstable_with_a_slow_inner_loop_and_stable_with_a_fast_one():
    law = load_controller_config(PAPER_YAML).law
    assert attitude_output_poles(law, 1.0)[0][0].real > 0.05
    assert attitude_output_poles(law, 6.5)[0][0].real < -0.05


# ------------------------------------------------------------------------------ the attitude output as flown
def test_sampled_fast_and_on_time_the_loop_is_the_continuous_one():
    law = load_controller_config(AIRFRAME_YAML, output="attitude").law
    slowest = attitude_output_poles(law, 6.5)[0][0]
    loop = sampled_attitude_output(law, FIRST_ORDER, 2000.0, 0.0)
    assert loop.stable
    assert loop.slowest_rad_s.real == pytest.approx(slowest.real, rel=0.02)
    assert abs(loop.slowest_rad_s.imag) == pytest.approx(abs(slowest.imag), rel=0.02)


def test_sampled_fast_and_on_time_the_torque_loop_is_the_continuous_one():
    ctrl = load_controller_config(PAPER_YAML)
    slowest = torque_output_poles(ctrl.law, nominal_plant(ctrl))[0][0]
    loop = sampled_torque_output(ctrl.law, nominal_plant(ctrl), 2000.0, 0.0)
    assert loop.slowest_rad_s.real == pytest.approx(slowest.real, rel=0.05)
    assert abs(loop.slowest_rad_s.imag) == pytest.approx(abs(slowest.imag), rel=0.02)


# Measured: Section V's gains with Lambda1 = Lambda2 = 0.9 / 1.05 fly the paper's plant at 100 Hz (4 ms late) and
# diverge (the emulator, figure-eight); continuous, both are stable (-0.31 and -0.18 1/s); sampled, 0.9988 and 1.0001.
def test_the_torque_output_as_flown_is_unstable_where_the_continuous_loop_is_not():
    ctrl = load_controller_config(PAPER_YAML)
    for lam, flies in ((0.9, True), (1.05, False)):
        law = ctrl.law._replace(lambda1=np.eye(3) * lam, lambda2=np.eye(3) * lam)
        assert torque_output_poles(law, nominal_plant(ctrl))[0][0].real < 0.0
        assert sampled_torque_output(law, nominal_plant(ctrl), 100.0, 0.004).stable is flies


def test_the_delay_margin_is_what_the_delay_leaves_of_it():
    law = load_controller_config(AIRFRAME_YAML, output="attitude").law
    on_time = FlownLoop(law, 100.0, FIRST_ORDER).delay_margin_s(0.0)
    late = FlownLoop(law, 100.0, FIRST_ORDER).delay_margin_s(0.03)
    assert 0.03 < on_time < 0.5
    assert late == pytest.approx(on_time - 0.03, abs=0.002)
    assert not sampled_attitude_output(law, FIRST_ORDER, 100.0, on_time + 0.005).stable


def test_a_late_loop_is_stable_on_a_narrower_range_of_masses():
    law = load_controller_config(AIRFRAME_YAML, output="attitude").law
    late_s = 0.8 * FlownLoop(law, 100.0, FIRST_ORDER).delay_margin_s(0.0)  # most of the margin used
    light_on_time, heavy_on_time = FlownLoop(law, 100.0, FIRST_ORDER).mass_range(0.0)
    light_late, heavy_late = FlownLoop(law, 100.0, FIRST_ORDER).mass_range(late_s)
    assert light_on_time < light_late < 1.0 <= heavy_late <= heavy_on_time
    assert not sampled_attitude_output(law, FIRST_ORDER, 100.0, late_s, 0.95 * light_late).stable
    assert sampled_attitude_output(law, FIRST_ORDER, 100.0, late_s, 1.05 * light_late).stable


def test_check_vehicle_reports_the_loop_as_flown_and_fails_it_when_too_late(tmp_path):
    out = tmp_path / "x500.yaml"
    tuned = subprocess.run([str(OFFBOARD), "tune", REPO / "configs" / "vehicles" / "x500_2kg.yaml", "--out", out],
                           capture_output=True, text=True, timeout=TIMEOUT_S)
    assert tuned.returncode == 0, tuned.stderr
    vehicle = REPO / "configs" / "vehicles" / "x500_2kg.yaml"
    ok = subprocess.run([str(OFFBOARD), "check", out, "--output", "attitude", "--vehicle", vehicle],
                        capture_output=True, text=True, timeout=TIMEOUT_S)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "as flown (sampled at 100 Hz, the loop 4 ms late" in ok.stdout and "delay margin" in ok.stdout
    late = subprocess.run([str(OFFBOARD), "check", out, "--output", "attitude", "--vehicle", vehicle,
                           "--link-delay-ms", "150"], capture_output=True, text=True, timeout=TIMEOUT_S)
    assert late.returncode == 1, late.stdout + late.stderr
    assert late.stdout.strip().splitlines()[-1].strip().startswith("UNSTABLE as flown: sampled at 100 Hz")
    bad = subprocess.run([str(OFFBOARD), "check", out, "--link-delay-ms", "-5"], capture_output=True, text=True,
                         timeout=TIMEOUT_S)
    assert bad.returncode == 2 and "--link-delay-ms" in bad.stderr and "Traceback" not in bad.stderr


def test_zero_integral_gains_leave_no_integral_states_and_no_zero_poles(tmp_path):
    ctrl = load_controller_config(write_config(tmp_path, {"K_i1": 0, "K_i2": 0, "F1": 0, "F2": 0}))
    report = check_controller(ctrl, "torque")
    assert report.ok
    for loop in report.loops:
        assert loop.neutral == 0 and np.all(np.abs(loop.poles) > 1e-3), (loop.name, loop.poles)
    # without K_i1 the position loop is -Lambda1 and the roots of m s^2 + (K_r1 - m Lambda1) s = s (s + 14): -14
    np.testing.assert_allclose(_sorted(report.loops[0].poles), _sorted(np.repeat([-1.0, -14.0], 3)), atol=1e-6)


# ------------------------------------------------------------------------------------------- offboard check


def test_check_prints_the_margins_the_poles_of_each_loop_and_an_ok_verdict(tmp_path):
    cfg = write_config(tmp_path, {}, only_controller=True)  # a controller section alone is enough
    proc = offboard("check", cfg, "--output", "attitude", "--inner-bandwidth", "6.5")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "K_r1 - m*Lambda1 smallest eigenvalue 14" in out
    assert "K_r2 - J(eta)*Lambda2 smallest eigenvalue" in out
    for loop in ("position loop: stable", "attitude loop (not flown with this output)", "attitude output: stable"):
        assert loop in out
    assert out.strip().splitlines()[-1].strip().startswith("OK: Theorem 1 holds and the attitude output is stable")


def test_check_with_a_slow_inner_loop_exits_1_naming_the_unstable_pole():
    proc = offboard("check", PAPER_YAML, "--output", "attitude", "--inner-bandwidth", "1")
    assert proc.returncode == 1, proc.stderr
    last = proc.stdout.strip().splitlines()[-1].strip()
    assert last.startswith("UNSTABLE: the attitude output linearized at hover has a pole at +0.137+3.87j")


def test_check_without_output_checks_both_and_fails_for_an_unstable_torque_loop(tmp_path):
    cfg = write_config(tmp_path, {"Lambda1": 1.5, "Lambda2": 1.5})
    proc = offboard("check", cfg)
    assert proc.returncode == 1, proc.stderr
    assert "attitude output" in proc.stdout and "torque output: UNSTABLE" in proc.stdout
    assert "UNSTABLE: the torque output linearized at hover has a pole at +0.171+6.91j" in proc.stdout


def test_check_help_and_bad_input_are_one_line_errors(tmp_path):
    proc = offboard("check", "--help")
    assert proc.returncode == 0 and proc.stdout.startswith("usage: offboard check")
    for args, text in (((PAPER_YAML, "--inner-bandwidth", "0"), "--inner-bandwidth must be finite and > 0"),
                       ((PAPER_YAML, "--output", "torque", "--inner-bandwidth", "5"), "goes with --output attitude"),
                       ((tmp_path / "absent.yaml",), "file not found"),
                       ((write_config(tmp_path, {"K_i1": -1.0}),), "controller.K_i1: must be symmetric positive "
                                                                   "semidefinite")):
        proc = offboard("check", *args)
        err = proc.stderr.strip()
        assert proc.returncode == 2 and "Traceback" not in err and "\n" not in err and text in err, err


# ------------------------------------------------------------------------------------------- --force


def test_replicate_refuses_an_unstable_linearization_unless_force(tmp_path):
    cfg = write_config(tmp_path, {"Lambda1": 1.5, "Lambda2": 1.5}, simulation={"duration_s": 1.0})
    proc = offboard("replicate", "--config", cfg, "--no-figures", "--out", tmp_path / "refused")
    err = proc.stderr.strip()
    assert proc.returncode == 2 and "\n" not in err, err
    assert "torque output" in err and "pole at +0.171+6.91j" in err and "--force" in err
    assert not (tmp_path / "refused" / "metrics.json").exists()
    proc = offboard("replicate", "--config", cfg, "--no-figures", "--force", "--out", tmp_path / "forced")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "forced" / "metrics.json").exists()


def test_run_refuses_an_unstable_linearization_unless_force(tmp_path):
    from tests.cli.conftest import SERVICE_YAML, free_udp_port

    controller = write_config(tmp_path, {"Lambda1": 1.5, "Lambda2": 1.5}, name="unstable.yaml")
    service = yaml.safe_load(SERVICE_YAML.read_text())
    service["controller_config"] = str(controller)
    service["mission"]["discovery_timeout_s"] = 0.5
    service_yaml = tmp_path / "service.yaml"
    service_yaml.write_text(yaml.safe_dump(service))
    port = free_udp_port()
    base = ("run", "--config", service_yaml, "--output", "torque", "--udp", f"127.0.0.1:{port}",
            "--log-dir", tmp_path / "logs")
    proc = offboard(*base)
    err = proc.stderr.strip()
    assert proc.returncode == 2 and "\n" not in err, err
    assert "unstable.yaml linearized at hover has a pole at +0.171+6.91j" in err and "--force" in err
    # with --force the check is skipped: the service starts and looks for a vehicle (there is none here)
    proc = offboard(*base, "--force")
    assert "linearized at hover" not in proc.stderr
    assert f"offboard run: udpin://127.0.0.1:{port}, output torque" in proc.stdout, (proc.stdout, proc.stderr)
    assert "timed out after 0.5 s waiting for a PX4 or ArduPilot heartbeat" in proc.stdout
    assert proc.returncode == 1
