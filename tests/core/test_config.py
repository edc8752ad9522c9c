"""Config loading: every mistake is one line naming the file and the key."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from offboard.config import load_config
from offboard.configtools import ConfigError

PAPER_YAML = Path(__file__).resolve().parents[2] / "configs" / "paper.yaml"


def _write(tmp_path, mutate):
    data = yaml.safe_load(PAPER_YAML.read_text())
    mutate(data)
    (tmp_path / "weights").mkdir(exist_ok=True)
    for name in ("v1.csv", "v2.csv"):
        shutil.copy(PAPER_YAML.parent / "weights" / name, tmp_path / "weights" / name)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _error(tmp_path, mutate):
    with pytest.raises(ConfigError) as info:
        load_config(_write(tmp_path, mutate))
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def test_paper_yaml_holds_section_v(paper_cfg):
    law, plant = paper_cfg.law, paper_cfg.plant
    np.testing.assert_array_equal(plant.sigma_kg_m2, np.diag([5.0, 5.0, 5.0]))
    assert (plant.mass_kg, plant.gravity_m_s2, law.kappa) == (1.0, 9.81, 0.01)
    np.testing.assert_array_equal(law.gain1, 0.02 * np.eye(10))
    np.testing.assert_array_equal(law.k_r1, 15 * np.eye(3))
    np.testing.assert_array_equal(law.k_i2, 5 * np.eye(3))
    np.testing.assert_array_equal(law.lambda1, np.eye(3))
    assert law.v1.shape == (12, 10) and law.v2.shape == (9, 10)
    np.testing.assert_array_equal(paper_cfg.reference.end_m, [20, 5, 10])
    assert (paper_cfg.duration_s, paper_cfg.dt_s, paper_cfg.reference.tf_s) == (60.0, 0.01, 60.0)


def test_unknown_key_is_named(tmp_path):
    msg = _error(tmp_path, lambda d: d["controller"].update(K_r3=1.0))
    assert "controller.K_r3: unknown key" in msg


def test_misspelt_top_level_section_is_named(tmp_path):
    msg = _error(tmp_path, lambda d: d.update(trajectroy={}))
    assert "trajectroy: unknown key" in msg


def test_wrong_shape_is_named(tmp_path):
    msg = _error(tmp_path, lambda d: d["controller"].update(K_r1=[1.0, 2.0]))
    assert "controller.K_r1" in msg and "shape" in msg


def test_gain_that_is_not_positive_definite_is_named(tmp_path):
    msg = _error(tmp_path, lambda d: d["controller"].update(K_r2=[5.0, -1.0, 5.0]))
    assert "controller.K_r2: must be symmetric positive definite" in msg
    msg = _error(tmp_path, lambda d: d["controller"].update(K_i2=[5.0, -1.0, 5.0]))
    assert "controller.K_i2: must be symmetric positive semidefinite (0 turns it off)" in msg


def test_theorem1_position_condition_is_checked(tmp_path):
    msg = _error(tmp_path, lambda d: d["controller"].update(Lambda1=20.0))
    assert "controller.K_r1: Theorem 1 needs K_r1 - m*Lambda1 > 0" in msg


def test_theorem1_attitude_condition_is_checked_over_the_envelope(tmp_path):
    # J = 5 T^T T has eigenvalues 5 (1 +- sin phi) and 5: 15 - 5 (1 + |sin phi|) 2 > 0 fails once |sin phi| > 0.5
    msg = _error(tmp_path, lambda d: d["controller"].update(Lambda2=2.0))
    assert "controller.K_r2: Theorem 1 needs K_r2 - J(eta)*Lambda2 > 0" in msg
    load_config(_write(tmp_path, lambda d: (d["controller"].update(Lambda2=2.0),
                                            d["controller"]["attitude_envelope"].update(max_tilt_rad=0.4))))


def test_missing_weight_file_is_named(tmp_path):
    msg = _error(tmp_path, lambda d: d["controller"]["input_weights"].update(v1_csv="nope.csv"))
    assert "controller.input_weights.v1_csv: file not found" in msg


def test_wrong_type_and_bad_timing_are_named(tmp_path):
    assert "plant.mass_kg: must be a number" in _error(tmp_path, lambda d: d["plant"].update(mass_kg="heavy"))
    assert "simulation.dt_s: must divide" in _error(tmp_path, lambda d: d["simulation"].update(dt_s=0.007))
    assert "controller.mode: must be one of" in _error(tmp_path, lambda d: d["controller"].update(mode="fast"))


def test_missing_file_and_invalid_yaml(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_config(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: [1, 2\n")
    with pytest.raises(ConfigError, match="invalid YAML at line"):
        load_config(bad)


def test_seed_draws_uniform_weights_in_minus_one_one(tmp_path):
    cfg = load_config(_write(tmp_path, lambda d: d["controller"].update(input_weights={"seed": 3})))
    assert cfg.law.v1.shape == (12, 10) and np.abs(cfg.law.v1).max() <= 1.0
    assert not np.array_equal(cfg.law.v1, load_config(PAPER_YAML).law.v1)
