"""The emulator's configuration files and their one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offboard.configtools import ConfigError
from sim_bridge.config import load_sim_config
from sim_bridge.plants import PaperPlant, RigidBodyPlant
from sim_bridge.px4 import Mode
from sim_bridge.vehicle import Vehicle

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "configs" / "vehicles").glob("*.yaml"))


def test_shipped_configs_exist():
    assert {p.name for p in CONFIGS} >= {"default.yaml", "ideal.yaml", "paper.yaml", "gusty.yaml"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_config_loads_and_hovers_after_takeoff(path):
    cfg = load_sim_config(path)
    v = Vehicle(cfg)
    for _ in range(round(max(cfg.vehicle.estimator_init_s, 0.0) / v.dt_s) + 1):
        v.step()
    assert v.arm() == 0
    assert v.set_mode(Mode.AUTO_TAKEOFF) == 0
    for _ in range(round(12.0 / v.dt_s)):
        v.step()
    assert -v.true_state().position_ned_m[2] == pytest.approx(2.5, abs=0.4)


def test_paper_config_builds_the_paper_plant_with_its_limits():
    cfg = load_sim_config(CONFIGS[[p.name for p in CONFIGS].index("paper.yaml")])
    plant = cfg.build_plant()
    assert isinstance(plant, PaperPlant)
    np.testing.assert_array_equal(plant.params.sigma_kg_m2, np.diag([5.0, 5.0, 5.0]))
    assert cfg.plant.dt_s == 0.01 and cfg.clock.mode == "lockstep"
    assert cfg.vehicle.params["SIM_THR_MAX_N"] == 40.0 and cfg.vehicle.params["SIM_TAU_MAX_R"] == 50.0


def test_defaults_without_a_file_are_the_rigid_body():
    cfg = load_sim_config(None)
    assert isinstance(cfg.build_plant(), RigidBodyPlant)
    assert cfg.vehicle.params["MPC_THR_HOVER"] == pytest.approx(1.5 * 9.81 / 30.0)


@pytest.mark.parametrize(("text", "key", "problem"), [
    ("plant:\n  modle: paper\n", "plant.modle", "unknown key"),
    ("plant:\n  model: jet\n", "plant.model", "must be one of"),
    ("plant:\n  max_thrust_n: 5\n", "plant.max_thrust_n", "must exceed the weight"),
    ("vehicle:\n  params:\n    COM_OF_LOSS_T: -1\n", "vehicle.params.COM_OF_LOSS_T", "must be >="),
    ("vehicle:\n  params:\n    NOT_A_PARAM: 1\n", "vehicle.params.NOT_A_PARAM", "unknown parameter"),
    ("vehicle:\n  streams_hz:\n    FOO: 1\n", "vehicle.streams_hz.FOO", "unknown stream"),
    ("faults:\n  uplink:\n    drop_probability: 2\n", "faults.uplink.drop_probability", "must be <="),
    ("faults:\n  uplink:\n    outages_s: [[2, 1]]\n", "faults.uplink.outages_s[0]", "end > start"),
    ("plant:\n  rigid_body:\n    inertia_kg_m2: [1, -1, 1]\n", "plant.rigid_body.inertia_kg_m2",
     "positive definite"),
    ("plant:\n  dt_s: 0.004\n  physics_dt_s: 0.0015\n", "plant.physics_dt_s", "whole steps"),
    ("plant:\n  physics_dt_s: 0.01\n", "plant.physics_dt_s", "must be <="),
    ("plant:\n  model: paper\n  mixer: quad_x\n", "plant.mixer", "needs model rigid_body"),
    ("plant:\n  mixer: hex\n", "plant.mixer", "must be one of"),
    ("plant:\n  rigid_body:\n    thrust_curve_factor: 1.5\n", "plant.rigid_body.thrust_curve_factor", "must be <="),
    ("estimator:\n  delay_s: -0.1\n", "estimator.delay_s", "must be >="),
    ("estimator:\n  rate: 100\n", "estimator.rate", "unknown key"),
    ("vehicle:\n  manual_control: 1\n", "vehicle.manual_control", ""),
])
def test_bad_config_names_file_and_key(tmp_path, text, key, problem):
    p = tmp_path / "sim.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_sim_config(p)
    msg = str(err.value)
    assert msg.startswith(str(p)) and key in msg and problem in msg and "\n" not in msg


def test_missing_config_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_sim_config(tmp_path / "nope.yaml")


def test_estimator_rate_above_the_vehicle_step_rate_is_one_sample_per_step():
    cfg = load_sim_config(None, {"plant": {"dt_s": 0.004}, "estimator": {"rate_hz": 1000.0}})
    assert cfg.estimator.rate_hz == pytest.approx(250.0)


def test_offboard_sim_reports_a_bad_estimator_key_in_one_line(tmp_path):
    import subprocess
    import sys
    bad = tmp_path / "sim.yaml"
    bad.write_text("estimator:\n  delay_s: 5\n")
    cli = Path(sys.executable).with_name("offboard")
    proc = subprocess.run([str(cli), "sim", "--vehicle", str(bad), "--duration", "1"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "estimator.delay_s" in lines[0] and "Traceback" not in proc.stderr


def test_the_built_in_vehicle_is_the_ideal_vehicle_file() -> None:
    """``offboard sim`` without ``--vehicle`` flies the emulator's built-in vehicle: configs/vehicles/ideal.yaml's but
    for the estimator, at PX4's 100 Hz (ideal.yaml's publishes every 4 ms vehicle step)."""
    import dataclasses

    import numpy as np

    def same(a: object, b: object) -> bool:
        if dataclasses.is_dataclass(a) and not isinstance(a, type):
            return all(same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
        if isinstance(a, np.ndarray):
            return bool(np.array_equal(a, b))
        if isinstance(a, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)  # type: ignore[union-attr]
        if isinstance(a, (tuple, list)):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))  # type: ignore[arg-type]
        return a == b

    built_in = load_sim_config(None)
    ideal = load_sim_config(Path(__file__).resolve().parents[2] / "configs" / "vehicles" / "ideal.yaml")
    assert built_in.estimator.rate_hz == 100.0 and ideal.estimator.rate_hz == 250.0

    def published(c):  # the parameters as the vehicle publishes them (a file may spell out a default)
        store = c.build_params()
        return dataclasses.replace(c, vehicle=dataclasses.replace(c.vehicle, params={n: store[n] for n in
                                                                                      store.names()}))

    as_ideal = dataclasses.replace(built_in, source=ideal.source, name=ideal.name, estimator=ideal.estimator)
    assert same(published(as_ideal), published(ideal))
    assert not same(built_in, load_sim_config(Path(__file__).resolve().parents[2] / "configs" / "vehicles" /
                                              "default.yaml"))
