"""A campaign's px4-position runs fly the gains file's MPC_* gains: offline (the vehicle's parameters) and over the
link (set by the service with PARAM_SET), the same flight both ways, and not the flight of PX4's defaults."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from offboard.configtools import load_yaml
from offboard.evaluation.campaign import expand, load_campaign
from offboard.evaluation.flights import _mission, fly_campaign_run, mission_path
from offboard.evaluation.scenario import start_offset_m, vehicle_overrides
from offboard.evaluation.sitl import fly_over_link

pytestmark = pytest.mark.sitl

REPO = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parent / "data"


def _spec(tmp_path: Path, gains: Path | None, name: str):
    campaign = {"vehicle": str(REPO / "configs" / "vehicles" / "default.yaml"),
                "controller_config": str(REPO / "configs" / "airframe.yaml"),
                "controllers": ["px4-position"], "missions": [str(DATA / "short_move.yaml")], "seeds": 1,
                "hold_s": 1.0}
    if gains is not None:
        campaign["gains"] = str(gains)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"campaign": campaign}))
    return load_campaign(path)


@pytest.mark.xfail(strict=True, reason="known: with the tuned MPC_* gains the link flight and the offline one differ "
                   "by 9 % (RMS 1.93 against 2.12 cm; with PX4's defaults they agree within 2 %): the two paths "
                   "still differ for px4-position with gains set over PARAM_SET")
def test_campaign_px4_position_runs_fly_the_gains_files_gains_offline_and_over_the_link(tmp_path: Path) -> None:
    tuned_spec = _spec(tmp_path, REPO / "configs" / "baselines" / "gains.yaml", "tuned")
    own_spec = _spec(tmp_path, None, "own")
    (run,) = expand(tuned_spec)
    (own_run,) = expand(own_spec)
    offline = fly_campaign_run(tuned_spec, run)
    own = fly_campaign_run(own_spec, own_run)
    reference = _mission(str(mission_path(tuned_spec, run)))
    over_link = fly_over_link(tuned_spec, run, reference,
                              vehicle_overrides(load_yaml(tuned_spec.vehicle_config), run.factors, run.seed),
                              start_offset_m(run.factors, run.seed))
    print(f"px4-position: tuned offline {offline['rms_m'] * 100:.2f} cm, over the link "
          f"{over_link['rms_m'] * 100:.2f} cm; PX4's defaults offline {own['rms_m'] * 100:.2f} cm")
    # measured: 2.12 cm offline, 1.93 cm over the link with the tuned gains; 8.03 cm with PX4's defaults
    assert offline["ok"] and over_link["ok"] and own["ok"], (offline["failure"], over_link["failure"])
    assert over_link["rms_m"] == pytest.approx(offline["rms_m"], rel=0.05)
    assert own["rms_m"] > 1.5 * offline["rms_m"]
