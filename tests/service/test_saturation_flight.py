"""Tilt saturation in flight: a reference that jumps 30 m sideways, flown through ``offboard run``.

PX4's rule: the vertical force is kept and only the horizontal part is shortened, so the altitude holds while
the vehicle accelerates at the tilt limit; the law stops integrating along the saturated axes meanwhile.
"""

from __future__ import annotations

import asyncio
import csv
from pathlib import Path

import pytest

from tests.service.emulated_run import fly

pytestmark = pytest.mark.sitl

DATA = Path(__file__).resolve().parent / "data"
START_ALTITUDE_M = 5.0


def test_a_30_m_sideways_jump_saturates_for_seconds_and_the_altitude_holds(tmp_path: Path) -> None:
    f = asyncio.run(fly(tmp_path, "--takeover", config=DATA / "jump_service.yaml",
                        airborne_altitude_m=START_ALTITUDE_M))
    assert f.rc == 0, f.out
    rows = list(csv.DictReader((tmp_path / "logs" / "controller.csv").open()))
    flying = [r for r in rows if r["phase"] in ("trajectory", "hold")]
    saturated = [r for r in flying if r["saturated"] in ("1", "True")]
    # the mean sample period (100 Hz state samples on 4 ms vehicle steps come 8 or 12 ms apart)
    period_s = (float(flying[-1]["t_s"]) - float(flying[0]["t_s"])) / (len(flying) - 1)
    assert len(saturated) * period_s > 2.0, f"saturated for {len(saturated) * period_s:.2f} s only"
    # the altitude stays within 0.3 m of the reference's (constant) altitude throughout
    worst = max(abs(up - START_ALTITUDE_M) for up in f.up_m)
    print(f"saturated {len(saturated) * period_s:.2f} s, worst altitude error {worst:.3f} m")
    assert worst < 0.3, f"altitude {worst:.3f} m off the reference"
    # and the vehicle got there (the saturation slowed it, it did not stop it)
    assert abs(f.north_m[-1] - f.north_m[0] - 30.0) < 1.0, f.north_m[-1] - f.north_m[0]
