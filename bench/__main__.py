"""``python -m bench [bench_NAME ...]``: every benchmark of the project, each printing its figures beside its target.

Each bench's ``main()`` returns its README rows (``bench._common.figure``); this run writes them, with the date,
the command and the machine, to ``out/bench/summary.json``, from which ``python -m bench.tables`` writes the
README's benchmark table: the table is one run's output. The latency and stage figures this run measured
(``out/bench/latency.json``, ``out/bench/stages.json``) are copied into the same file, so that a later run of one
bench alone does not mix its figures into the tables.
"""

from __future__ import annotations

import datetime as dt
import importlib
import json
import pkgutil
import sys
from pathlib import Path

from bench._common import REPO, machine

SUMMARY_JSON = REPO / "out" / "bench" / "summary.json"
DETAILS = {"bench_service": ("latency", REPO / "out" / "bench" / "latency.json"),
           "bench_stages": ("stages", REPO / "out" / "bench" / "stages.json")}  # what tables reads beside the rows


def main() -> int:
    only = sys.argv[1:]
    here = Path(__file__).resolve().parent
    started = dt.datetime.now(dt.timezone.utc)
    rows: list[dict[str, object]] = []
    benches: list[str] = []
    for info in sorted(pkgutil.iter_modules([str(here)]), key=lambda m: m.name):
        if not info.name.startswith("bench_") or (only and info.name not in only):
            continue
        module = importlib.import_module(f"bench.{info.name}")
        print(f"== {info.name}: {(module.__doc__ or '').strip().splitlines()[0]}", flush=True)
        figures = module.main()
        benches.append(info.name)
        for f in figures or []:
            rows.append({"bench": info.name, **f})
    ended = dt.datetime.now(dt.timezone.utc)
    summary: dict[str, object] = {
        "started": started.strftime("%Y-%m-%d %H:%M UTC"), "ended": ended.strftime("%H:%M UTC"),
        "command": "python -m bench" + (" " + " ".join(only) if only else ""), "machine": machine(),
        "benches": benches, "figures": rows}
    for name, (key, path) in DETAILS.items():
        if name in benches and path.is_file():
            summary[key] = json.loads(path.read_text())
    SUMMARY_JSON.parent.mkdir(parents=True, exist_ok=True)
    SUMMARY_JSON.write_text(json.dumps(summary, indent=1, ensure_ascii=False) + "\n")
    print(f"figures of this run in {SUMMARY_JSON} (python -m bench.tables writes the README's tables from it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
