"""Campaign runs over the link (``offboard.evaluation.sitl``): PX4's position controller and link faults flown by the
service against the lockstep emulator, with the offline flight's metrics."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from offboard.configtools import load_yaml
from offboard.evaluation.campaign import expand, load_campaign
from offboard.evaluation.flight import flight_controller, fly
from offboard.evaluation.flights import _law_config, _mission, mission_path
from offboard.evaluation.scenario import start_offset_m, vehicle_overrides
from offboard.evaluation.sitl import fly_over_link
from tests.cli.conftest import FLIGHT_TIMEOUT_S, offboard

pytestmark = pytest.mark.sitl

DATA = Path(__file__).resolve().parent / "data"
LINK = DATA / "link.yaml"  # nab and px4-position × link_loss 0 and 0.2, one seed, a 4 s flight


def _inputs(run_index: int):  # -> (spec, run, reference, overrides, offset)
    spec = load_campaign(LINK)
    run = expand(spec)[run_index]
    reference = _mission(str(mission_path(spec, run)))
    return (spec, run, reference, vehicle_overrides(load_yaml(spec.vehicle_config), run.factors, run.seed),
            start_offset_m(run.factors, run.seed))


# Runs of link.yaml in expand order: 0 nab, 1 px4-position (no loss); 2 nab, 3 px4-position (20 % loss).
@pytest.mark.parametrize("index", [0, 1])
def test_a_link_flight_without_faults_measures_what_the_offline_flight_measures(index: int) -> None:
    """The same run both ways: the service over loopback MAVLink and the offline flight (the service's step on the
    in-process vehicle), both engaged in the air and settled before the reference is joined, give the same RMS
    within 5 % (measured: 2 %), per axis within 15 % (measured: up to 6 %, 3 mm) and the same largest error within
    10 % (measured: 3 %)."""
    spec, run, reference, overrides, offset = _inputs(index)
    over_link = fly_over_link(spec, run, reference, overrides, offset)
    controller = flight_controller(run.controller, _law_config(str(spec.controller_config)), reference)
    offline = fly(controller, reference, sim_config=spec.vehicle_config, sim_overrides=overrides,
                  control_rate_hz=spec.rate_hz, hold_s=spec.hold_s, start_offset_m=offset,
                  max_error_m=spec.max_error_m).metrics()
    print(f"{run.controller}: RMS link {over_link['rms_m'] * 100:.2f} cm, offline {offline['rms_m'] * 100:.2f} cm")
    assert over_link["ok"] and offline["ok"], (over_link["failure"], offline["failure"])
    assert over_link["rms_m"] == pytest.approx(offline["rms_m"], rel=0.05)
    for axis in ("rms_north_m", "rms_up_m"):
        assert over_link[axis] == pytest.approx(offline[axis], rel=0.15, abs=2e-3)
    assert over_link["max_error_m"] == pytest.approx(offline["max_error_m"], rel=0.10)
    assert over_link["max_tilt_deg"] == pytest.approx(offline["max_tilt_deg"], rel=0.10)


def test_a_link_flight_with_loss_is_repeated_exactly_for_its_seed() -> None:
    first = fly_over_link(*_inputs(3))
    second = fly_over_link(*_inputs(3))
    assert first["ok"], first["failure"]
    assert first == second


def test_campaign_flies_px4_position_and_link_loss_over_mavlink(tmp_path: Path) -> None:
    out = tmp_path / "out"
    done = offboard("campaign", LINK, "--out", out, "--jobs", "2", "--quiet", "--no-figures",
                    timeout_s=2 * FLIGHT_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    assert "4 runs (4 flown now, 0 from the table), 0 failed" in done.stdout
    with (out / "runs.csv").open() as f:
        table = list(csv.DictReader(f))
    paths = {(r["controller"], r["link_loss"]): r["path"] for r in table}
    assert paths == {("nab", "0.0"): "offline", ("px4-position", "0.0"): "offline", ("nab", "0.2"): "link",
                     ("px4-position", "0.2"): "link"}
    rms = {(r["controller"], r["link_loss"]): float(r["rms_m"]) for r in table}
    print(rms)
    # measured on the default vehicle (10 % heavier than told): the law 23 cm (configs/airframe.yaml's small K_i
    # winds up slowly), PX4's position controller 8 cm; 20 % loss each way changes either by under 1 cm
    assert all(r["ok"] == "1" for r in table), table
    assert rms[("px4-position", "0.0")] < 0.4 and rms[("nab", "0.0")] < 0.9
    for c in ("nab", "px4-position"):
        assert rms[(c, "0.2")] != rms[(c, "0.0")]  # the loss was there (another flight) ...
        assert rms[(c, "0.2")] == pytest.approx(rms[(c, "0.0")], rel=0.2)  # ... and the flight tolerates it
    assert "px4-position" in (out / "summary.md").read_text()
