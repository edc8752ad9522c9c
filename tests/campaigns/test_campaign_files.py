"""Campaign files: validation (one line naming the key), expansion into runs, run identity, scenario overrides."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from offboard.configtools import ConfigError, load_yaml
from offboard.evaluation.campaign import FACTORS, expand, load_campaign, scenarios
from offboard.evaluation.scenario import start_offset_m, vehicle_overrides
from sim_bridge.config import load_sim_config

REPO = Path(__file__).resolve().parents[2]
VEHICLE = REPO / "configs" / "vehicles" / "default.yaml"


def write_campaign(tmp_path: Path, body: str, mission_text: str = "reference: {}\n") -> Path:
    (tmp_path / "m1.yaml").write_text(mission_text)
    (tmp_path / "m2.yaml").write_text(mission_text + "# second\n")
    path = tmp_path / "c.yaml"
    path.write_text(f"campaign:\n  vehicle: {VEHICLE}\n  controller_config: {REPO / 'configs' / 'airframe.yaml'}\n"
                    + body)
    return path


GRID = """  controllers: [nab, se3]
  missions: [m1.yaml, m2.yaml]
  seeds: 3
  factors:
    mass_error: [-0.3, 0.0, 0.3]
    wind_m_s: [0.0, 5.0]
"""


def test_a_grid_flies_every_combination_of_missions_scenarios_controllers_and_seeds(tmp_path: Path) -> None:
    spec = load_campaign(write_campaign(tmp_path, GRID))
    runs = expand(spec)
    assert len(runs) == 2 * (3 * 2) * 2 * 3
    assert [r.index for r in runs] == list(range(len(runs)))
    assert len({r.run_id for r in runs}) == len(runs)
    first = runs[0].factors
    assert first["mass_error"] == -0.3 and first["wind_m_s"] == 0.0
    assert math.isnan(first["gust_std_m_s"]) and first["noise_scale"] == 1.0  # not varied: the vehicle file's
    assert {r.scenario_label for r in runs} >= {"mass_error=-0.3 wind_m_s=0", "mass_error=0.3 wind_m_s=5"}


def test_run_ids_are_stable_and_change_when_a_mission_file_changes(tmp_path: Path) -> None:
    path = write_campaign(tmp_path, GRID)
    before = expand(load_campaign(path))
    assert [r.run_id for r in expand(load_campaign(path))] == [r.run_id for r in before]
    (tmp_path / "m2.yaml").write_text("reference: {}\n# edited\n")
    after = expand(load_campaign(path))
    m1 = [r for r in before if r.mission == "m1.yaml"]
    assert [r.run_id for r in after if r.mission == "m1.yaml"] == [r.run_id for r in m1]
    assert not {r.run_id for r in after if r.mission == "m2.yaml"} & {r.run_id for r in before}


def test_random_sampling_draws_in_ranges_reproducibly(tmp_path: Path) -> None:
    body = """  controllers: [nab]
  missions: [m1.yaml]
  sampling: random
  samples: 50
  sampling_seed: 4
  factors:
    mass_error: {min: -0.3, max: 0.3}
    wind_m_s: [0.0, 2.5, 5.0]
"""
    spec = load_campaign(write_campaign(tmp_path, body))
    drawn = scenarios(spec)
    assert drawn == scenarios(load_campaign(write_campaign(tmp_path, body)))
    masses = [dict(s)["mass_error"] for s in drawn]
    winds = {dict(s)["wind_m_s"] for s in drawn}
    assert -0.3 <= min(masses) < -0.1 and 0.1 < max(masses) <= 0.3
    assert winds == {0.0, 2.5, 5.0}


@pytest.mark.parametrize(("body", "key", "words"), [
    (GRID.replace("se3]", "pid]"), "campaign.controllers", "unknown controller 'pid'"),
    (GRID.replace("m2.yaml]", "nope.yaml]"), "campaign.missions", "mission file not found"),
    (GRID.replace("wind_m_s", "wnd_m_s"), "campaign.factors.wnd_m_s", "unknown factor"),
    (GRID.replace("[0.0, 5.0]", "[-1.0, 5.0]"), "campaign.factors.wind_m_s", "must not be negative"),
    (GRID.replace("[0.0, 5.0]", "{min: 0, max: 5}"), "campaign.factors.wind_m_s", "needs sampling: random"),
    (GRID.replace("seeds: 3", "seeds: 0"), "campaign.seeds", ">= 1"),
    (GRID + "  colour: red\n", "campaign.colour", "unknown key"),
])
def test_a_bad_campaign_file_names_the_key(tmp_path: Path, body: str, key: str, words: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_campaign(write_campaign(tmp_path, body))
    message = str(err.value)
    assert key in message and words in message and "\n" not in message


def test_mass_error_scales_what_the_controller_is_told_and_keeps_telling_it_the_same() -> None:
    data = load_yaml(VEHICLE)
    cfg = load_sim_config(VEHICLE, vehicle_overrides(data, {"mass_error": 0.3}, seed=0))
    told = data["plant"]["told"]
    assert cfg.plant.rigid_body.mass_kg == pytest.approx(1.3 * told["mass_kg"])
    assert np.diag(cfg.plant.rigid_body.inertia_kg_m2) == pytest.approx(1.3 * np.asarray(told["inertia_kg_m2"]))
    assert cfg.plant.nominal.mass_kg == pytest.approx(told["mass_kg"])


def test_wind_speed_is_the_factor_and_its_direction_depends_only_on_the_seed() -> None:
    data = load_yaml(VEHICLE)
    winds = []
    for seed in (0, 1, 0):
        cfg = load_sim_config(VEHICLE, vehicle_overrides(data, {"wind_m_s": 5.0, "mass_error": 0.1}, seed))
        winds.append(cfg.plant.wind.constant_ned_m_s)
    assert np.linalg.norm(winds[0]) == pytest.approx(5.0) and winds[0][2] == 0.0
    assert np.array_equal(winds[0], winds[2]) and not np.allclose(winds[0], winds[1])


def test_noise_scale_multiplies_every_sensor_noise_and_zero_switches_it_off() -> None:
    data = load_yaml(VEHICLE)
    doubled = load_sim_config(VEHICLE, vehicle_overrides(data, {"noise_scale": 2.0}, 0)).sensors
    off = load_sim_config(VEHICLE, vehicle_overrides(data, {"noise_scale": 0.0}, 0)).sensors
    assert doubled.position_m == pytest.approx(2.0 * data["sensors"]["position_m"])
    assert doubled.gyro_rad_s == pytest.approx(2.0 * data["sensors"]["gyro_rad_s"])
    assert (off.position_m, off.velocity_m_s, off.attitude_rad, off.gyro_rad_s, off.accel_m_s2) == (0, 0, 0, 0, 0)


def test_unvaried_factors_leave_the_vehicle_file_as_it_is() -> None:
    data = load_yaml(VEHICLE)
    neutral = {name: f.neutral for name, f in FACTORS.items()}
    base, cfg = load_sim_config(VEHICLE), load_sim_config(VEHICLE, vehicle_overrides(data, neutral, 5))
    assert cfg.plant.rigid_body.mass_kg == base.plant.rigid_body.mass_kg
    assert np.array_equal(cfg.plant.rigid_body.inertia_kg_m2, base.plant.rigid_body.inertia_kg_m2)
    assert np.array_equal(cfg.plant.wind.constant_ned_m_s, base.plant.wind.constant_ned_m_s)
    assert cfg.estimator == base.estimator and not cfg.faults.uplink.active


def test_link_factors_put_delay_and_loss_on_both_directions() -> None:
    cfg = load_sim_config(VEHICLE, vehicle_overrides(load_yaml(VEHICLE), {"link_delay_s": 0.05, "link_loss": 0.2}, 1))
    for d in (cfg.faults.uplink, cfg.faults.downlink):
        assert (d.delay_s, d.drop_probability) == (0.05, 0.2)


def test_the_start_offset_is_horizontal_at_the_given_distance() -> None:
    offset = start_offset_m({"initial_error_m": 2.0}, seed=3)
    assert np.hypot(offset[0], offset[1]) == pytest.approx(2.0) and offset[2] == 0.0
    assert np.array_equal(offset, start_offset_m({"initial_error_m": 2.0}, seed=3))


@pytest.mark.parametrize(("name", "runs"), [("robustness.yaml", 3600), ("ground_start.yaml", 900)])
def test_the_shipped_campaigns_load_and_expand_into_the_runs_their_headers_state(name: str, runs: int) -> None:
    path = REPO / "configs" / "campaigns" / name
    spec = load_campaign(path)
    assert len(expand(spec)) == runs
    assert f"{runs} flights" in path.read_text()


def test_editing_the_table_a_csv_mission_reads_changes_its_run_ids(tmp_path: Path) -> None:
    """A rerun after the mission's data changed flies it again (its old rows no longer match)."""
    t = np.linspace(0.0, 4.0, 41)

    def write_table(height_m: float) -> None:
        table = np.column_stack([t, 0.5 * t, np.zeros_like(t), np.full_like(t, height_m)])
        np.savetxt(tmp_path / "path.csv", table, delimiter=",", header="t,north,east,up", comments="")

    write_table(2.0)
    (tmp_path / "mission.yaml").write_text("reference:\n  type: csv\n  file: path.csv\n")
    (tmp_path / "campaign.yaml").write_text(
        f"campaign:\n  vehicle: {VEHICLE}\n  controller_config: {REPO / 'configs' / 'airframe.yaml'}\n"
        "  controllers: [nab]\n  missions: [mission.yaml]\n  seeds: 2\n")
    first = [r.run_id for r in expand(load_campaign(tmp_path / "campaign.yaml"))]
    assert first == [r.run_id for r in expand(load_campaign(tmp_path / "campaign.yaml"))]  # stable
    write_table(2.5)  # the mission file itself is unchanged
    edited = [r.run_id for r in expand(load_campaign(tmp_path / "campaign.yaml"))]
    assert set(first).isdisjoint(edited)
