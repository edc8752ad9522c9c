"""Mission files through the installed console script: ``offboard replicate --mission`` offline (the figure-eight
and the square), and bad mission files refused with one line naming the file and the key (or the CSV line),
exit status 2, before anything is simulated or flown."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from offboard.missions import load_mission

OFFBOARD = str(Path(sys.executable).with_name("offboard"))
REPO = Path(__file__).resolve().parents[2]
MISSIONS = REPO / "configs" / "missions"
TIMEOUT_S = 300.0


def offboard(*args: str | Path, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([OFFBOARD, *map(str, args)], capture_output=True, text=True, timeout=TIMEOUT_S, cwd=cwd)


# measured (paper.yaml's law on the paper's plant, dt 0.01 s): figure8 RMS norm 7.6 mm, square 2.2 mm
@pytest.mark.parametrize("mission, rms_bound_m", [("figure8", 0.025), ("square", 0.007)])
def test_replicate_mission_flies_the_missions_reference_offline_from_its_start(tmp_path: Path, mission: str,
                                                                              rms_bound_m: float) -> None:
    path = MISSIONS / f"{mission}.yaml"
    r = offboard("replicate", "--mission", path, "--out", tmp_path, "--no-figures")
    assert r.returncode == 0, r.stdout + r.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    reference, _ = load_mission(path)
    # the whole mission and the 5 s hold after it, no early stop
    assert m["failure"] is None and m["simulated_s"] == pytest.approx(np.ceil((reference.tf_s + 5.0) / 0.01) * 0.01)
    rms = np.linalg.norm([m["rms_error_m"][a] for a in "xyz"])
    print(f"{mission}: RMS {rms * 1e3:.2f} mm")
    assert rms < rms_bound_m
    # the desired columns are the mission's positions, and the plant started at rest at its start
    rows = list(csv.DictReader((tmp_path / "trajectory.csv").open()))
    t = np.array([float(row["t"]) for row in rows])
    desired = np.array([[float(row[k]) for k in ("xd", "yd", "zd")] for row in rows])
    np.testing.assert_allclose(desired, reference.sample_many(t)[:, 0:3], atol=1e-12)
    first = [float(rows[0][k]) for k in ("x", "y", "z")]
    np.testing.assert_allclose(first, reference.start_m, atol=1e-12)
    assert np.ptp(desired[:, 0]) > 3.0  # it went somewhere: 4 m sides, a 6 m figure-eight


def _refusal(tmp_path: Path, text: str, csv_text: str | None = None, command: str = "replicate") -> str:
    mission = tmp_path / "mission.yaml"
    mission.write_text(text)
    if csv_text is not None:
        (tmp_path / "path.csv").write_text(csv_text)
    args = ["--out", tmp_path / "out"] if command == "replicate" else ["--udp-out", "127.0.0.1:9", "--config",
                                                                      REPO / "tests/references/data/service.yaml"]
    r = offboard(command, "--mission", mission, *args)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
    return lines[0]


WAYPOINTS = "reference:\n  type: waypoints\n"


@pytest.mark.parametrize("text, key, problem", [
    (WAYPOINTS + "  points_m: [[0, 0, 0], [1, 0, 1], [2, 0, 1]]\n  times_s: [0, 5, 4]\n",
     "reference.times_s", "must increase: 4 s at waypoint 2 after 5 s"),
    (WAYPOINTS + "  points_m: [[0, 0, 1]]\n  max_speed_m_s: 1\n", "reference.points_m", "at least two points"),
    (WAYPOINTS + "  points_m: [[0, 0, 1], [1, .nan, 1]]\n  max_speed_m_s: 1\n", "reference.points_m",
     "point 1 is not finite"),
    ("reference:\n  type: circle\n  center_m: [0, 0]\n  height_m: 2\n  radius_m: .nan\n  period_s: 10\n",
     "reference.radius_m", "must be finite"),
    ("reference:\n  type: circle\n  center_m: [0, 0]\n  height_m: 2\n  radius_m: 1\n  period_s: 10\n  lapz: 2\n",
     "reference.lapz", "unknown key (did you mean laps?)"),
    ("trajectory:\n  type: hover\n  start_m: [0, 0, 1]\n", "trajectory", "unknown key"),
    ("reference:\n  type: spiral\n", "reference.type", "must be one of"),
    # 3 m at 2 s a lap: 29.6 m/s², beyond g tan(1.2 rad) = 25.2 m/s² of configs/paper.yaml's envelope
    ("reference:\n  type: circle\n  center_m: [0, 0]\n  height_m: 2\n  radius_m: 3\n  period_s: 2\n",
     "reference", "a tilt of 1.25 rad > the controller.attitude_envelope.max_tilt_rad of"),
], ids=["times_not_increasing", "one_point", "nan_point", "nan_number", "unknown_key", "not_a_mission",
        "unknown_type", "beyond_the_tilt_limit"])
def test_replicate_refuses_a_bad_mission_naming_the_file_and_the_key(tmp_path: Path, text: str, key: str,
                                                                     problem: str) -> None:
    line = _refusal(tmp_path, text)
    assert f"{tmp_path / 'mission.yaml'}: {key}: " in line and problem in line, line


@pytest.mark.parametrize("csv_text, problem", [
    ("t,x,y,z\n0,0,0,1\n1,1,0,1\n1,2,0,1\n", "line 4: time 1 s does not increase"),
    ("0,0,0,1\n1,1,0,1\n2,2,zero,1\n", "line 3: not numbers"),
    ("0,0,0,1\n", "at least two rows"),
], ids=["times_not_increasing", "bad_line", "one_row"])
def test_replicate_refuses_a_bad_csv_naming_the_mission_key_and_the_csv_line(tmp_path: Path, csv_text: str,
                                                                             problem: str) -> None:
    text = "reference:\n  type: csv\n  file: path.csv\n  derivatives: finite_difference\n"
    line = _refusal(tmp_path, text, csv_text)
    assert f"{tmp_path / 'mission.yaml'}: reference.file: {tmp_path / 'path.csv'}: " in line and problem in line, line


def test_run_refuses_a_mission_beyond_the_services_tilt_limit_before_connecting(tmp_path: Path) -> None:
    # 3 m at 4 s a lap: 7.4 m/s², within the paper's 1.2 rad envelope but beyond safety.max_tilt_deg = 35° (6.9)
    text = "reference:\n  type: circle\n  center_m: [0, 0]\n  height_m: 2\n  radius_m: 3\n  period_s: 4\n"
    line = _refusal(tmp_path, text, command="run")
    assert f"{tmp_path / 'mission.yaml'}: reference: " in line and "safety.max_tilt_deg of" in line, line


def test_a_csv_mission_replicates_from_its_table(tmp_path: Path) -> None:
    t = np.linspace(0.0, 20.0, 201)
    north, up = 2.0 * np.sin(2 * np.pi * t / 20.0) ** 2, 1.0 - np.cos(np.pi * t / 20)
    table = np.column_stack([t, north, np.zeros_like(t), up])
    np.savetxt(tmp_path / "path.csv", table, delimiter=",", header="t,north,east,up", comments="")
    (tmp_path / "mission.yaml").write_text("reference:\n  type: csv\n  file: path.csv\n  smoothing: 0\n")
    r = offboard("replicate", "--mission", tmp_path / "mission.yaml", "--out", tmp_path / "out", "--no-figures")
    assert r.returncode == 0, r.stdout + r.stderr
    rows = list(csv.DictReader((tmp_path / "out" / "trajectory.csv").open()))
    at_10 = next(row for row in rows if abs(float(row["t"]) - 10.0) < 1e-9)
    assert float(at_10["xd"]) == pytest.approx(0.0, abs=1e-6) and float(at_10["zd"]) == pytest.approx(1.0, abs=1e-6)
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["failure"] is None and max(m["max_abs_error_m"].values()) < 0.05


def test_allow_saturation_lets_a_reference_beyond_the_tilt_limit_through(tmp_path: Path) -> None:
    text = ("reference:\n  type: circle\n  center_m: [0, 0]\n  height_m: 2\n  radius_m: 3\n  period_s: 2\n"
            "  laps: 0.5\n  ramp_s: 0.5\n  allow_saturation: true\n")
    (tmp_path / "mission.yaml").write_text(text)
    r = offboard("replicate", "--mission", tmp_path / "mission.yaml", "--out", tmp_path / "out", "--no-figures",
                 "--duration", "2")
    assert r.returncode in (0, 1), r.stdout + r.stderr  # simulated (the paper's plant may not follow it)
    assert (tmp_path / "out" / "metrics.json").exists()
