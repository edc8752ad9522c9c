"""Offline flights on the paper's plant (``configs/vehicles/paper.yaml``): pinned metrics.

The metrics of ``paper_plant_pinned.json`` were measured with the offline flight as it stood before its speed work
(the Python loop over ``sim_bridge.vehicle.Vehicle`` and the service's step); a faster flight must give the same
numbers. The cases cover a clean flight with controller errors on the way (the bench flight), sensor noise, a
heavier vehicle and a late estimator (both end beyond the error bound), a circle, SE(3), attitude output and a
ground start, with the service's take-off and with the reference as the take-off (``mission.takeoff:
reference``, the paper's own climb from the ground). Every case was measured again when the offline flight took
the service's ground phases and its engagement in the air (the law restarted at OFFBOARD, ``settle_s`` of hover,
the reference joined from there): the flights differ from then on. The paper's gains (Λ1 = Λ2 = 1.5, unstable at
hover: docs/seed-notes.md) now leave the bound on the ground start, whose take-off excites their growing mode.
Before that, the circle's case was measured again when the closed curves' s⁴ and θ̇³ became products instead
of ``**`` (numpy's power loops and libm differ in the last bit, and the compiled reference programs must match
``sample_many`` exactly): the reference moved by an ulp, its flight's metrics by 1e-13 and, where it diverges,
by 1.6e-10.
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
from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "configs" / "vehicles" / "paper.yaml"
PINNED = json.loads((Path(__file__).parent / "paper_plant_pinned.json").read_text())
REFERENCE_TAKEOFF = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(takeoff="reference")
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
    "nab_reference_takeoff": ("nab", "segment", {"hold_s": 1.0, "output": "torque",
                                                 "service_config": REFERENCE_TAKEOFF}),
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


# -- the compiled engaged phase (offboard.evaluation.compiled_flight) against the Python loop (fast=False)

NOISE_DELAY_HEAVIER = {**NOISE, "estimator": {"delay_s": 0.01}, "plant": {"paper": {"mass_kg": 1.05}}}
HARSH = {"sensors": {"seed": 3, "position_m": 0.01, "velocity_m_s": 0.02, "attitude_rad": 0.002},
         "estimator": {"delay_s": 0.02}, "plant": {"paper": {"mass_kg": 1.2}}}


@pytest.fixture
def compiled_outcomes(monkeypatch):
    """The outcome code of every compiled engaged phase flown (None: it handed the flight back to Python)."""
    from offboard.evaluation import compiled_flight

    seen: list = []
    real = compiled_flight.fly_engaged

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        seen.append(None if out is None else out[0])
        return out

    monkeypatch.setattr(compiled_flight, "fly_engaged", spy)
    return seen


def fly_both(cfg, name: str, ref, **kwargs):
    """The same flight through the compiled loop and through the Python loop: (metrics, controller) each."""
    out = []
    for fast in (True, False):
        ctrl = make_controller(name, cfg, ref)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            out.append((fly(ctrl, ref, sim_config=SIM, output="torque", fast=fast, **kwargs).metrics(), ctrl))
    return out


@pytest.mark.parametrize("name", ["nab", "nab-frozen", "se3", "se3-integral"])
@pytest.mark.parametrize("overrides", [NOISE, NOISE_DELAY_HEAVIER, {"plant": {"paper": {"mass_kg": 1.1}}}],
                         ids=["noise", "noise-delay-heavier", "heavier"])
def test_the_compiled_flight_is_the_python_flight_to_the_bit(paper_cfg, compiled_outcomes, name, overrides):
    ref = reference("short")
    (fast, fast_ctrl), (slow, slow_ctrl) = fly_both(paper_cfg, name, ref, hold_s=1.0, sim_overrides=overrides)
    assert compiled_outcomes and compiled_outcomes[0] is not None  # the compiled loop flew the engaged phase
    assert fast == slow
    if name.startswith("nab"):  # the controller ends in the same state
        for a, b in zip(fast_ctrl.weights + fast_ctrl.integrals, slow_ctrl.weights + slow_ctrl.integrals,
                        strict=True):
            np.testing.assert_array_equal(a, b)
    else:
        np.testing.assert_array_equal(fast_ctrl.integral_m_s, slow_ctrl.integral_m_s)


def test_the_compiled_bench_flight_is_the_python_flight_to_the_bit(paper_cfg, compiled_outcomes):
    # 60 s with 104 steps of no usable command (the law's degenerate force demands) and torque saturation
    ref = reference("bench")
    (fast, _), (slow, _) = fly_both(paper_cfg, "nab", ref, hold_s=5.0)
    assert compiled_outcomes == [0]
    assert fast == slow and fast["controller_errors"] > 0 and fast["saturated_s"] > 0.0


def test_a_flight_the_compiled_loop_cannot_finish_is_flown_in_python(paper_cfg, compiled_outcomes):
    # steps without a usable command, then the flight diverges: the compiled loop hands it back, and the outcome is
    # the Python flight's to the bit
    ref = reference("short")
    (fast, _), (slow, _) = fly_both(paper_cfg, "nab-frozen", ref, hold_s=1.0, sim_overrides=HARSH)
    assert compiled_outcomes == [None]
    assert fast == slow and fast["controller_errors"] > 0 and fast["failure"].startswith("error beyond bound")


@pytest.mark.parametrize("name", ["nab", "se3"])
def test_attitude_output_flies_the_python_loop(paper_cfg, compiled_outcomes, name):
    ref = reference("short")
    fly(make_controller(name, paper_cfg, ref), ref, sim_config=SIM, hold_s=0.2, output="attitude")
    assert compiled_outcomes == []
