"""``offboard campaign`` through the console script, and the table it wrote."""

from __future__ import annotations

import csv
from pathlib import Path

from tests.cli.conftest import FLIGHT_TIMEOUT_S, offboard


def rows(out: Path) -> list[dict[str, str]]:
    """The rows of ``out/runs.csv``."""
    with (out / "runs.csv").open() as f:
        return list(csv.DictReader(f))


def fly_campaign(campaign: Path, out: Path, *args: str) -> list[dict[str, str]]:
    """Run ``offboard campaign CAMPAIGN --out OUT --jobs 1 --quiet --no-figures ARGS``; its table's rows."""
    done = offboard("campaign", campaign, "--out", out, "--jobs", "1", "--quiet", "--no-figures", *args,
                    timeout_s=FLIGHT_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    return rows(out)
