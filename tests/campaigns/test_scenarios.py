"""Campaign factors as changes to the vehicle file: the rigid body and the paper's plant."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.dynamics import paper_plant
from offboard.evaluation.scenario import PAPER_MASS_KG, PAPER_SIGMA_KG_M2, vehicle_overrides
from sim_bridge.config import load_sim_config

PAPER_VEHICLE = {"plant": {"model": "paper", "dt_s": 0.01, "max_thrust_n": 40.0,
                           "paper": {"mass_kg": 1.0, "sigma_kg_m2": [5.0, 5.0, 5.0]}}}


def test_mass_error_on_the_papers_plant_scales_its_mass_and_sigma_and_tells_the_nominal_vehicle() -> None:
    over = vehicle_overrides(PAPER_VEHICLE, {"mass_error": 0.3}, seed=0)
    cfg = load_sim_config(None, overrides={**PAPER_VEHICLE, "plant": {**PAPER_VEHICLE["plant"], **over["plant"]}})
    assert cfg.plant.paper.mass_kg == pytest.approx(1.3)
    np.testing.assert_allclose(np.diag(cfg.plant.paper.sigma_kg_m2), [6.5, 6.5, 6.5])
    assert cfg.plant.nominal.mass_kg == pytest.approx(1.0)
    np.testing.assert_allclose(np.diag(cfg.plant.nominal.inertia_kg_m2), [5.0, 5.0, 5.0])


def test_mass_error_on_a_papers_plant_without_its_section_starts_from_section_v() -> None:
    bare = {"plant": {"model": "paper", "dt_s": 0.01}}
    over = vehicle_overrides(bare, {"mass_error": -0.2}, seed=0)
    assert over["plant"]["paper"]["mass_kg"] == pytest.approx(0.8)
    assert over["plant"]["paper"]["sigma_kg_m2"] == pytest.approx([4.0, 4.0, 4.0])


def test_the_nominal_papers_plant_is_section_v() -> None:
    d = paper_plant.default_params()
    assert d.mass_kg == PAPER_MASS_KG
    np.testing.assert_array_equal(np.diag(d.sigma_kg_m2), PAPER_SIGMA_KG_M2)


@pytest.mark.parametrize("factor", ["wind_m_s", "gust_std_m_s"])
def test_wind_on_the_papers_plant_is_refused_naming_the_factor(factor: str) -> None:
    with pytest.raises(ValueError, match=f"{factor} = 2: the paper's plant .* has no wind model"):
        vehicle_overrides(PAPER_VEHICLE, {factor: 2.0}, seed=0)
    assert vehicle_overrides(PAPER_VEHICLE, {factor: 0.0}, seed=0)  # no wind is what it flies


def test_mass_error_on_a_rigid_body_scales_the_told_vehicle() -> None:
    vehicle = {"plant": {"told": {"mass_kg": 2.0, "inertia_kg_m2": [0.02, 0.02, 0.04]}}}
    over = vehicle_overrides(vehicle, {"mass_error": 0.3}, seed=0)
    assert over["plant"]["rigid_body"]["mass_kg"] == pytest.approx(2.6)
    assert over["plant"]["rigid_body"]["inertia_kg_m2"] == pytest.approx([0.026, 0.026, 0.052])
    assert "told" not in over["plant"]  # the file's own told vehicle stays what the controllers are told
