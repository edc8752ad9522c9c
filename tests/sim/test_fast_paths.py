"""The emulator's fast paths (compiled inner loops and gust, the streams' one walk) do what the Python code they
stand in for does, to the bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge.config import load_sim_config
from sim_bridge.streams import Streams
from sim_bridge.vehicle import Vehicle

from .conftest import attitude_sp, command
from .flight_trace import flight_trace


@pytest.mark.parametrize("config", ["configs/vehicles/default.yaml", "configs/vehicles/ideal.yaml"])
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


def test_compiled_inner_loops_fly_body_rate_setpoints_as_the_python_loops():
    # attitude ignored (type_mask 128): the rate loop and the mixer alone, from the setpoint's rates
    def fly(fused: bool) -> np.ndarray:
        v = Vehicle(load_sim_config("configs/vehicles/default.yaml", {"vehicle": {"estimator_init_s": 0.0}}))
        v.loops.fused = fused
        command(v, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        attitude_sp(v, 0.6, type_mask=128, rates=(0.0, 0.0, 0.0))
        command(v, mav.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        states = []
        for k in range(500):
            attitude_sp(v, 0.6, type_mask=128, rates=(0.3 * math.sin(0.02 * k), -0.2, 0.1))
            v.step()
            states.append(np.concatenate((v.true_state().position_ned_m, v.true_state().q_ned_frd,
                                          v.loops.torque_sp, v.loops.rate_ctrl.integral)))
        return np.array(states)

    compiled, python = fly(True), fly(False)
    assert np.abs(compiled[-1, :3]).max() > 0.1  # it flew
    np.testing.assert_array_equal(compiled, python)


def test_a_due_state_stream_with_nothing_new_goes_out_with_the_next_sample_not_an_interval_later():
    # Streams.poll's one walk over the streams keeps PX4's rule: a stream sends on a topic update, so a stream
    # due while its sample is unchanged waits for the next sample (and the walk stays on for it)
    sample = [0]
    streams = Streams({"ODOMETRY": 100.0, "SYS_STATUS": 1.0}, lambda name: name,
                      lambda name: sample[0] if name == "ODOMETRY" else None)
    assert streams.poll(0.0) == ["ODOMETRY", "SYS_STATUS"]
    assert streams.poll(0.010) == []      # due, nothing new
    assert streams.poll(0.011) == []
    sample[0] = 1
    assert streams.poll(0.012) == ["ODOMETRY"]  # the new sample goes out at once
    assert streams.poll(0.020) == []      # due again (0.010 + 0.010), nothing new
    sample[0] = 2
    assert streams.poll(0.024) == ["ODOMETRY"]
    assert streams.poll(1.0) == ["SYS_STATUS"]
