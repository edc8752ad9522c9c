"""A failed flight says why the vehicle ended it, in the vehicle's own words: offline the emulator's commander
(its STATUSTEXT, the auto-disarm rule and its parameter), over the link the STATUSTEXT the service received."""

from __future__ import annotations

from pathlib import Path

import pytest

from offboard.config import load_config
from offboard.configtools import load_yaml
from offboard.evaluation.campaign import expand, load_campaign
from offboard.evaluation.flight import flight_controller, fly
from offboard.evaluation.flights import mission_path
from offboard.evaluation.scenario import start_offset_m, vehicle_overrides
from offboard.missions import load_mission
from offboard.service.config import PX4_POSITION
from tests.campaigns.table import fly_campaign

ROOT = Path(__file__).resolve().parents[2]
PREFLIGHT_CAMPAIGN = Path(__file__).resolve().parent / "data" / "short_preflight_disarm.yaml"
PREFLIGHT = "Disarmed by auto preflight disarming"


def test_a_campaign_run_auto_disarmed_on_the_ground_names_the_vehicles_reason(tmp_path: Path) -> None:
    """A vehicle whose COM_DISARM_PRFLT (0.5 s) is shorter than its spool-up (1 s): the row says which auto-disarm
    ended it."""
    (row,) = fly_campaign(PREFLIGHT_CAMPAIGN, tmp_path / "out")
    assert row["ok"] == "0"
    failure = row["failure"]
    assert failure.startswith("crashed: disarmed during the take-off at t = "), failure
    assert failure.endswith(f", by the vehicle: {PREFLIGHT} (auto-disarm: armed for 0.5 s without a takeoff, "
                            "COM_DISARM_PRFLT)"), failure


def test_a_flight_that_lands_and_is_auto_disarmed_names_the_land_disarm_and_its_delay(min_jerk) -> None:
    """PX4's own position controller sent to a point below the ground: it descends onto the ground and winds its
    thrust down, PX4's land detector says landed, then COM_DISARM_LAND (here 1 s, not the default 2 s) disarms it.
    (The service's laws cannot do this in OFFBOARD attitude: its vertical-force floor keeps their thrust above
    PX4's minimal-thrust condition; the service lands and disarms by itself instead.)"""
    cfg = load_config(ROOT / "configs" / "airframe.yaml")
    ref = min_jerk([0, 0, 1.5], [0, 0, -1.5], 0.0, 3.0)
    m = fly(flight_controller(PX4_POSITION, cfg, ref), ref, hold_s=6.0,
            sim_overrides={"vehicle": {"params": {"COM_DISARM_LAND": 1.0}}}).metrics()
    assert not m["ok"]
    assert m["failure"].startswith("crashed: disarmed at t = "), m["failure"]
    assert m["failure"].endswith(", by the vehicle: Disarmed by landing (auto-disarm: landed for 1 s, "
                                 "COM_DISARM_LAND)"), m["failure"]


@pytest.mark.sitl
def test_a_link_flight_auto_disarmed_on_the_ground_names_the_statustext_the_service_received() -> None:
    """The same run over loopback MAVLink: the service's outcome quotes the vehicle's STATUSTEXT."""
    from offboard.evaluation.sitl import fly_over_link

    spec = load_campaign(PREFLIGHT_CAMPAIGN)
    (run,) = expand(spec)
    reference = load_mission(mission_path(spec, run))[0]
    outcome = fly_over_link(spec, run, reference, vehicle_overrides(load_yaml(spec.vehicle_config), run.factors,
                                                                   run.seed), start_offset_m(run.factors, run.seed))
    assert not outcome["ok"]
    assert outcome["failure"] == f"not engaged: the vehicle disarmed during the flight (vehicle says: {PREFLIGHT})"
    assert outcome["samples"] == 0  # it never flew the mission
