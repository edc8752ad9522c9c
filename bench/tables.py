"""Write the benchmark tables of README.md, docs/benchmarks.md and docs/service.md from one run's figures.

``python -m bench.tables [LATENCY_JSON]`` reads ``out/bench/summary.json`` (every bench's figures, written by
``python -m bench``, with the latency and stage figures of the same run), and replaces what lies between the
``<!-- bench:summary -->``, ``<!-- bench:latency -->`` and ``<!-- bench:stages -->`` markers and their closing
``<!-- /bench:NAME -->`` with tables made from them: both documents show the same run. The summary table is
written only from a run of every bench (``python -m bench`` with no names). With ``LATENCY_JSON`` (or a summary
without latency figures), the latency tables come from that file (``out/bench/latency.json`` by default, which
``python -m bench bench_service`` also writes) and the stage table from ``out/bench/stages.json``.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from bench._common import REPO

LATENCY_JSON = REPO / "out" / "bench" / "latency.json"
SUMMARY_JSON = REPO / "out" / "bench" / "summary.json"
STAGES_JSON = REPO / "out" / "bench" / "stages.json"
NAMES = {"raw": "asyncio echo, no decode", "echo": "pymavlink echo (**floor**)", "offboard": "`offboard run`",
         "mavsdk": "MAVSDK `set_attitude`, same law", "internal": "`offboard run` receipt → send (its CSV)"}


def _us(x: float) -> str:
    if not math.isfinite(x):
        return "–"
    return f"{x / 1000:.1f} ms" if x >= 1000 else f"{x:.0f} µs"


def _floor(results: dict[str, Any], rate_hz: float) -> dict[str, float] | None:
    for r in results["rows"]:
        if r["client"] == "echo" and r["rate_hz"] == rate_hz and r["round_trip_us"]["n"]:
            return r["round_trip_us"]
    return None


def provenance(results: dict[str, Any]) -> str:
    m = results["machine"]
    return (f"Measured {results['date']} with `{results['command']}` on {m['cpu']} ({m['cores']} cores, "
            f"shared with other work; load average {m['load_1min']:.1f} at the end), Python {m['python']}.")


def latency_table(results: dict[str, Any], clients: tuple[str, ...] = ("raw", "echo", "offboard", "mavsdk"),
                  internal: bool = True) -> str:
    """Rate × client: p50 / p99 / max socket to socket, and the ratio of p50 and p99 to the floor."""
    lines = ["| rate | client | p50 | p99 | max | p50 / floor | p99 / floor |", "|---|---|---|---|---|---|---|"]
    for r in results["rows"]:
        if r["client"] not in clients:
            continue
        floor = _floor(results, r["rate_hz"])
        entries = [(NAMES[r["client"]], r["round_trip_us"])]
        if internal and "internal_us" in r:
            entries.append((NAMES["internal"], r["internal_us"]))
        for name, s in entries:
            if not s["n"]:
                lines.append(f"| {r['rate_hz']:g} Hz | {name} | no answer ({r.get('error') or 'no data'}) "
                             "| | | | |")
                continue
            ratio = (f"{s['p50'] / floor['p50']:.2f}× | {s['p99'] / floor['p99']:.2f}×" if floor else "– | –")
            lines.append(f"| {r['rate_hz']:g} Hz | {name} | {_us(s['p50'])} | {_us(s['p99'])} | {_us(s['max'])} "
                         f"| {ratio} |")
    return "\n".join(lines)


def verdict_line(results: dict[str, Any]) -> str:
    t = results["targets"]
    floor = _floor(results, t["rate_hz"])
    for r in results["rows"]:
        if r["client"] == "offboard" and r["rate_hz"] == t["rate_hz"] and r["round_trip_us"]["n"] and floor:
            s = r["round_trip_us"]
            ratio = s["p50"] / floor["p50"]
            p50_ok, p99_ok = ratio <= t["p50_ratio"], s["p99"] <= t["p99_us"]
            return (f"Targets at {t['rate_hz']:g} Hz: p50 ≤ {t['p50_ratio']:g}× the floor "
                    f"({'met' if p50_ok else 'missed'}: {ratio:.2f}×), p99 ≤ {t['p99_us'] / 1000:g} ms "
                    f"({'met' if p99_ok else 'missed'}: {_us(s['p99'])}).")
    return "No verdict: the run has no `offboard run` or floor row at the target rate."


def stages_table(stages: dict[str, Any]) -> str:
    lines = ["| stage | paced at 250 Hz, p50 / p99 | back to back, p50 / p99 |", "|---|---|---|"]
    for name, paced in stages["paced"].items():
        hot = stages["hot"][name]
        lines.append(f"| {name} | {_us(paced['p50'])} / {_us(paced['p99'])} | {_us(hot['p50'])} / "
                     f"{_us(hot['p99'])} |")
    return "\n".join(lines)


def summary_table(summary: dict[str, Any]) -> str:
    """The README's benchmark table: every figure of one ``python -m bench`` run, with its target."""
    m = summary["machine"]
    lines = [f"One `{summary['command']}` run, {summary['started']} to {summary['ended']}, on {m['cpu']} "
             f"({m['cores']} cores, shared with other work; load average {m['load_1min']:.1f} at the end), "
             f"Python {m['python']}:", "", "| bench | figure | measured | target | met |", "|---|---|---|---|---|"]
    for f in summary["figures"]:
        met = "–" if f["met"] is None else ("yes" if f["met"] else "**no**")
        lines.append(f"| `{f['bench']}` | {f['figure']} | {f['measured']} | {f['target']} | {met} |")
    return "\n".join(lines)


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with what lies between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->`` set to ``body``."""
    pattern = re.compile(rf"(<!-- bench:{name} -->\n).*?(<!-- /bench:{name} -->)", re.S)
    if not pattern.search(text):
        raise SystemExit(f"no <!-- bench:{name} --> ... <!-- /bench:{name} --> block to fill")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text, count=1)


def figures_to_write(summary: dict[str, Any] | None, latency_json: Path | None
                     ) -> tuple[dict[str, Any], dict[str, Any] | None, str] | None:
    """The latency and stage figures the tables are made of, and where they came from: those of the full run in
    ``summary`` unless ``latency_json`` is given (or the summary has none), else that file's (default
    ``LATENCY_JSON``) and ``STAGES_JSON``'s. None when there are none."""
    if latency_json is None and summary is not None and summary["command"] == "python -m bench" \
            and "latency" in summary:
        return summary["latency"], summary.get("stages"), str(SUMMARY_JSON)
    path = latency_json or LATENCY_JSON
    if not path.is_file():
        return None
    stages = json.loads(STAGES_JSON.read_text()) if STAGES_JSON.is_file() else None
    return json.loads(path.read_text()), stages, str(path)


def main(argv: list[str]) -> int:
    summary = json.loads(SUMMARY_JSON.read_text()) if SUMMARY_JSON.is_file() else None
    latency_json = Path(argv[0]) if argv else None
    figures = figures_to_write(summary, latency_json)
    if figures is None:
        print(f"python -m bench.tables: {latency_json or LATENCY_JSON} not found (run python -m bench first)",
              file=sys.stderr)
        return 2
    results, stages, source = figures
    readme = REPO / "README.md"
    if summary is not None:
        if summary["command"] != "python -m bench":
            print(f"python -m bench.tables: {SUMMARY_JSON} is from `{summary['command']}`, not a run of every "
                  "bench; the README's summary table is left as it is", file=sys.stderr)
        else:
            readme.write_text(replace_block(readme.read_text(), "summary", summary_table(summary)))
    benchmarks = REPO / "docs" / "benchmarks.md"
    body = "\n\n".join([provenance(results), latency_table(results, ("echo", "offboard", "mavsdk"), internal=False),
                         verdict_line(results)])
    benchmarks.write_text(replace_block(benchmarks.read_text(), "latency", body))
    docs = REPO / "docs" / "service.md"
    text = replace_block(docs.read_text(), "latency",
                         "\n\n".join([provenance(results), latency_table(results), verdict_line(results)]))
    if stages is not None:
        text = replace_block(text, "stages", f"{stages['date']}, same machine:\n\n" + stages_table(stages))
    docs.write_text(text)
    print(f"README.md, docs/benchmarks.md and docs/service.md: tables of {results['date']} from {source}")
    return 0

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
