"""``offboard check --sweep``: check's verdict as flown against offline flights of the same gain sets
(``offboard.evaluation.agreement``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from offboard.configtools import REPO_ROOT
from offboard.evaluation.agreement import SweepCase, draw_cases, run_case
from offboard.tune import tune

OFFBOARD = Path(sys.executable).with_name("offboard")
VEHICLES = REPO_ROOT / "configs" / "vehicles"


@pytest.fixture(scope="module")
def micro_gains(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("agreement") / "micro.yaml"
    tune(VEHICLES / "micro_30g.yaml", out, "attitude")
    return out


def test_the_sweep_draws_the_same_cases_from_one_seed_across_its_ranges():
    a, b = draw_cases(30, 5), draw_cases(30, 5)
    assert a == b and a != draw_cases(30, 6)
    scales = [c.scale for c in a]
    assert min(scales) < 0.9 and max(scales) > 1.8  # both sides of tune's design (s = 1)
    assert min(c.mass_factor for c in a) < 0.8 and max(c.mass_factor for c in a) > 1.2
    assert all(c.wind_ned_m_s[2] == 0.0 for c in a)
    assert all(c.wind_ned_m_s == (0.0, 0.0, 0.0) for c in draw_cases(5, 5, wind=False))


# Measured (2026-12-25): s = 0.8 on time, told the mass: check stable (radius 0.9951), 0.63 cm RMS; s = 2.2, 30 %
# lighter, 30 ms late: check unstable (radius 1.035), the flight rides its tilt limit (27.7 cm RMS, 27 s on it).
@pytest.mark.parametrize("case, stable", [
    (SweepCase(0, 0.8, 1.0, 0.0, (2.0, 0.0, 0.0)), True),
    (SweepCase(1, 2.2, 0.7, 0.03, (0.0, 2.0, 0.0)), False),
])
def test_check_as_flown_predicts_a_flight_on_either_side_of_the_boundary(micro_gains, case, stable):
    r = run_case(micro_gains, VEHICLES / "micro_30g.yaml", case)
    print(r.line())
    assert r.predicted_stable is stable
    assert r.flies is stable
    if not stable:
        assert r.flight["saturated_s"] > 5.0  # a limit cycle on the tilt limit, not a near miss


def test_offboard_check_sweep_prints_each_case_and_the_agreement(micro_gains):
    p = subprocess.run([str(OFFBOARD), "check", micro_gains, "--vehicle", VEHICLES / "micro_30g.yaml", "--sweep", "4",
                        "--seed", "2", "--workers", "2", "--min-agreement", "0.75"], capture_output=True, text=True,
                       timeout=600, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stdout + p.stderr
    lines = p.stdout.splitlines()
    assert sum(line.strip().startswith("case ") for line in lines) == 4
    assert lines[-1].startswith("check and flight agree on ") and "of 4 cases" in lines[-1]


def test_offboard_check_sweep_needs_a_vehicle(micro_gains):
    p = subprocess.run([str(OFFBOARD), "check", micro_gains, "--sweep", "4"], capture_output=True, text=True,
                       timeout=300, stdin=subprocess.DEVNULL)
    assert p.returncode == 2 and "--sweep flies the vehicle of --vehicle" in p.stderr
    assert "Traceback" not in p.stderr
