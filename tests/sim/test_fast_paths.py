"""The emulator's compiled fast paths fly the same flight, to the bit, as the Python code they stand in for."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.config import load_sim_config

from .flight_trace import flight_trace


@pytest.mark.parametrize("config", ["configs/sim/default.yaml", "configs/sim/ideal.yaml"])
def test_compiled_inner_loops_fly_the_python_loops_flight_to_the_bit(config):
    # attitude (with rates and thrust), position and actuator setpoints, takeoff and hold: same bytes, same truth
    assert flight_trace(config, seconds=24.0, fused=True) == flight_trace(config, seconds=24.0, fused=False)


def test_compiled_gust_is_the_gauss_markov_recursion_on_the_seeded_draws():
    # gust_k+1 = a gust_k + sqrt(1 - a²) σ n_k, a = exp(-h / τ), n_k the seed's standard normals three at a time;
    # the wind the plant flies in is the constant wind plus that gust
    cfg = load_sim_config(None, {"plant": {"ground_contact": False, "wind": {
        "constant_ned_m_s": [1.5, -0.5, 0.2], "gust_std_m_s": 0.8, "gust_time_constant_s": 2.0, "seed": 42}}})
    plant = cfg.build_plant()
    h = cfg.plant.dt_s
    a = math.exp(-h / 2.0)
    draws = np.random.default_rng(42).standard_normal((300, 3))
    gust = np.zeros(3)
    for k in range(300):
        plant.step(h, 15.0, np.zeros(3))
        gust = a * gust + math.sqrt(1.0 - a * a) * 0.8 * draws[k]
        np.testing.assert_array_equal(plant.wind_ned_m_s(), np.array([1.5, -0.5, 0.2]) + gust)
    assert np.abs(gust).max() > 0.1  # the gusts are there
