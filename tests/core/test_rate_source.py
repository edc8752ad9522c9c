"""The desired angle rates' acceleration: the model's (``analytic``) or a velocity observer's (``observer``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from offboard.analysis import check_controller
from offboard.config import load_controller_config
from offboard.configtools import ConfigError
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.control.law import (
    MEMORY_SIZE,
    OUTPUT_SIZE,
    RATE_ANALYTIC,
    RATE_OBSERVER,
    STATUS_OK,
    controller_step,
    observer_offset,
    state_size,
)
from offboard.evaluation.flight import fly
from offboard.missions import load_mission
from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
from offboard.tune import tune
from offboard.vehicles import load_vehicle_file, service_vehicle

ROOT = Path(__file__).resolve().parents[2]


def _tuned(tmp_path: Path, rate_source: str, output: str = "torque", vehicle: str = "x500_2kg"):
    path = tmp_path / f"{vehicle}_{output}.yaml"
    if not path.exists():
        tune(ROOT / "configs" / "vehicles" / f"{vehicle}.yaml", path, output)
    data = yaml.safe_load(path.read_text())
    data["controller"]["rate_source"] = rate_source
    out = tmp_path / f"{rate_source}.yaml"
    out.write_text(yaml.safe_dump(data))
    return load_controller_config(out, output=output)


def test_the_observer_measures_an_acceleration_the_thrust_does_not_explain(tmp_path):
    # level hover thrust (the law's own u, along the vertical) while the vehicle speeds up northwards at 0.5 m/s²
    # and its velocity is all the observer sees: d_hat converges to the 0.5 m/s² the model does not have
    law = _tuned(tmp_path, "observer").law
    L = law.v1.shape[1]
    z, z_dot, memory = np.zeros(state_size(L)), np.zeros(state_size(L)), np.zeros(MEMORY_SIZE)
    out, sat = np.zeros(OUTPUT_SIZE), np.zeros(6)
    a_north, dt = 0.5, 0.01
    for k in range(301):
        t = k * dt
        x = np.zeros(12)
        x[0], x[3] = 0.5 * a_north * t * t, a_north * t
        ref = np.zeros(14)
        ref[0:3], ref[3] = x[0:3], x[3]  # on the reference: the law asks for m g, level
        assert controller_step(t, 0.0 if k == 0 else dt, x, ref, 0.0, z, z_dot, memory, law, False, sat,
                               out) == STATUS_OK
    o = observer_offset(L)
    # 3 s at 10 rad/s: converged (the forward-Euler sampled observer, 1 % of the acceleration)
    np.testing.assert_allclose(z[o + 3 : o + 6], [a_north, 0.0, 0.0], atol=0.005)
    np.testing.assert_allclose(z[o : o + 3], x[3:6], atol=0.005)


def test_the_analytic_source_never_moves_the_observer_states(tmp_path):
    law = _tuned(tmp_path, "analytic").law
    assert law.rate_source == RATE_ANALYTIC
    L = law.v1.shape[1]
    z, z_dot, memory = np.zeros(state_size(L)), np.zeros(state_size(L)), np.zeros(MEMORY_SIZE)
    x = np.zeros(12)
    x[3] = 1.0
    for k in range(3):
        controller_step(k * 0.01, 0.01 * (k > 0), x, np.zeros(14), 0.0, z, z_dot, memory, law, True, np.zeros(6),
                        np.zeros(OUTPUT_SIZE))
    o = observer_offset(L)
    assert np.all(z[o : o + 6] == 0.0) and np.all(z_dot[o : o + 6] == 0.0)


WIND_AND_MASS = {"plant": {"wind": {"constant_ned_m_s": [2.0, 0.0, 0.0]}, "rigid_body": {"mass_kg": 2.4},
                           "told": {"mass_kg": 2.0, "inertia_kg_m2": [0.0217, 0.0217, 0.040]}}}


class _Recorder:
    """The law, recording each command's desired pitch rate minus the measured one and its pitch error."""

    def __init__(self, law: NeuroAdaptiveBackstepping) -> None:
        self.law, self.rows = law, []

    freeze_learning = property(lambda self: self.law.freeze_learning,
                               lambda self, v: setattr(self.law, "freeze_learning", v))

    def __getattr__(self, name: str):
        return getattr(self.law, name)

    def update(self, t_s, state):
        cmd = self.law.update(t_s, state)
        x = state.as_array() if hasattr(state, "as_array") else np.asarray(state)
        self.rows.append((t_s, cmd.eta_rate_desired_rad_s[1] - x[10], cmd.attitude_error_rad[1]))
        return cmd


# Measured (2 kg X500-like, tuned torque output, figure-eight, 2 m/s wind from the north and 20 % heavier than
# told; means after t = 10 s): analytic theta_dot_d - theta_dot -0.088 rad/s and a pitch error of 0.61 deg, position
# RMS 1.31 cm; observer 0.0016 rad/s, -0.011 deg, 1.30 cm. Without wind: RMS 0.19 cm (analytic), 0.12 cm (observer).
@pytest.mark.parametrize("rate_source, rate_bound, pitch_bound_deg, rms_bound_m", [
    ("analytic", (0.03, 0.3), (0.2, 2.0), 0.04),
    ("observer", (0.0, 0.005), (0.0, 0.04), 0.04),
])
def test_under_wind_and_mass_error_the_observer_removes_the_bias_of_the_desired_rates(tmp_path, rate_source,
                                                                                       rate_bound, pitch_bound_deg,
                                                                                       rms_bound_m):
    ctrl = _tuned(tmp_path, rate_source)
    reference, _ = load_mission(ROOT / "configs" / "missions" / "figure8.yaml")
    svc = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(
        vehicle=service_vehicle(load_vehicle_file(ROOT / "configs" / "vehicles" / "x500_2kg.yaml")))
    rec = _Recorder(NeuroAdaptiveBackstepping(ctrl.law, reference))
    m = fly(rec, reference, sim_config=ROOT / "configs" / "vehicles" / "x500_2kg.yaml", sim_overrides=WIND_AND_MASS,
            output="torque", hold_s=2.0, service_config=svc).metrics()
    assert m["ok"], m["failure"]
    rows = np.array(rec.rows)
    late = rows[rows[:, 0] > 10.0]
    rate_bias, pitch_error_deg = abs(float(np.mean(late[:, 1]))), abs(math.degrees(float(np.mean(late[:, 2]))))
    print(f"{rate_source}: theta_dot_d bias {rate_bias:.4f} rad/s, pitch error {pitch_error_deg:.3f} deg, "
          f"RMS {m['rms_m'] * 100:.2f} cm")
    assert rate_bound[0] <= rate_bias < rate_bound[1]
    assert pitch_bound_deg[0] <= pitch_error_deg < pitch_bound_deg[1]
    assert m["rms_m"] < rms_bound_m


def test_the_torque_loop_with_the_observer_is_linearized_with_its_six_states_and_stable(tmp_path):
    ctrl = _tuned(tmp_path, "observer")
    assert ctrl.law.rate_source == RATE_OBSERVER
    report = check_controller(ctrl, "torque")
    assert report.ok, report.verdict()
    analytic = check_controller(_tuned(tmp_path, "analytic"), "torque")
    torque = {lp.name: lp for lp in report.loops}["torque output"]
    other = {lp.name: lp for lp in analytic.loops}["torque output"]
    assert torque.poles.size + torque.neutral == other.poles.size + other.neutral + 6


def test_the_observer_bandwidth_is_read_and_a_bad_one_is_refused_naming_the_key(tmp_path):
    data = yaml.safe_load((ROOT / "configs" / "airframe.yaml").read_text())
    base = tmp_path / "weights"
    base.mkdir()
    for name in ("v1.csv", "v2.csv"):
        (base / name).write_text((ROOT / "configs" / "weights" / name).read_text())
    data["controller"].update(rate_source="observer", observer={"bandwidth_rad_s": 5.0})
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_controller_config(path).law.observer_bandwidth_rad_s == 5.0
    data["controller"]["observer"] = {"bandwidth_rad_s": 0.0}
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"controller\.observer\.bandwidth_rad_s: must be > 0"):
        load_controller_config(path)


def test_without_the_key_the_source_is_the_model_one_the_replication_uses(tmp_path):
    data = yaml.safe_load((ROOT / "configs" / "paper.yaml").read_text())
    del data["controller"]["rate_source"]
    data["controller"]["input_weights"] = {"seed": 1}
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_controller_config(path).law.rate_source == RATE_ANALYTIC
