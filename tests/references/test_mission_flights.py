"""The figure-eight and the waypoint square flown end to end: ``offboard run --mission`` (the installed console
script) against the in-process lockstep emulator, from the ground (``trajectory_start: config``: a join climbs to
the mission's start)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from tests.service.emulated_run import fly

pytestmark = pytest.mark.sitl

REPO = Path(__file__).resolve().parents[2]
SERVICE = Path(__file__).resolve().parent / "data" / "service.yaml"


# measured (tests/cli/data/scenario.yaml's gains, the paper's vehicle, lockstep): figure8 RMS 2.2 cm and at most 4.9 cm;
# square 1.7 cm and 4.9 cm. Bounds about 3x.
@pytest.mark.parametrize("mission, rms_bound_m, north_span_m", [("figure8", 0.065, 6.0), ("square", 0.05, 4.0)])
def test_run_mission_flies_the_missions_reference_against_the_emulator(tmp_path: Path, mission: str,
                                                                      rms_bound_m: float, north_span_m: float) -> None:
    f = asyncio.run(fly(tmp_path, "--arm", "--mission", str(REPO / "configs" / "missions" / f"{mission}.yaml"),
                        config=SERVICE, timeout_s=300.0))
    assert f.rc == 0, f.out
    assert "flight complete" in f.out and f"mission {REPO / 'configs' / 'missions' / mission}.yaml: " in f.out
    m = json.loads((tmp_path / "logs" / "metrics.json").read_text())
    print(f"{mission}: RMS {m['rms_norm_m'] * 100:.2f} cm, max {m['max_error_m'] * 100:.2f} cm over "
          f"{m['trajectory_sim_s']:.1f} s")
    assert m["rms_norm_m"] < rms_bound_m and m["max_error_m"] < 3 * 0.05
    # the vehicle itself (the emulator's true state) went around the mission's path, at the mission's height
    assert np.ptp(f.north_m) == pytest.approx(north_span_m, abs=0.2)
    assert np.max(f.up_m) == pytest.approx(2.5, abs=0.15)


def test_demo_mission_flies_the_square_from_the_ground_on_the_default_vehicle(tmp_path: Path) -> None:
    import subprocess
    import sys

    r = subprocess.run([str(Path(sys.executable).with_name("offboard")), "demo", "--mission",
                        str(REPO / "configs" / "missions" / "square.yaml"), "--no-figures", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "mission" in r.stdout.splitlines()[0] and "flight complete" in r.stdout
    m = json.loads((tmp_path / "metrics.json").read_text())
    # measured on the non-ideal default vehicle (airframe gains): RMS 14 cm (most of it in the climb), max 42 cm
    print(f"demo square: RMS {m['rms_norm_m'] * 100:.1f} cm, max {m['max_error_m'] * 100:.1f} cm")
    assert m["ok"] and m["rms_norm_m"] < 0.4 and m["max_error_m"] < 1.2
    # the reference it flew: the square's corners, at 2.5 m
    rows = np.genfromtxt(tmp_path / "logs" / "trajectory.csv", delimiter=",", names=True)
    for corner in ([4.0, 0.0], [4.0, 4.0], [0.0, 4.0]):
        assert np.min(np.hypot(rows["xd"] - corner[0], rows["yd"] - corner[1])) < 1e-6
    assert np.max(rows["zd"]) == pytest.approx(2.5, abs=1e-9)


def test_run_mission_facing_the_direction_of_travel_turns_the_vehicle_with_the_figure_eight(tmp_path: Path) -> None:
    import yaml

    mission = yaml.safe_load((REPO / "configs" / "missions" / "figure8.yaml").read_text())
    mission["reference"]["yaw"] = {"type": "travel", "min_speed_m_s": 0.3}
    path = tmp_path / "figure8_travel.yaml"
    path.write_text(yaml.safe_dump(mission))
    f = asyncio.run(fly(tmp_path, "--arm", "--mission", str(path), config=SERVICE, timeout_s=300.0))
    assert f.rc == 0, f.out
    rows = np.genfromtxt(tmp_path / "logs" / "controller.csv", delimiter=",", names=True, dtype=None, encoding=None)
    flying = rows[rows["phase"] == "trajectory"]
    psi_d = np.unwrap(flying["psi_d_rad"])
    error = np.angle(np.exp(1j * (flying["psi_d_rad"] - flying["psi_rad"])))
    m = json.loads((tmp_path / "logs" / "metrics.json").read_text())
    print(f"heading turned {np.ptp(psi_d):.2f} rad, yaw error RMS {np.sqrt(np.mean(error**2)):.3f} rad, "
          f"position RMS {m['rms_norm_m'] * 100:.2f} cm")
    # measured: ψ_d over 4.7 rad (a loop each way), yaw error RMS 0.16 rad, position RMS 2.2 cm
    assert np.ptp(psi_d) > 4.0
    assert np.sqrt(np.mean(error**2)) < 0.5 and m["rms_norm_m"] < 0.065


def test_after_an_offboard_loss_the_figure_eight_is_rejoined_where_it_was_left_and_flown_to_its_end(
        tmp_path: Path) -> None:
    from offboard.service.demo import fly_demo

    messages: list[str] = []
    outage = [[14.0, 15.5]]  # simulated s, both ways: PX4's offboard-loss failsafe (Hold) in the first loop
    sim = {"faults": {"seed": 3, "uplink": {"outages_s": outage}, "downlink": {"outages_s": outage}}}
    report = fly_demo(tmp_path, figures=False, sim_overrides=sim, service_overrides={"hold_s": 1.0},
                      say=messages.append, mission=REPO / "configs" / "missions" / "figure8.yaml")
    text = "\n".join(messages)
    assert report["ok"], report["message"] + "\n" + text
    assert report["vehicle_offboard_losses"] >= 1 and "rejoining the reference where it was left" in text
    rows = np.genfromtxt(tmp_path / "logs" / "trajectory.csv", delimiter=",", names=True)
    resumed = rows["t"] > rows["t"][np.argmax(np.diff(rows["t"]) > 1.0) + 1] - 1e-9  # after the gap in the log
    before, after = rows["xd"][~resumed], rows["xd"][resumed]
    print(f"log gap at t = {rows['t'][~resumed][-1]:.2f} s; desired north before {before.min():.2f} .. "
          f"{before.max():.2f} m, after {after.min():.2f} .. {after.max():.2f} m")
    # the rest of the path was flown after the loss: the second loop's far (south) tip, then back to the centre
    assert rows["xd"][resumed].min() < -2.9 and rows["xd"][~resumed].min() > -1.0
    np.testing.assert_allclose([rows["x"][-1], rows["y"][-1], rows["z"][-1]], [0.0, 0.0, 2.5], atol=0.5)
