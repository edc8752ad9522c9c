"""Controllers by name from the law's configuration; the law with frozen networks; gains files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from offboard.baselines import (
    FrozenNetworks,
    NabGains,
    Se3Controller,
    Se3Gains,
    load_gains,
    make_controller,
)
from offboard.config import load_config
from offboard.configtools import ConfigError
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.control.names import TRACKING_CONTROLLERS
from offboard.control.types import VehicleState
from offboard.references import MinimumJerk

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "airframe.yaml"


@pytest.fixture(scope="module")
def cfg():
    return load_config(CONFIG)


def _state(position_m) -> VehicleState:
    z = np.zeros(3)
    return VehicleState(np.asarray(position_m, float), z, z, z)


def test_each_name_gives_its_controller(cfg, min_jerk):
    ref = min_jerk([0, 0, 5], [0, 0, 5])
    kinds = {name: type(make_controller(name, cfg, ref)) for name in TRACKING_CONTROLLERS}
    assert kinds == {"nab": NeuroAdaptiveBackstepping, "nab-frozen": FrozenNetworks, "se3": Se3Controller,
                     "se3-integral": Se3Controller}
    assert make_controller("se3-integral", cfg, ref).params.gains.has_integral
    assert not make_controller("se3", cfg, ref).params.gains.has_integral


def test_an_unknown_name_is_refused_naming_the_known_ones(cfg, min_jerk):
    with pytest.raises(ValueError, match="unknown controller 'pid': choose one of nab, nab-frozen, se3, se3-integral"):
        make_controller("pid", cfg, min_jerk([0, 0, 5], [0, 0, 5]))


def test_frozen_networks_keep_zero_weights_where_the_law_learns(cfg, min_jerk):
    ref = min_jerk([0, 0, 5], [1, 1, 6], 0.0, 2.0)
    learning, frozen = make_controller("nab", cfg, ref), make_controller("nab-frozen", cfg, ref)
    for k in range(200):
        frozen.freeze_learning = False  # the service sets it every step: the frozen law ignores it
        a = learning.update(0.01 * k, _state([0.0, 0.0, 5.0]))
        b = frozen.update(0.01 * k, _state([0.0, 0.0, 5.0]))
    assert a.w1_norm > 0.0 and a.w2_norm > 0.0
    assert b.w1_norm == 0.0 and b.w2_norm == 0.0
    assert all(np.all(w == 0.0) for w in frozen.weights)
    assert np.any(frozen.integrals[0] != 0.0)  # the integrals go on
    assert frozen.freeze_learning


def test_frozen_and_learning_law_give_the_same_first_command(cfg, min_jerk):
    ref = min_jerk([0, 0, 5], [1, 1, 6], 0.0, 2.0)
    a = make_controller("nab", cfg, ref).update(0.0, _state([0.2, 0.0, 5.0]))
    b = make_controller("nab-frozen", cfg, ref).update(0.0, _state([0.2, 0.0, 5.0]))
    np.testing.assert_array_equal(a.force_desired_n, b.force_desired_n)


def test_law_gains_replace_the_configurations_position_loop(cfg, min_jerk):
    ctrl = make_controller("nab", cfg, min_jerk([0, 0, 5], [0, 0, 5]), gains=NabGains(2.0, 6.0, 1.5))
    np.testing.assert_array_equal(np.diag(ctrl.law.lambda1), [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(np.diag(ctrl.law.k_r1), [6.0, 6.0, 6.0])
    np.testing.assert_array_equal(np.diag(ctrl.law.k_i1), [1.5, 1.5, 1.5])


def test_law_gains_breaking_theorem_1_are_refused(cfg, min_jerk):
    with pytest.raises(ValueError, match="Theorem 1 needs K_r1 - m\\*Lambda1 > 0"):
        make_controller("nab", cfg, min_jerk([0, 0, 5], [0, 0, 5]), gains=NabGains(3.0, 2.0, 0.5))


def test_gains_of_the_wrong_kind_are_refused(cfg, min_jerk):
    with pytest.raises(ValueError, match="se3 takes Se3Gains"):
        make_controller("se3", cfg, min_jerk([0, 0, 5], [0, 0, 5]), gains=NabGains(1.0, 3.0, 0.5))


def test_a_gains_file_gives_each_listed_controller_its_gains(tmp_path):
    p = tmp_path / "gains.yaml"
    p.write_text("tuning: {search: coordinate}\ncontrollers:\n"
                 "  se3-integral:\n    score: 0.1\n    gains: {k_x_1_s2: [5, 5, 7], k_i_1_s3: [1, 1, 2]}\n"
                 "  nab:\n    gains: {Lambda1: 1.2, K_r1: 3.5, K_i1: 0.6}\n")
    gains = load_gains(p)
    assert set(gains) == {"se3-integral", "nab"}
    assert isinstance(gains["se3-integral"], Se3Gains)
    np.testing.assert_array_equal(gains["se3-integral"].k_x_1_s2, [5.0, 5.0, 7.0])
    np.testing.assert_array_equal(gains["se3-integral"].k_v_1_s, Se3Gains().k_v_1_s)  # unlisted: default
    assert gains["nab"] == NabGains(1.2, 3.5, 0.6)


@pytest.mark.parametrize(("text", "key", "problem"), [
    ("controllers:\n  pid: {gains: {}}\n", "controllers.pid", "unknown controller"),
    ("controllers:\n  se3: {gains: {k_x_1_s2: [1, 0, 1]}}\n", "controllers.se3.gains.k_x_1_s2", "must be > 0"),
    ("controllers:\n  se3: {gains: {k_xx: 1}}\n", "controllers.se3.gains.k_xx", "unknown key"),
    ("controllers:\n  nab: {gains: {Lambda1: 1, K_r1: 3}}\n", "controllers.nab.gains.K_i1", "missing"),
    ("controllers: {}\n", "controllers", "lists no controller"),
])
def test_a_bad_gains_file_is_one_line_naming_the_key(tmp_path, text, key, problem):
    p = tmp_path / "gains.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_gains(p)
    assert f"{p}: {key}: " in str(err.value) and problem in str(err.value)
    assert "\n" not in str(err.value)


def test_the_law_without_a_gains_file_keeps_its_per_axis_gains() -> None:
    cfg = load_config(CONFIG)
    law = cfg.law._replace(lambda1=np.diag([0.8, 1.0, 1.2]), k_r1=np.diag([3.0, 3.5, 4.0]))
    cfg = dataclasses.replace(cfg, law=law)
    for name in ("nab", "nab-frozen"):
        built = make_controller(name, cfg, MinimumJerk(np.zeros(3), np.zeros(3), 0.0, 0.0))
        assert np.array_equal(built.law.lambda1, law.lambda1) and np.array_equal(built.law.k_r1, law.k_r1)
