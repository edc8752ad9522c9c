"""A flight function for testing the campaign machinery alone: its result is a function of the run's inputs only
(so any table it fills can be compared with another), and seed 2 of controller se3 raises (a run that fails)."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from typing import Any

from offboard.evaluation.campaign import CampaignSpec, Run
from offboard.evaluation.execute import METRICS


def fly(spec: CampaignSpec, run: Run) -> Mapping[str, Any]:
    if run.controller == "se3" and run.seed == 2:
        raise RuntimeError("stand-in failure\nsecond line")
    h = hashlib.sha1(f"{run.mission}{run.scenario}{run.controller}{run.seed}".encode()).digest()
    value = int.from_bytes(h[:4], "little") / 2**32
    return {"ok": value < 0.9, "failure": "" if value < 0.9 else "error beyond bound",
            **{k: value * (i + 1) for i, k in enumerate(METRICS)}}
