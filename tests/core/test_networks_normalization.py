"""What the networks see and how fast they learn: inputs relative to the reference and scaled, learning rates, κ and
the weight bound per unit mass and inertia, the bound on by default (off in the paper's own config)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from offboard.config import DEFAULT_WEIGHT_NORM_MAX, load_config, load_controller_config
from offboard.control.law import (
    MEMORY_SIZE,
    OUTPUT_SIZE,
    bound_weights,
    evaluate,
    law_offsets,
    position_loop,
    state_size,
)

ROOT = Path(__file__).resolve().parents[2]


def _controller(tmp_path: Path, name: str = "c.yaml", **changes) -> Path:
    """configs/airframe.yaml's controller section with ``changes`` (nested dicts merged), V from a seed."""
    data = yaml.safe_load((ROOT / "configs" / "airframe.yaml").read_text())
    c = data["controller"]
    c["input_weights"] = {"seed": 3}
    for k, v in changes.items():
        if v is None:
            c.pop(k, None)
        elif isinstance(v, dict):
            c.setdefault(k, {}).update(v)
        else:
            c[k] = v
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"controller": c}))
    return path


def _mu1(law, position_m, reference_m):
    x = np.zeros(12)
    x[0:3] = position_m
    ref = np.zeros(14)
    ref[0:3] = reference_m
    return position_loop(x, ref, np.zeros(state_size(law.v1.shape[1])), law)[3]


def test_relative_inputs_make_the_hidden_layer_the_same_on_the_reference_anywhere(tmp_path):
    rel = load_controller_config(_controller(tmp_path, network_inputs={"position": "relative"})).law
    absolute = load_controller_config(_controller(tmp_path, "a.yaml")).law
    far = np.array([30.0, 20.0, 10.0])
    np.testing.assert_allclose(_mu1(rel, far, far), _mu1(rel, np.zeros(3), np.zeros(3)), rtol=0, atol=1e-15)
    # absolute positions 30 m out drive most sigmoids to 0 or 1
    mu_far = _mu1(absolute, far, far)
    assert np.mean((mu_far < 0.02) | (mu_far > 0.98)) > 0.5
    assert not np.allclose(mu_far, _mu1(absolute, np.zeros(3), np.zeros(3)))


def test_the_length_and_speed_scale_the_position_and_r1_inputs(tmp_path):
    unit = load_controller_config(_controller(tmp_path, network_inputs={"position": "relative"})).law
    double = unit._replace(nn_length_m=2.0, nn_speed_m_s=2.0)
    # Lambda1 = 1/s at rest: e1 = 1 m gives the inputs (-1 m, r1 = 1 m/s); e1 = 2 m with both scales doubled the same
    ref = np.zeros(3)
    np.testing.assert_allclose(_mu1(unit, np.array([-1.0, 0, 0]), ref), _mu1(double, np.array([-2.0, 0, 0]), ref),
                               rtol=0, atol=1e-15)
    other_speed = double._replace(nn_speed_m_s=3.0)
    assert not np.allclose(_mu1(unit, np.array([-1.0, 0, 0]), ref), _mu1(other_speed, np.array([-2.0, 0, 0]), ref))
    scaled = load_controller_config(_controller(tmp_path, "s.yaml", network_inputs={"length_m": 2.0,
                                                                                     "speed_m_s": 3.0})).law
    assert (scaled.nn_length_m, scaled.nn_speed_m_s, scaled.nn_relative_position) == (2.0, 3.0, False)


def _weight_rates(law, scale_w: float) -> np.ndarray:
    """dŴ/dt of both networks (packed) at one state, Ŵ = scale_w × a fixed pattern, with forces scaled by m."""
    L = law.v1.shape[1]
    z = np.zeros(state_size(L))
    _, _, o_w1, _, o_f = law_offsets(L)
    z[o_w1:o_f] = scale_w * np.linspace(-1.0, 1.0, o_f - o_w1)
    x = np.zeros(12)
    x[0], x[3], x[7] = -0.2, 0.1, 0.01
    out, z_dot = np.zeros(OUTPUT_SIZE), np.zeros(state_size(L))
    evaluate(0.0, x, np.zeros(14), 0.0, z, np.zeros(MEMORY_SIZE), law, out, z_dot, True)
    return z_dot[o_w1:o_f]


def test_normalized_learning_rates_learn_the_same_acceleration_at_any_mass(tmp_path):
    # two vehicles that differ only by a factor 50 in mass and inertia, with gains in proportion: with normalized
    # learning rates the weights (forces) learn 50 times faster, i.e. the same acceleration, e-modification included
    light = load_controller_config(_controller(tmp_path, learning_rates="normalized", kappa=0.5)).law
    k = 50.0
    heavy = light._replace(mass_kg=k * light.mass_kg, k_r1=k * light.k_r1, k_i1=k * light.k_i1, k_r2=k * light.k_r2,
                           k_i2=k * light.k_i2, gain1=k * light.gain1, gain2=k * light.gain2,
                           weight_scale1=k * light.weight_scale1, weight_scale2=k * light.weight_scale2)
    L = light.v1.shape[1]
    np.testing.assert_allclose(_weight_rates(heavy, k)[: 3 * L], k * _weight_rates(light, 1.0)[: 3 * L], rtol=1e-9)
    np.testing.assert_allclose(_weight_rates(heavy, k)[3 * L :], k * _weight_rates(light, 1.0)[3 * L :], rtol=1e-9)
    # absolute rates: the heavy vehicle's forces learn at the light one's rate (50 times slower per kg)
    absolute = load_controller_config(_controller(tmp_path, "a.yaml", kappa=0.5)).law
    assert absolute.weight_scale1 == 1.0 and np.allclose(absolute.gain1, light.gain1 / light.weight_scale1)


def test_the_normalized_scales_are_the_mass_and_the_mean_inertia(tmp_path):
    law = load_controller_config(_controller(tmp_path, learning_rates="normalized", mass_kg=2.0,
                                             sigma_kg_m2=[0.02, 0.02, 0.05])).law
    assert law.weight_scale1 == 2.0 and law.weight_scale2 == pytest.approx(0.03)
    np.testing.assert_allclose(law.gain1, 0.02 * 2.0 * np.eye(10))
    np.testing.assert_allclose(law.gain2, 0.02 * 0.03 * np.eye(10))


def test_the_weight_bound_is_on_by_default_and_null_turns_it_off(tmp_path):
    default = load_controller_config(_controller(tmp_path, weight_norm_max=None)).law
    assert default.weight_norm_max == DEFAULT_WEIGHT_NORM_MAX
    off = yaml.safe_load(_controller(tmp_path, "off.yaml").read_text())
    off["controller"]["weight_norm_max"] = None
    (tmp_path / "off.yaml").write_text(yaml.safe_dump(off))
    assert math.isinf(load_controller_config(tmp_path / "off.yaml").law.weight_norm_max)
    # every shipped config has it on; the paper's flight never reaches it (the replication matches the listing)
    for name in ("paper.yaml", "airframe.yaml"):
        assert load_config(ROOT / "configs" / name).law.weight_norm_max == DEFAULT_WEIGHT_NORM_MAX


def test_each_network_is_bounded_in_its_own_units():
    L = 4
    z = np.zeros(state_size(L))
    _, _, o_w1, o_w2, o_f = law_offsets(L)
    z[o_w1:o_w2] = 10.0
    z[o_w2:o_f] = 10.0
    bound_weights(z, L, 2.0, 3.0, 0.5)  # ||W1|| <= 6, ||W2|| <= 1
    assert np.linalg.norm(z[o_w1:o_w2]) == pytest.approx(6.0)
    assert np.linalg.norm(z[o_w2:o_f]) == pytest.approx(1.0)
    z[o_w1:o_w2] = 0.1
    before = z.copy()
    bound_weights(z, L, math.inf, 3.0, 0.5)
    np.testing.assert_array_equal(z, before)


def _heading_step(law, heading_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The law's outputs and dz/dt at rest, heading ``heading_rad``, on a reference heading south (ψ_d = π)."""
    L = law.v1.shape[1]
    z = np.zeros(state_size(L))
    _, _, o_w1, _, o_f = law_offsets(L)
    z[o_w1:o_f] = 0.5 * np.linspace(-1.0, 1.0, o_f - o_w1)
    x = np.zeros(12)
    x[0], x[3], x[6] = -0.2, 0.1, heading_rad
    ref = np.zeros(14)
    ref[12] = math.pi
    out, z_dot = np.zeros(OUTPUT_SIZE), np.zeros(state_size(L))
    evaluate(0.0, x, ref, math.pi, z, np.zeros(MEMORY_SIZE), law, out, z_dot, True)
    return out, z_dot


def test_relative_inputs_see_the_heading_error_wrapped_so_crossing_south_changes_nothing(tmp_path):
    """Heading 179.9° and −179.9° are 0.2° apart: with relative inputs the networks see ψ − ψ_d wrapped and the law
    answers both alike; with the printed inputs the measured ψ jumps by 2π and the networks' answer with it."""
    rel = load_controller_config(_controller(tmp_path, network_inputs={"position": "relative"})).law
    absolute = load_controller_config(_controller(tmp_path, "a.yaml")).law
    east, west = math.pi - 0.0017, -math.pi + 0.0017
    jumps = {}
    for name, law in (("relative", rel), ("absolute", absolute)):
        (out_e, zd_e), (out_w, zd_w) = _heading_step(law, east), _heading_step(law, west)
        jumps[name] = (float(np.max(np.abs(zd_e - zd_w))) / float(np.max(np.abs(zd_e))),
                       float(np.max(np.abs(out_e - out_w))))
    assert jumps["relative"][0] < 1e-2 < jumps["absolute"][0], jumps  # what the networks learn
    assert jumps["relative"][1] < 0.2 * jumps["absolute"][1], jumps  # what the law commands
