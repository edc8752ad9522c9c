"""``offboard campaign`` through the installed console script: flights, table, summary, figures, resume, Ray."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.campaigns.table import rows
from tests.cli.conftest import FLIGHT_TIMEOUT_S, offboard

DATA = Path(__file__).resolve().parent / "data"
SMALL = DATA / "small.yaml"  # 2 controllers × 2 mass errors × 2 seeds of a 4 s flight


def test_campaign_flies_writes_table_summary_and_figures_and_a_rerun_resumes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = offboard("campaign", SMALL, "--out", out, "--jobs", "2", "--limit", "4", "--no-figures",
                     timeout_s=FLIGHT_TIMEOUT_S)
    assert first.returncode == 0, first.stderr
    assert "4 runs (4 flown now, 0 from the table)" in first.stdout
    assert "campaign [" in first.stderr and "4/4 runs" in first.stderr
    assert not list(out.glob("*.png"))
    # --limit spreads over the cells: one run of each of the 4 (2 controllers × 2 masses), their first seed
    limited = rows(out)
    assert {(r["controller"], r["mass_error"]) for r in limited} == {
        (c, m) for c in ("nab", "se3-integral") for m in ("0.0", "0.3")}
    assert {r["seed"] for r in limited} == {"0"}
    second = offboard("campaign", SMALL, "--out", out, "--jobs", "1", "--quiet", timeout_s=FLIGHT_TIMEOUT_S)
    assert second.returncode == 0, second.stderr
    assert "8 runs (4 flown now, 4 from the table)" in second.stdout and "campaign [" not in second.stderr
    table = rows(out)
    assert [r["index"] for r in table] == [str(i) for i in range(8)]
    assert all(r["ok"] == "1" and r["path"] == "offline" for r in table), table
    nominal = [float(r["rms_m"]) for r in table if r["mass_error"] == "0.0"]
    heavy = [float(r["rms_m"]) for r in table if r["mass_error"] == "0.3"]
    # the flights are real: tracking within decimetres nominally, and a 30 % heavier vehicle is tracked worse
    assert max(nominal) < 0.25 and min(heavy) > max(nominal)
    # seeds differ (noise, gusts), controllers differ
    assert len({r["rms_m"] for r in table}) == 8
    summary = (out / "summary.md").read_text()
    assert summary.count("| short_move |") == 4 and "se3-integral" in summary
    assert (out / "by_mission.md").read_text() in second.stdout
    assert "| mass_error=0.3 | " in second.stdout and "| scenario | nab | se3-integral |" in second.stdout
    assert sorted(p.name for p in out.glob("*.png")) == ["rms_short_move.png", "rms_vs_mass_error.png"]


def test_campaign_on_a_local_ray_runtime_gives_the_table_of_local_processes(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    local, on_ray = tmp_path / "local", tmp_path / "ray"
    a = offboard("campaign", SMALL, "--out", local, "--jobs", "2", "--quiet", "--no-figures",
                 timeout_s=FLIGHT_TIMEOUT_S)
    b = offboard("campaign", SMALL, "--out", on_ray, "--ray", "--quiet", "--no-figures", timeout_s=FLIGHT_TIMEOUT_S)
    assert a.returncode == 0 and b.returncode == 0, (a.stderr, b.stderr)
    assert (local / "runs.csv").read_bytes() == (on_ray / "runs.csv").read_bytes()


def test_campaign_joins_a_ray_cluster_at_its_address(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    # a cluster of our own (this process is its driver; shutdown ends every process it started)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        address = ray.get_runtime_context().gcs_address
        done = offboard("campaign", SMALL, "--out", tmp_path / "out", "--ray-address", address, "--limit", "2",
                        "--quiet", "--no-figures", timeout_s=FLIGHT_TIMEOUT_S)
        assert done.returncode == 0, done.stderr
        assert len(rows(tmp_path / "out")) == 2
        # the runs were the cluster's: its tasks ran there
        assert "2 runs (2 flown now" in done.stdout
    finally:
        ray.shutdown()


@pytest.mark.parametrize(("args", "words"), [
    (("campaign", DATA / "nope.yaml", "--out", "OUT"), "nope.yaml: file not found"),
    (("campaign", SMALL, "--out", "OUT", "--jobs", "0"), "--jobs must be at least 1"),
    (("campaign", SMALL, "--out", "OUT", "--limit", "0"), "--limit must be at least 1"),
    (("campaign", DATA / "short_move.yaml", "--out", "OUT"), "short_move.yaml: reference: unknown key"),
    (("campaign", DATA / "paper_wind.yaml", "--out", "OUT"),
     "paper_wind.yaml: scenario wind_m_s=2: wind_m_s = 2: the paper's plant (plant.model: paper) has no wind model"),
    (("campaign", DATA / "x500_noise.yaml", "--out", "OUT"),
     "x500_noise.yaml: scenario noise_scale=2: noise_scale=2 would do nothing: the vehicle file has no sensor noise"),
    (("campaign", SMALL, "--out", "OUT", "--ray-address", "127.0.0.1:1"),
     "cannot reach the Ray cluster at 127.0.0.1:1 (Connection refused)"),
])
def test_campaign_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: tuple[object, ...], words: str) -> None:
    done = offboard(*[tmp_path / "out" if a == "OUT" else a for a in args])
    assert done.returncode == 2 and words in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "out" / "runs.csv").exists()
