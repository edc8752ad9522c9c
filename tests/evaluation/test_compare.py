"""The default-vs-tuned comparison: one row per mission and vehicle, one column per controller and gains."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from offboard.baselines.tuning import SCENARIOS

MISSION = "reference:\n  type: hover\n  start_m: [0.0, 0.0, 3.0]\n"
GAINS = "controllers:\n  se3:\n    gains: {k_x_1_s2: [6, 6, 8], k_v_1_s: [4, 4, 5]}\n"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "offboard.evaluation.compare", *args], capture_output=True,
                          text=True, timeout=600)


def test_the_table_has_a_row_per_mission_and_vehicle_and_a_column_per_controller_and_gains(tmp_path: Path):
    (tmp_path / "hover.yaml").write_text(MISSION)
    (tmp_path / "gains.yaml").write_text(GAINS)
    proc = _run("--gains", str(tmp_path / "gains.yaml"), str(tmp_path / "hover.yaml"))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "| mission | vehicle | se3 default | se3 tuned |"
    rows = [line.split(" | ") for line in lines[2:]]
    assert len(rows) == len(SCENARIOS) + 1 and all(r[0] == "| hover" for r in rows)  # and a day in wind
    for r in rows:  # RMS in metres, a few centimetres in hover
        assert all(0.0 < float(c.strip(" |")) < 0.5 for c in r[2:])


def test_a_bad_gains_file_is_one_line_naming_the_key(tmp_path: Path):
    (tmp_path / "hover.yaml").write_text(MISSION)
    (tmp_path / "gains.yaml").write_text("controllers:\n  pid: {gains: {}}\n")
    proc = _run("--gains", str(tmp_path / "gains.yaml"), str(tmp_path / "hover.yaml"))
    assert proc.returncode == 2
    assert "controllers.pid: unknown controller" in proc.stderr and "Traceback" not in proc.stderr
