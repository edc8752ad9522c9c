"""px4-position tuned by the one procedure: its search space within PX4's ranges, the poles of PX4's cascade,
its gains in a gains file, and the gains made the vehicle's parameters in an offline flight."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from offboard.baselines import load_gains
from offboard.baselines.px4_position import PARAM_NAMES, Px4PositionGains, param_specs, px4_position_poles
from offboard.baselines.tuning import (
    DEFAULT_CONTROLLER_CONFIG,
    SPACES,
    gains_from_values,
    position_loop_poles,
    values_from_gains,
    within_bandwidth,
)
from offboard.config import load_config
from offboard.configtools import ConfigError
from offboard.evaluation.flight import controller_sim_overrides, flight_controller, flight_sim_config, fly
from sim_bridge.control import PositionController, PositionGains, PositionSetpoint
from sim_bridge.vehicle import Vehicle

PX4 = "px4-position"
# Soft horizontal gains at PX4's lower limits: a slow, loose position loop (still within the bandwidth limit)
BAD = Px4PositionGains(0.1, 1.0, 1.2, 0.05, 4.0, 2.0)


def test_the_px4_search_space_is_the_six_mpc_gains_within_px4s_own_ranges():
    specs = param_specs()
    space = SPACES[PX4]
    assert [p.name for p in space] == list(PARAM_NAMES.values())
    for p in space:
        s = specs[p.name]
        assert s.min_value <= p.low < p.high <= s.max_value, p
        assert p.low > 0.0  # a log-scale search
        assert p.low <= s.value <= p.high  # PX4's default is a point of the box (the search's start)
    rng = np.random.default_rng(0)
    for _ in range(20):
        point = [math.exp(rng.uniform(math.log(p.low), math.log(p.high))) for p in space]
        gains = gains_from_values(PX4, point, mass_kg=1.5)
        assert isinstance(gains, Px4PositionGains)
        gains.check()
        np.testing.assert_allclose(values_from_gains(PX4, gains, 1.5), point, rtol=1e-12)


def _cascade_error(gains: Px4PositionGains, step_m: float, t_s: np.ndarray) -> np.ndarray:
    """The north error of the emulator's position controller on a double integrator after a step of the
    position setpoint (dt = 1 ms; small enough for no tilt or thrust limit)."""
    ctrl = PositionController(PositionGains(gains.xy_p_1_s, gains.z_p_1_s, gains.xy_vel_p_1_s, gains.xy_vel_i_1_s2,
                                            gains.z_vel_p_1_s, gains.z_vel_i_1_s2, 12.0, 3.0, 1.5, math.radians(45.0),
                                            0.12, 1.0, 0.5))
    sp = PositionSetpoint(np.array([step_m, 0.0, 0.0]), np.zeros(3), np.zeros(3), 0.0)
    p, v = np.zeros(3), np.zeros(3)
    dt = 1e-3
    out = []
    k = 0
    for i in range(int(round(t_s[-1] / dt)) + 1):
        if k < len(t_s) and i * dt >= t_s[k] - 1e-12:
            out.append(step_m - p[0])
            k += 1
        ctrl.update(sp, p, v, dt)
        a = ctrl.acc_sp.copy()
        a[2] = 0.0  # the vertical axis held (its acceleration is about gravity)
        v = v + a * dt
        p = p + v * dt
    return np.array(out)


def test_px4_position_poles_give_the_step_response_of_the_emulators_position_controller():
    """The error of PX4's cascade after a step is ``Σ c_i exp(p_i t)`` with the poles of
    ``s³ + K_v s² + (K_v K_p + K_i) s + K_i K_p``: from e(0) = E, ė(0) = 0, ë(0) = −K_v K_p E."""
    gains = Px4PositionGains(1.2, 1.0, 3.0, 1.5, 4.0, 2.0)
    poles = px4_position_poles(gains)[:3]  # the north axis
    step = 0.1
    vander = np.array([np.ones(3), poles, poles ** 2])
    c = np.linalg.solve(vander, np.array([step, 0.0, -gains.xy_vel_p_1_s * gains.xy_p_1_s * step]))
    t = np.linspace(0.0, 6.0, 61)
    predicted = np.real(np.exp(np.outer(t, poles)) @ c)
    simulated = _cascade_error(gains, step, t)
    assert np.max(np.abs(simulated - predicted)) < 0.01 * step
    # and a pole set off by 20 % is told apart
    wrong = np.real(np.exp(np.outer(t, 1.2 * poles)) @ np.linalg.solve(
        np.array([np.ones(3), 1.2 * poles, (1.2 * poles) ** 2]), np.array([step, 0.0, -3.6 * step])))
    assert np.max(np.abs(simulated - wrong)) > 0.05 * step


def test_px4_position_poles_of_a_hand_case_and_the_bandwidth_limit():
    # K_i = 0: s (s² + K_v s + K_v K_p) without the integrator's root; K_v = 4, K_p = 1: (s + 2)²
    gains = Px4PositionGains(1.0, 1.0, 4.0, 0.0, 4.0, 0.0)
    np.testing.assert_allclose(px4_position_poles(gains), -2.0, atol=1e-6)
    assert within_bandwidth(gains, 1.5, max_pole_rad_s=2.1) and not within_bandwidth(gains, 1.5, max_pole_rad_s=1.9)
    defaults = Px4PositionGains.defaults()
    assert within_bandwidth(defaults, 1.5)  # PX4's defaults are a feasible start
    fast = Px4PositionGains(0.95, 1.0, 1.8, 0.4, 15.0, 2.0)  # MPC_Z_VEL_P_ACC at PX4's maximum: a ~15 rad/s pole
    assert float(np.max(np.abs(position_loop_poles(fast, 1.5)))) > 10.0 and not within_bandwidth(fast, 1.5)


def _gains_file(tmp_path: Path, gains: dict) -> Path:
    path = tmp_path / "gains.yaml"
    path.write_text(yaml.safe_dump({"controllers": {PX4: {"gains": gains, "score": 0.1}}}))
    return path


def test_load_gains_reads_px4_position_gains_back_as_written(tmp_path):
    tuned = Px4PositionGains(1.3, 0.8, 3.1, 2.2, 5.5, 1.1)
    assert load_gains(_gains_file(tmp_path, tuned.as_dict()))[PX4] == tuned
    assert list(tuned.as_dict()) == ["MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_XY_VEL_I_ACC",
                                     "MPC_Z_VEL_P_ACC", "MPC_Z_VEL_I_ACC"]


@pytest.mark.parametrize(("change", "words"), [
    ({"MPC_XY_P": 2.5}, "controllers.px4-position.gains.MPC_XY_P: must be <= 2"),
    ({"MPC_Z_VEL_I_ACC": 0.1}, "MPC_Z_VEL_I_ACC: must be >= 0.2"),
    ({"MPC_XY_D": 1.0}, "MPC_XY_D"),
])
def test_px4_position_gains_outside_px4s_ranges_or_unknown_are_refused_naming_the_key(tmp_path, change, words):
    gains = {**Px4PositionGains.defaults().as_dict(), **change}
    with pytest.raises(ConfigError, match=words.replace(".", r"\.")):
        load_gains(_gains_file(tmp_path, gains))


def test_a_px4_position_gains_file_missing_a_gain_is_refused_naming_it(tmp_path):
    gains = Px4PositionGains.defaults().as_dict()
    del gains["MPC_XY_VEL_I_ACC"]
    with pytest.raises(ConfigError, match="MPC_XY_VEL_I_ACC: missing"):
        load_gains(_gains_file(tmp_path, gains))


def test_an_offline_px4_position_flight_flies_with_the_gains_as_the_vehicles_parameters(min_jerk):
    cfg = load_config(DEFAULT_CONTROLLER_CONFIG)
    ref = min_jerk([0, 0, 5], [6, 2, 6], 0.0, 6.0)
    tuned = Px4PositionGains(1.8, 1.5, 3.0, 1.0, 5.0, 2.0)
    ctrl = flight_controller(PX4, cfg, ref, tuned)
    vehicle = Vehicle(flight_sim_config(ref, sim_overrides=controller_sim_overrides(ctrl, None)))
    assert {k: vehicle.params[k] for k in PARAM_NAMES.values()} == tuned.as_dict()
    good = fly(ctrl, ref, hold_s=2.0)
    bad = fly(flight_controller(PX4, cfg, ref, BAD), ref, hold_s=2.0)
    own = fly(flight_controller(PX4, cfg, ref), ref, hold_s=2.0)  # without gains: PX4's defaults
    # measured: 6.3 cm with these gains, 11.7 cm with PX4's defaults, 36.7 cm with the soft ones
    print(f"px4-position offline: tuned-like {good.rms_norm_m * 100:.1f} cm, defaults {own.rms_norm_m * 100:.1f} cm, "
          f"soft {bad.rms_norm_m * 100:.1f} cm")
    assert good.ok and bad.ok and own.ok, (good.failure, bad.failure, own.failure)
    assert bad.rms_norm_m > 2.0 * good.rms_norm_m and own.rms_norm_m > 1.2 * good.rms_norm_m
    # the gains set through the flight are those a vehicle file's params would set
    same = fly(flight_controller(PX4, cfg, ref), ref, hold_s=2.0, sim_overrides={"vehicle": {"params": BAD.as_dict()}})
    assert same.rms_norm_m == bad.rms_norm_m


def test_flight_controller_refuses_px4_position_gains_of_another_kind_or_outside_px4s_ranges(min_jerk):
    from offboard.baselines import Se3Gains

    cfg = load_config(DEFAULT_CONTROLLER_CONFIG)
    ref = min_jerk([0, 0, 5], [0, 0, 5])
    with pytest.raises(ValueError, match="px4-position takes Px4PositionGains"):
        flight_controller(PX4, cfg, ref, Se3Gains())
    with pytest.raises(ValueError, match=r"MPC_XY_P = 3 is outside PX4's range \[0, 2\]"):
        flight_controller(PX4, cfg, ref, Px4PositionGains(3.0, 1.0, 1.8, 0.4, 4.0, 2.0))
