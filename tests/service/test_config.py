from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offboard.config import load_config
from offboard.configtools import REPO_ROOT, ConfigError
from offboard.service.config import DEFAULT_SERVICE_CONFIG, VehicleModel, load_service_config


def test_shipped_service_config_loads() -> None:
    cfg = load_service_config(DEFAULT_SERVICE_CONFIG)
    assert cfg.output == "attitude" and cfg.max_rate_hz == 100.0 and cfg.vehicle.hover_thrust == 0.5
    assert cfg.controller_config is not None and cfg.controller_config.is_file()


def test_unknown_key_is_a_one_line_error(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text("loop:\n  max_rate: 100\n")
    with pytest.raises(ConfigError) as info:
        load_service_config(p)
    assert str(info.value).startswith(f"{p}: loop.max_rate: unknown key")


def test_a_vehicle_key_points_to_the_run_flag_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "s.yaml").write_text("vehicle: vehicles/v.yaml\n")
    with pytest.raises(ConfigError, match="vehicle: the service's vehicle is a vehicle file given to offboard run "
                                          "--vehicle") as info:
        load_service_config(tmp_path / "s.yaml")
    assert "\n" not in str(info.value)


def test_published_parameters_set_the_normalization_of_each_output_and_nothing_else() -> None:
    v = VehicleModel(mass_kg=2.0, max_thrust_n=40.0)
    published = {"MPC_THR_HOVER": 0.62, "SIM_THR_MAX_N": 31.0, "SIM_TAU_MAX_R": 1.0, "SIM_TAU_MAX_P": 1.1,
                 "SIM_TAU_MAX_Y": 0.3}
    att = v.with_published(published, "attitude")
    assert att.hover_thrust == 0.62 and att.max_thrust_n == 40.0 and att.mass_kg == 2.0
    tq = v.with_published(published, "torque")
    assert tq.hover_thrust == 0.5 and tq.max_thrust_n == 31.0 and list(tq.max_torque_nm) == [1.0, 1.1, 0.3]
    # not believed, or missing: this model's own
    assert v.with_published({"MPC_THR_HOVER": 0.99}, "attitude") is v
    assert v.with_published({"SIM_THR_MAX_N": 31.0}, "torque") is v
    assert v.with_published({**published, "SIM_TAU_MAX_Y": 0.0}, "torque") is v
    # the max thrust model reads no hover thrust
    m = VehicleModel(thrust_model="max")
    assert m.with_published(published, "attitude") is m


def _position_poles_rad_s(path: Path) -> np.ndarray:
    """Poles of the law's position loop on a double integrator: −Λ1 and the roots of
    m s² + (K_r1 − mΛ1) s + K_i1 (diagonal gains, north axis)."""
    law = load_config(path).law
    m = law.mass_kg
    lam, k_r, k_i = law.lambda1[0, 0], law.k_r1[0, 0], law.k_i1[0, 0]
    return np.concatenate([[-lam], np.roots([m, k_r - m * lam, k_i])])


def test_default_controller_gains_keep_the_position_loop_below_a_third_of_px4_attitude_bandwidth() -> None:
    cfg = load_service_config(DEFAULT_SERVICE_CONFIG)
    assert cfg.controller_config is not None and cfg.controller_config.name == "airframe.yaml"
    px4_attitude_bandwidth_rad_s = 6.5  # MC_ROLL_P = MC_PITCH_P default
    fast = float(np.max(np.abs(_position_poles_rad_s(cfg.controller_config))))
    assert fast <= px4_attitude_bandwidth_rad_s / 3.0, f"fastest position pole {fast:.2f} rad/s"
    # the paper's gains would not be: a pole near 14 rad/s
    paper_fast = float(np.max(np.abs(_position_poles_rad_s(REPO_ROOT / "configs" / "paper.yaml"))))
    assert paper_fast > px4_attitude_bandwidth_rad_s


def test_airframe_gains_differ_from_the_paper_only_in_the_position_loop() -> None:
    paper = load_config(REPO_ROOT / "configs" / "paper.yaml")
    airframe = load_config(REPO_ROOT / "configs" / "airframe.yaml")
    assert np.allclose(airframe.law.k_r1, 3.0 * np.eye(3)) and np.allclose(airframe.law.k_i1, 0.5 * np.eye(3))
    assert np.allclose(paper.law.k_r1, 15.0 * np.eye(3)) and np.allclose(paper.law.k_i1, 5.0 * np.eye(3))
    same = paper.law._replace(k_r1=airframe.law.k_r1, k_i1=airframe.law.k_i1)
    for name, a, b in zip(same._fields, same, airframe.law, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b)), name
    assert np.array_equal(paper.reference.end_m, airframe.reference.end_m)
    for name, a, b in zip(paper.plant._fields, paper.plant, airframe.plant, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b)), name
