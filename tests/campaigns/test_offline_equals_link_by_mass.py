"""Offline flights equal link flights on vehicles of several masses, each controller told the vehicle's true mass.

The law's thrust is normalized by the mass the controller is told (``ServiceConfig.normalizing_for``), in the
offline flight as in the service: on the 30 g micro, the 1 kg paper plant and the 2 kg X500-like vehicle, a flight
offline and the same flight over loopback MAVLink give the same RMS for nab, se3-integral and px4-position.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from offboard.configtools import load_yaml
from offboard.evaluation.campaign import expand, load_campaign
from offboard.evaluation.flight import flight_controller, fly
from offboard.evaluation.flights import _law_config, _mission, mission_path
from offboard.evaluation.scenario import start_offset_m, vehicle_overrides
from offboard.evaluation.sitl import fly_over_link
from offboard.tune import tune

pytestmark = pytest.mark.sitl

REPO = Path(__file__).resolve().parents[2]
SHORT_MOVE = Path(__file__).resolve().parent / "data" / "short_move.yaml"
# the vehicle files (the emulator flies them, `offboard tune` designs for them): 30 g, 1 kg, 2 kg
VEHICLES = {"micro-30g": "micro_30g.yaml", "paper-1kg": "paper.yaml", "x500-2kg": "x500_2kg.yaml"}
CONTROLLERS = ("nab", "se3-integral", "px4-position")


def _campaign(tmp_path: Path, vehicle: str) -> Path:
    """A campaign of the three controllers on ``vehicle``, the law's file written by ``offboard tune`` for it
    (its controller section on configs/airframe.yaml's plant and trajectory sections)."""
    sim = VEHICLES[vehicle]
    tuned = tmp_path / "tuned.yaml"
    tune(REPO / "configs" / "vehicles" / sim, tuned, output="attitude")
    law_file = load_yaml(REPO / "configs" / "airframe.yaml")
    law_file["controller"] = load_yaml(tuned)["controller"]
    (tmp_path / "law.yaml").write_text(yaml.safe_dump(law_file))
    campaign = {"campaign": {"vehicle": str(REPO / "configs" / "vehicles" / sim), "controller_config": "law.yaml",
                             "controllers": list(CONTROLLERS), "missions": [str(SHORT_MOVE)], "seeds": 1,
                             "hold_s": 1.0}}
    path = tmp_path / "campaign.yaml"
    path.write_text(yaml.safe_dump(campaign))
    return path


@pytest.mark.parametrize("vehicle", list(VEHICLES))
def test_offline_and_link_flights_agree_for_every_controller_told_the_true_mass(tmp_path: Path,
                                                                               vehicle: str) -> None:
    """Each controller's RMS offline and over the link within 2 % (measured: under 0.3 %)."""
    spec = load_campaign(_campaign(tmp_path, vehicle))
    rows = []
    for run in expand(spec):
        reference = _mission(str(mission_path(spec, run)))
        overrides = vehicle_overrides(load_yaml(spec.vehicle_config), run.factors, run.seed)
        offset = start_offset_m(run.factors, run.seed)
        over_link = fly_over_link(spec, run, reference, overrides, offset)
        controller = flight_controller(run.controller, _law_config(str(spec.controller_config)), reference)
        offline = fly(controller, reference, sim_config=spec.vehicle_config, sim_overrides=overrides,
                      control_rate_hz=spec.rate_hz, hold_s=spec.hold_s, start_offset_m=offset,
                      max_error_m=spec.max_error_m).metrics()
        rows.append((run.controller, over_link, offline))
        print(f"{vehicle} {run.controller}: RMS link {over_link['rms_m'] * 100:.3f} cm, "
              f"offline {offline['rms_m'] * 100:.3f} cm")
    for name, over_link, offline in rows:
        assert over_link["ok"] and offline["ok"], (name, over_link["failure"], offline["failure"])
        assert over_link["rms_m"] == pytest.approx(offline["rms_m"], rel=0.02), name
