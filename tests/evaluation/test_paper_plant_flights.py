"""Offline flights on the paper's plant (``configs/sim/paper.yaml``): pinned metrics.

The metrics of ``paper_plant_pinned.json`` were measured with the offline flight as it stood before its speed work
(the Python loop over ``sim_bridge.vehicle.Vehicle`` and the service's step); a faster flight must give the same
numbers. The cases cover a clean flight with controller errors on the way (the bench flight), sensor noise, a
heavier vehicle and a late estimator (both end beyond the error bound), a circle, SE(3), attitude output and a
ground start.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from offboard.baselines import make_controller
from offboard.config import load_config
from offboard.evaluation.flight import fly
from offboard.missions import load_mission
from offboard.references import MinimumJerk

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "configs" / "sim" / "paper.yaml"
PINNED = json.loads((Path(__file__).parent / "paper_plant_pinned.json").read_text())
NOISE = {"sensors": {"seed": 3, "position_m": 0.005, "velocity_m_s": 0.01, "attitude_rad": 0.0005,
                     "gyro_rad_s": 0.005, "accel_m_s2": 0.05}}

# case: (controller, reference, fly keywords)
CASES = {
    "bench": ("nab", "bench", {"hold_s": 5.0, "output": "torque"}),
    "nab_noise": ("nab", "short", {"hold_s": 1.0, "output": "torque", "sim_overrides": NOISE}),
    "frozen_noise": ("nab-frozen", "short", {"hold_s": 1.0, "output": "torque", "sim_overrides": NOISE}),
    "nab_heavier": ("nab", "short", {"hold_s": 1.0, "output": "torque",
                                     "sim_overrides": {"plant": {"paper": {"mass_kg": 1.1}}}}),
    "frozen_late_estimator": ("nab-frozen", "short", {"hold_s": 1.0, "output": "torque",
                                                       "sim_overrides": {"estimator": {"delay_s": 0.01}}}),
    "nab_circle_noise": ("nab", "circle", {"hold_s": 1.0, "output": "torque", "sim_overrides": NOISE}),
    "se3_noise": ("se3", "short", {"hold_s": 1.0, "output": "torque", "sim_overrides": NOISE}),
    "nab_attitude_noise": ("nab", "short", {"hold_s": 1.0, "output": "attitude", "sim_overrides": NOISE}),
    "nab_ground_start": ("nab", "segment", {"hold_s": 1.0, "output": "torque"}),
}


@pytest.fixture(scope="module")
def paper_cfg():
    return load_config(ROOT / "configs" / "paper.yaml")


def reference(name: str):
    if name == "bench":  # bench/bench_flights.py's 60 s flight
        return MinimumJerk(np.array([0.0, 0.0, 5.0]), np.array([20.0, 5.0, 15.0]), 0.0, 55.0)
    if name == "short":
        return MinimumJerk(np.array([0.0, 0.0, 5.0]), np.array([4.0, 2.0, 7.0]), 0.0, 6.0)
    mission = {"circle": "circle.yaml", "segment": "paper_segment.yaml"}[name]
    return load_mission(ROOT / "configs" / "missions" / mission)[0]


def fly_case(cfg, case: str, **extra) -> dict:
    name, ref_name, kwargs = CASES[case]
    ref = reference(ref_name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the late estimator's flight overflows to inf
        return fly(make_controller(name, cfg, ref), ref, sim_config=SIM, **kwargs, **extra).metrics()


def assert_same_metrics(got: dict, want: dict, rel: float) -> None:
    assert got.keys() == want.keys()
    for key, value in want.items():
        if isinstance(value, float) and not isinstance(got[key], bool):
            if math.isnan(value):
                assert math.isnan(got[key]), key
            else:
                assert got[key] == pytest.approx(value, rel=rel, abs=0.0), key
        else:
            assert got[key] == value, key


@pytest.mark.parametrize("case", sorted(CASES))
def test_offline_flights_on_the_paper_plant_give_the_pinned_metrics(paper_cfg, case):
    assert_same_metrics(fly_case(paper_cfg, case), PINNED[case], rel=1e-12)
