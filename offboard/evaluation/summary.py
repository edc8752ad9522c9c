"""A campaign's summary: per mission × scenario × controller, the median and 95th percentile of the RMS error and
the failure rate; and its figures (box plots of the RMS per controller per scenario, RMS against mass error)."""

from __future__ import annotations

import csv
import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PANELS_PER_ROW = 4  # box-plot panels (scenarios) per row of a figure
SUMMARY_COLUMNS = ("mission", "scenario", "controller", "runs", "failures", "failure_rate", "rms_median_m",
                   "rms_p95_m", "max_error_median_m", "max_tilt_p95_deg", "saturated_median_s")


@dataclass(frozen=True)
class CellSummary:
    """Statistics of one (mission, scenario, controller) cell over its seeds; RMS and errors over the flights that
    did not fail (NaN when all failed)."""

    mission: str
    scenario: str
    controller: str
    runs: int
    failures: int
    rms_median_m: float
    rms_p95_m: float
    max_error_median_m: float
    max_tilt_p95_deg: float
    saturated_median_s: float

    @property
    def failure_rate(self) -> float:
        return self.failures / self.runs if self.runs else math.nan

    def as_row(self) -> dict[str, str]:
        values = {"mission": self.mission, "scenario": self.scenario, "controller": self.controller,
                  "runs": str(self.runs), "failures": str(self.failures), "failure_rate": f"{self.failure_rate:.3f}"}
        for k in SUMMARY_COLUMNS[6:]:
            values[k] = f"{getattr(self, k):.4g}"
        return values


def _stat(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def summarize(rows: Sequence[Mapping[str, str]]) -> list[CellSummary]:
    """One summary per cell, in the order the cells first appear in the table (run order)."""
    cells: dict[tuple[str, str, str], list[Mapping[str, str]]] = {}
    for row in rows:
        cells.setdefault((row["mission"], row["scenario"], row["controller"]), []).append(row)
    out = []
    for (mission, scenario, controller), members in cells.items():
        good = [r for r in members if r["ok"] == "1"]

        def col(name: str, good: list[Mapping[str, str]] = good) -> list[float]:
            return [float(r[name]) for r in good if not math.isnan(float(r[name]))]

        out.append(CellSummary(mission, scenario, controller, len(members), len(members) - len(good),
                               _stat(col("rms_m"), 50), _stat(col("rms_m"), 95), _stat(col("max_error_m"), 50),
                               _stat(col("max_tilt_deg"), 95), _stat(col("saturated_s"), 50)))
    return out


def write_summary(cells: Sequence[CellSummary], out_dir: Path) -> tuple[Path, Path]:
    """``summary.csv``, ``summary.md`` (every cell, RMS in cm) and ``by_mission.md`` (per mission, scenarios ×
    controllers: median RMS and failures) in ``out_dir``; returns the first two."""
    csv_path, md_path = out_dir / "summary.csv", out_dir / "summary.md"
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS)
        w.writeheader()
        w.writerows(c.as_row() for c in cells)
    md_path.write_text(markdown_table(cells))
    (out_dir / "by_mission.md").write_text(mission_tables(cells))
    return csv_path, md_path


def mission_tables(cells: Sequence[CellSummary]) -> str:
    """One Markdown table per mission: a row per scenario, a column per controller, each cell the median RMS
    (cm) with its 95th percentile and, when any, the failures (``median / p95, k failed``)."""
    out = []
    controllers = list(dict.fromkeys(c.controller for c in cells))
    for mission in dict.fromkeys(c.mission for c in cells):
        mine = {(c.scenario, c.controller): c for c in cells if c.mission == mission}
        scenarios = list(dict.fromkeys(s for s, _ in mine))
        out.append(f"**{Path(mission).stem}** — median / p95 RMS position error (cm), failed runs")
        out.append("")
        out.append("| scenario | " + " | ".join(controllers) + " |")
        out.append("|---|" + "---:|" * len(controllers))
        for scenario in scenarios:
            row = [scenario]
            for ctrl in controllers:
                c = mine.get((scenario, ctrl))
                if c is None:
                    row.append("")
                    continue
                text = f"{_cm(c.rms_median_m)} / {_cm(c.rms_p95_m)}"
                if c.failures:
                    text += f", **{c.failures}/{c.runs} failed**"
                row.append(text)
            out.append("| " + " | ".join(row) + " |")
        out.append("")
    return "\n".join(out)


def markdown_table(cells: Sequence[CellSummary]) -> str:
    """The summary as a Markdown table: RMS median and p95 (cm), max error median (cm), failures."""
    lines = ["| mission | scenario | controller | RMS median (cm) | RMS p95 (cm) | max error median (cm) | "
             "max tilt p95 (°) | failed |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for c in cells:
        lines.append(f"| {Path(c.mission).stem} | {c.scenario} | {c.controller} | {_cm(c.rms_median_m)} | "
                     f"{_cm(c.rms_p95_m)} | {_cm(c.max_error_median_m)} | {_fmt(c.max_tilt_p95_deg, 1)} | "
                     f"{c.failures}/{c.runs} |")
    return "\n".join(lines) + "\n"


def _cm(v: float) -> str:
    return "—" if math.isnan(v) else f"{100.0 * v:.2f}"


def _fmt(v: float, digits: int) -> str:
    return "—" if math.isnan(v) else f"{v:.{digits}f}"


def write_figures(rows: Sequence[Mapping[str, str]], out_dir: Path) -> list[Path]:
    """Box plots of the RMS error per controller, one panel per scenario and one figure per mission; and the
    median RMS against the mass error per controller when the campaign varies the mass. Returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    for mission in dict.fromkeys(r["mission"] for r in rows):
        mine = [r for r in rows if r["mission"] == mission]
        labels = list(dict.fromkeys(r["scenario"] for r in mine))
        # a grid of panels of one size, at most PANELS_PER_ROW wide: readable at any number of scenarios
        columns = min(len(labels), PANELS_PER_ROW)
        grid_rows = math.ceil(len(labels) / columns)
        panel_w = max(2.4, 0.45 * len(controllers) + 0.8)
        fig, grid = plt.subplots(grid_rows, columns, figsize=(panel_w * columns + 0.6, 3.1 * grid_rows + 0.5),
                                 sharey=True, squeeze=False)
        axes = grid.reshape(1, -1)
        for ax in axes[0][len(labels):]:
            ax.set_visible(False)
        for ax, scenario in zip(axes[0], labels, strict=False):
            data = [[100.0 * float(r["rms_m"]) for r in mine if r["scenario"] == scenario and r["controller"] == c
                     and r["ok"] == "1"] for c in controllers]
            ax.boxplot([d if d else [math.nan] for d in data], tick_labels=controllers)
            ax.set_title(textwrap.fill(scenario, width=max(16, int(panel_w * 9))), fontsize=8)
            ax.tick_params(axis="x", labelrotation=45, labelsize=7)
            ax.set_yscale("log")
            for i, c in enumerate(controllers):
                failed = sum(1 for r in mine if r["scenario"] == scenario and r["controller"] == c and r["ok"] != "1")
                if failed:
                    ax.annotate(f"{failed} failed", (i + 1, 1.0), xycoords=("data", "axes fraction"),
                                ha="center", va="top", fontsize=6, color="C3")
        for row in grid:
            row[0].set_ylabel("position RMS (cm)")
        fig.suptitle(f"{Path(mission).stem}: RMS position error per controller")
        fig.tight_layout()
        path = out_dir / f"rms_{Path(mission).stem}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    masses = sorted({float(r["mass_error"]) for r in rows})
    if len(masses) > 1:
        fig, ax = plt.subplots(figsize=(5.5, 3.6))
        for c in controllers:
            med = []
            for m in masses:
                v = [float(r["rms_m"]) for r in rows if r["controller"] == c and float(r["mass_error"]) == m
                     and r["ok"] == "1"]
                med.append(100.0 * float(np.median(v)) if v else math.nan)
            ax.plot([100.0 * m for m in masses], med, marker="o", label=c)
        ax.set_xlabel("mass error (%)")
        ax.set_ylabel("median position RMS (cm)")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        path = out_dir / "rms_vs_mass_error.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
