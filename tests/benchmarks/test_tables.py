"""The README's benchmark tables are written from one run's figures (bench.tables), never by hand."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bench import tables
from bench.__main__ import SUMMARY_JSON
from bench._common import figure

SUMMARY = {"started": "2026-12-15 09:00 UTC", "ended": "09:10 UTC", "command": "python -m bench",
           "machine": {"cores": 2, "cpu": "Test CPU", "python": "3.11.7", "load_1min": 0.4},
           "benches": ["bench_core"],
           "figures": [{"bench": "bench_core", **figure("controller step", "9.9 µs", "≤ 20 µs", True)},
                       {"bench": "bench_flights", **figure("paper plant", "1.2 flights/s", "≥ 5", False)},
                       {"bench": "bench_x", **figure("no target", "3", "–", None)}]}


def test_summary_table_lists_every_figure_with_its_verdict_and_the_run_it_came_from() -> None:
    text = tables.summary_table(SUMMARY)
    assert text.startswith("One `python -m bench` run, 2026-12-15 09:00 UTC to 09:10 UTC, on Test CPU (2 cores")
    assert "| `bench_core` | controller step | 9.9 µs | ≤ 20 µs | yes |" in text
    assert "| `bench_flights` | paper plant | 1.2 flights/s | ≥ 5 | **no** |" in text
    assert "| `bench_x` | no target | 3 | – | – |" in text


def test_replace_block_fills_between_the_markers_and_refuses_a_document_without_them() -> None:
    doc = "a\n<!-- bench:summary -->\nold\n<!-- /bench:summary -->\nb\n"
    assert tables.replace_block(doc, "summary", "new") == "a\n<!-- bench:summary -->\nnew\n<!-- /bench:summary -->\nb\n"
    with pytest.raises(SystemExit, match="no <!-- bench:summary -->"):
        tables.replace_block("no markers here", "summary", "new")


def test_readme_carries_the_summary_block_benchmarks_doc_the_latency_and_service_doc_the_stage_block() -> None:
    repo = Path(tables.REPO)
    readme = (repo / "README.md").read_text()
    assert "<!-- bench:summary -->" in readme and "<!-- /bench:summary -->" in readme
    assert "<!-- bench:latency -->" not in readme  # the history and the per-rate tables live in docs/benchmarks.md
    benchmarks = (repo / "docs" / "benchmarks.md").read_text()
    assert "<!-- bench:latency -->" in benchmarks and "<!-- /bench:latency -->" in benchmarks
    service = (repo / "docs" / "service.md").read_text()
    assert "<!-- bench:stages -->" in service


def test_every_bench_main_returns_its_readme_rows() -> None:
    """Each bench_* module's main() is annotated to return the rows ``python -m bench`` collects."""
    import importlib
    import inspect
    import pkgutil

    bench_dir = Path(tables.REPO) / "bench"
    names = [m.name for m in pkgutil.iter_modules([str(bench_dir)]) if m.name.startswith("bench_")
             and m.name != "bench_stages"]  # the stages go to docs/service.md's own table
    assert names
    for name in names:
        module = importlib.import_module(f"bench.{name}")
        returns = str(inspect.signature(module.main).return_annotation)
        assert "list[dict[str, object]]" in returns, f"bench.{name}.main returns {returns}, not its figures"


def test_python_m_bench_tables_without_figures_says_what_to_run(tmp_path: Path) -> None:
    missing = tmp_path / "latency.json"
    r = subprocess.run([sys.executable, "-m", "bench.tables", str(missing)], capture_output=True, text=True,
                       cwd=tables.REPO, timeout=60)
    assert r.returncode == 2
    assert f"{missing} not found (run python -m bench first)" in r.stderr


def test_summary_file_is_where_tables_reads_it() -> None:
    assert SUMMARY_JSON == tables.SUMMARY_JSON
    json.dumps(SUMMARY)  # the record is JSON as written


def test_the_tables_take_the_latency_of_the_full_run_not_a_later_run_of_one_bench(tmp_path: Path,
                                                                                monkeypatch) -> None:
    later = tmp_path / "latency.json"
    later.write_text(json.dumps({"date": "later"}))
    monkeypatch.setattr(tables, "LATENCY_JSON", later)
    monkeypatch.setattr(tables, "STAGES_JSON", tmp_path / "stages.json")
    run = {**SUMMARY, "latency": {"date": "the run"}, "stages": {"date": "the run's stages"}}
    results, stages, source = tables.figures_to_write(run, None)
    assert results == {"date": "the run"} and stages == {"date": "the run's stages"}
    assert source == str(tables.SUMMARY_JSON)
    # a summary of some benches only, or an explicit file: that file's figures
    assert tables.figures_to_write({**run, "command": "python -m bench bench_service"}, None)[0] == {"date": "later"}
    assert tables.figures_to_write(run, later)[0] == {"date": "later"}
    assert tables.figures_to_write(None, tmp_path / "missing.json") is None
