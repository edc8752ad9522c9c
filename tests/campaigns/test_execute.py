"""Running a campaign: every run once, a rerun resumes, the table is the same whatever executed it."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest

from offboard.evaluation.campaign import expand, load_campaign
from offboard.evaluation.execute import RUN_COLUMNS, TABLE_NAME, run_campaign
from offboard.evaluation.summary import summarize, write_figures, write_summary
from tests.campaigns.stand_in_flight import fly
from tests.campaigns.test_campaign_files import GRID, write_campaign


def table_bytes(out: Path) -> bytes:
    return (out / TABLE_NAME).read_bytes()


def test_every_run_is_flown_once_in_run_order_and_a_failing_run_is_a_row(tmp_path: Path) -> None:
    spec = load_campaign(write_campaign(tmp_path, GRID))
    result = run_campaign(spec, tmp_path / "out", fly, jobs=1, progress=io.StringIO())
    runs = expand(spec)
    assert result.flown == len(runs) and result.reused == 0
    assert [int(r["index"]) for r in result.rows] == list(range(len(runs)))
    with (tmp_path / "out" / TABLE_NAME).open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == RUN_COLUMNS and len(rows) == len(runs)
    failed = [r for r in rows if r["controller"] == "se3" and r["seed"] == "2"]
    assert failed and all(r["ok"] == "0" and r["failure"] == "error: stand-in failure" for r in failed)
    assert all(r["rms_m"] == "nan" for r in failed)


def test_a_rerun_skips_what_the_table_holds_and_an_interrupted_table_is_completed(tmp_path: Path) -> None:
    spec = load_campaign(write_campaign(tmp_path, GRID))
    out = tmp_path / "out"
    runs = expand(spec)
    first = run_campaign(spec, out, fly, jobs=1, progress=io.StringIO(), runs=runs[:10])
    assert first.flown == 10
    # a crash mid-write leaves a partial last line: it is dropped and flown again
    with (out / TABLE_NAME).open("a") as f:
        f.write("deadbeef,99,m1.yaml")
    second = run_campaign(spec, out, fly, jobs=1, progress=io.StringIO())
    assert (second.reused, second.flown) == (10, len(runs) - 10)
    reference = tmp_path / "reference"
    run_campaign(spec, reference, fly, jobs=1, progress=io.StringIO())
    assert table_bytes(out) == table_bytes(reference)
    third = run_campaign(spec, out, fly, jobs=1, progress=io.StringIO())
    assert third.flown == 0 and table_bytes(out) == table_bytes(reference)


def test_a_table_begun_by_a_smaller_campaign_is_completed_in_the_larger_ones_run_order(tmp_path: Path) -> None:
    # the same grid with one mass error only, flown first into the same directory: its runs are the larger
    # campaign's (same run ids) at other indices
    (tmp_path / "small").mkdir()
    (tmp_path / "large").mkdir()
    small = load_campaign(write_campaign(tmp_path / "small", GRID.replace("[-0.3, 0.0, 0.3]", "[0.3]")))
    large = load_campaign(write_campaign(tmp_path / "large", GRID))
    out = tmp_path / "out"
    run_campaign(small, out, fly, jobs=1, progress=io.StringIO())
    result = run_campaign(large, out, fly, jobs=1, progress=io.StringIO())
    assert result.reused == len(expand(small)) and result.flown == len(expand(large)) - result.reused
    assert [int(r["index"]) for r in result.rows] == list(range(len(expand(large))))
    reference = tmp_path / "reference"
    run_campaign(large, reference, fly, jobs=1, progress=io.StringIO())
    assert table_bytes(out) == table_bytes(reference)


def test_rows_of_an_edited_mission_are_dropped_and_flown_again(tmp_path: Path) -> None:
    path = write_campaign(tmp_path, GRID)
    out = tmp_path / "out"
    run_campaign(load_campaign(path), out, fly, jobs=1, progress=io.StringIO())
    (tmp_path / "m2.yaml").write_text("reference: {}\n# edited\n")
    again = run_campaign(load_campaign(path), out, fly, jobs=1, progress=io.StringIO())
    half = len(expand(load_campaign(path))) // 2
    assert (again.reused, again.flown, again.dropped) == (half, half, half)


def test_worker_processes_give_the_same_table_as_one_process(tmp_path: Path) -> None:
    spec = load_campaign(write_campaign(tmp_path, GRID))
    run_campaign(spec, tmp_path / "one", fly, jobs=1, progress=io.StringIO())
    run_campaign(spec, tmp_path / "pool", fly, jobs=2, progress=io.StringIO())
    assert table_bytes(tmp_path / "one") == table_bytes(tmp_path / "pool")


def test_the_progress_line_counts_runs_and_ends_done(tmp_path: Path) -> None:
    spec = load_campaign(write_campaign(tmp_path, GRID))
    stream = io.StringIO()
    run_campaign(spec, tmp_path / "out", fly, jobs=1, progress=stream)
    last = stream.getvalue().splitlines()[-1]
    total = len(expand(spec))
    assert f"{total}/{total} runs" in last and last.endswith("done")


def test_the_summary_counts_failures_and_takes_statistics_over_the_flights_that_did_not_fail(tmp_path: Path) -> None:
    spec = load_campaign(write_campaign(tmp_path, GRID))
    result = run_campaign(spec, tmp_path / "out", fly, jobs=1, progress=io.StringIO())
    cells = summarize(result.rows)
    assert len(cells) == 2 * 6 * 2 and all(c.runs == 3 for c in cells)
    for c in cells:
        members = [r for r in result.rows if (r["mission"], r["scenario"], r["controller"]) ==
                   (c.mission, c.scenario, c.controller)]
        good = sorted(float(r["rms_m"]) for r in members if r["ok"] == "1")
        assert c.failures == 3 - len(good)
        if good:
            assert c.rms_median_m == pytest.approx(good[len(good) // 2] if len(good) % 2 else
                                                   0.5 * (good[len(good) // 2 - 1] + good[len(good) // 2]))
    csv_path, md_path = write_summary(cells, tmp_path / "out")
    assert len(csv_path.read_text().splitlines()) == len(cells) + 1
    assert md_path.read_text().count("\n") == len(cells) + 2
    figures = write_figures(result.rows, tmp_path / "out")
    assert [p.name for p in figures] == ["rms_m1.png", "rms_m2.png", "rms_vs_mass_error.png"]
    assert all(p.stat().st_size > 1000 for p in figures)


def test_a_local_ray_runtime_gives_the_same_table_as_local_processes(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    spec = load_campaign(write_campaign(tmp_path, GRID))
    runs = expand(spec)[:12]
    run_campaign(spec, tmp_path / "local", fly, jobs=1, progress=io.StringIO(), runs=runs)
    run_campaign(spec, tmp_path / "ray", fly, use_ray=True, progress=io.StringIO(), runs=runs)
    assert table_bytes(tmp_path / "local") == table_bytes(tmp_path / "ray")


def test_a_local_ray_runtime_is_our_own_even_when_the_environment_names_a_cluster(tmp_path: Path,
                                                                                 monkeypatch) -> None:
    """``--ray`` without an address starts a runtime for the campaign: RAY_ADDRESS (nothing listens there) is not
    joined, as plain ``ray.init()`` would."""
    pytest.importorskip("ray")
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")
    spec = load_campaign(write_campaign(tmp_path, GRID))
    runs = expand(spec)[:4]
    run_campaign(spec, tmp_path / "local", fly, jobs=1, progress=io.StringIO(), runs=runs)
    run_campaign(spec, tmp_path / "ray", fly, use_ray=True, progress=io.StringIO(), runs=runs)
    assert table_bytes(tmp_path / "local") == table_bytes(tmp_path / "ray")


def test_box_plots_stay_readable_at_any_grid_size(tmp_path: Path) -> None:
    """Twelve scenarios of five controllers wrap into rows of at most four panels of one size (the figure was one row
    4840 px wide); each panel title fits its panel."""
    import matplotlib.image as mpimg

    controllers = ["nab", "nab-frozen", "se3", "se3-integral", "px4-position"]
    scenarios = [f"mass +{k * 10} %, wind {k % 3 * 2.5:g} m/s, noise x{k % 2 + 1}" for k in range(12)]
    rows = [{"mission": "m.yaml", "scenario": s, "controller": c, "ok": "1", "rms_m": str(0.01 * (1 + i + j)),
             "mass_error": "0.0"} for i, s in enumerate(scenarios) for j, c in enumerate(controllers) for _ in range(3)]
    (tmp_path / "many").mkdir()
    (tmp_path / "one").mkdir()
    (path,) = write_figures(rows, tmp_path / "many")
    height, width = mpimg.imread(path).shape[:2]
    (single,) = write_figures([r for r in rows if r["scenario"] == scenarios[0]], tmp_path / "one")
    one_h, one_w = mpimg.imread(single).shape[:2]
    assert width <= 1600 and height >= 2.5 * one_h  # three rows of four, each about one panel high
    assert width >= 3.5 * one_w * 0.8  # four panels of the single panel's width
