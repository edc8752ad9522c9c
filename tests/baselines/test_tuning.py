"""The one tuning procedure: the search on a known function, the gain spaces, and the command that writes a gains
file the factory reads."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from offboard.baselines import NabGains, Se3Gains, load_gains
from offboard.baselines.tuning import SCENARIOS, SPACES, Param, gains_from_values, search, values_from_gains
from offboard.control.names import TRACKING_CONTROLLERS

SPACE = (Param("a", 0.1, 10.0), Param("b", 0.1, 10.0))


def _bowl(point: np.ndarray) -> float:
    """Minimum 0 at (2, 0.5), measured in log space."""
    return float((math.log(point[0] / 2.0)) ** 2 + (math.log(point[1] / 0.5)) ** 2)


def test_the_search_finds_the_minimum_of_a_bowl_within_its_budget():
    calls = []

    def f(p):
        calls.append(p.copy())
        return _bowl(p)

    best, score, history = search(f, SPACE, [1.0, 1.0], budget=40, seed=3)
    assert len(calls) == len(history) == 40
    np.testing.assert_allclose(history[0][0], [1.0, 1.0])  # the start is evaluated first
    assert score == min(s for _, s in history) and score < 0.02
    np.testing.assert_allclose(best, [2.0, 0.5], rtol=0.15)


def test_the_search_is_repeated_exactly_for_a_seed_and_differs_for_another():
    _, _, a = search(_bowl, SPACE, [1.0, 1.0], budget=12, seed=5)
    _, _, b = search(_bowl, SPACE, [1.0, 1.0], budget=12, seed=5)
    _, _, c = search(_bowl, SPACE, [1.0, 1.0], budget=12, seed=6)
    assert a == b and a != c


def test_the_search_stays_in_its_box_and_skips_infeasible_points():
    def f(p):
        assert all(q.low <= x <= q.high for q, x in zip(SPACE, p, strict=True))
        return math.inf if p[0] > 3.0 else _bowl(p)

    best, score, history = search(f, SPACE, [50.0, 0.01], budget=30, seed=1)
    np.testing.assert_allclose(history[0][0], [10.0, 0.1])  # the start clipped into the box
    assert math.isfinite(score) and best[0] <= 3.0


def test_a_budget_below_one_is_refused():
    with pytest.raises(ValueError, match="at least one evaluation"):
        search(_bowl, SPACE, [1.0, 1.0], budget=0, seed=1)


@pytest.mark.parametrize("name", TRACKING_CONTROLLERS)
def test_each_point_of_a_space_is_a_valid_gain_set_and_maps_back(name):
    rng = np.random.default_rng(0)
    for _ in range(20):
        point = [math.exp(rng.uniform(math.log(p.low), math.log(p.high))) for p in SPACES[name]]
        gains = gains_from_values(name, point, mass_kg=1.0)
        assert isinstance(gains, NabGains if name.startswith("nab") else Se3Gains)
        np.testing.assert_allclose(values_from_gains(name, gains, 1.0), point, rtol=1e-12)
        if isinstance(gains, NabGains):
            assert gains.k_r1 - 1.0 * gains.lambda1 > 0.0  # Theorem 1 by construction
        else:
            assert gains.has_integral == (name == "se3-integral")


def test_the_tuning_command_writes_a_gains_file_with_how_they_were_found(tmp_path: Path):
    out = tmp_path / "gains.yaml"
    proc = subprocess.run([sys.executable, "-m", "offboard.baselines.tuning", "--controllers", "se3-integral",
                           "--budget", "2", "--seed", "4", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    doc = yaml.safe_load(out.read_text())
    how = doc["tuning"]
    assert how["budget_evaluations"] == 2 and how["seed"] == 4 and len(how["scenarios"]) == len(SCENARIOS)
    assert "--budget 2" in how["command"]
    entry = doc["controllers"]["se3-integral"]
    assert entry["evaluations"] == 2 and entry["score"] <= entry["start_score"]
    # whether the search left its start is stated, in the file and, when it did not, on the console
    assert entry["moved_from_start"] == (entry["gains"] != entry["start_gains"])
    assert ("did not move from their start" in proc.stdout) == (not entry["moved_from_start"])
    gains = load_gains(out)["se3-integral"]
    assert isinstance(gains, Se3Gains) and gains.has_integral


def test_the_tuning_command_refuses_a_bad_budget_in_one_line(tmp_path: Path):
    proc = subprocess.run([sys.executable, "-m", "offboard.baselines.tuning", "--budget", "0", "--out",
                           str(tmp_path / "g.yaml")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert "--budget must be >= 1, got 0" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "g.yaml").exists()


def test_position_loop_poles_are_those_derived_by_hand():
    from offboard.baselines.tuning import position_loop_poles, within_bandwidth

    # the law with configs/airframe.yaml's gains: -Lambda1 and the roots of s² + 2 s + 0.5 (m = 1 kg)
    law = np.sort(position_loop_poles(NabGains(1.0, 3.0, 0.5), 1.0).real)
    np.testing.assert_allclose(law, [-1.0 - math.sqrt(0.5), -1.0, -1.0 + math.sqrt(0.5)])
    # SE(3): s² + 4 s + 4 = (s + 2)² on every axis
    se3 = Se3Gains(k_x_1_s2=np.full(3, 4.0), k_v_1_s=np.full(3, 4.0))
    np.testing.assert_allclose(position_loop_poles(se3, 1.0), -2.0, atol=1e-6)
    assert within_bandwidth(se3, 1.0, max_pole_rad_s=2.1) and not within_bandwidth(se3, 1.0, max_pole_rad_s=1.9)
    # with the integral, Routh: k_v k_x > k_i for stability
    unstable = Se3Gains(k_x_1_s2=np.full(3, 1.0), k_v_1_s=np.full(3, 1.0), k_i_1_s3=np.full(3, 2.0))
    assert not within_bandwidth(unstable, 1.0, max_pole_rad_s=100.0)


def test_the_search_never_evaluates_an_inadmissible_point():
    seen = []

    def f(p):
        seen.append(p.copy())
        return _bowl(p)

    best, _, _ = search(f, SPACE, [1.0, 1.0], budget=30, seed=2, admissible=lambda p: p[0] <= 1.5)
    assert all(p[0] <= 1.5 for p in seen)
    assert 1.2 < best[0] <= 1.5  # the bowl's minimum (2) is outside: near the boundary


def test_gains_the_controller_refuses_score_infinity_on_every_scenario():
    from offboard.baselines.tuning import evaluate_gains

    score, per = evaluate_gains("nab", NabGains(3.0, 2.0, 0.5))  # K_r1 - m Lambda1 < 0: Theorem 1 fails
    assert score == math.inf and set(per) == {s.name for s in SCENARIOS}
    assert all(v == math.inf for v in per.values())
