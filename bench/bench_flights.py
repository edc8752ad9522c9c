"""Offline flights per second per core: a 60 s flight of each controller on the emulator's vehicle, in process.

The flight: Section V's displacement (20, 5, 10) m as a 55 s minimum-jerk move from 5 m up, then a 5 s hold, on
``configs/sim/default.yaml`` (rigid body at 250 Hz with 1 kHz physics, noise, wind, estimator delay), the
controller at 100 Hz with attitude output; one process (one core). Median of a few flights after a warm-up.
Target (issue's campaign speed): >= 1 flight per second per core with the rigid body.
"""

from __future__ import annotations

import os
import time

import numpy as np

from offboard.baselines import CONTROLLER_NAMES, make_controller
from offboard.config import load_config
from offboard.evaluation.flight import fly
from offboard.references import MinimumJerk
from offboard.service.runner import REPO_ROOT

TARGET_FLIGHTS_PER_S = 1.0
FLIGHT_S = 60.0
HOLD_S = 5.0


def bench_flight(name: str, repeats: int = 3) -> dict[str, float]:
    """Wall time of a 60 s flight of controller ``name`` (median of ``repeats``), and its RMS error."""
    cfg = load_config(REPO_ROOT / "configs" / "airframe.yaml")
    ref = MinimumJerk(np.array([0.0, 0.0, 5.0]), np.array([20.0, 5.0, 15.0]), 0.0, FLIGHT_S - HOLD_S)
    fly(make_controller(name, cfg, ref), ref, hold_s=0.5)  # warm-up: compile or load every kernel
    walls = []
    rms = float("nan")
    for _ in range(repeats):
        ctrl = make_controller(name, cfg, ref)
        t0 = time.perf_counter()
        result = fly(ctrl, ref, hold_s=HOLD_S)
        walls.append(time.perf_counter() - t0)
        rms = result.rms_norm_m
    wall = float(np.median(walls))
    return {"wall_s": wall, "flights_per_s": 1.0 / wall, "rms_m": rms}


def main() -> None:
    cpu = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set(range(os.cpu_count() or 1))
    print(f"   60 s flight on configs/sim/default.yaml, 100 Hz attitude output, one process ({len(cpu)} cores here)")
    for name in CONTROLLER_NAMES:
        r = bench_flight(name)
        ok = "ok" if r["flights_per_s"] >= TARGET_FLIGHTS_PER_S else "BELOW TARGET"
        print(f"   {name:13s} {r['wall_s']:6.2f} s per flight = {r['flights_per_s']:5.2f} flights/s/core "
              f"(target >= {TARGET_FLIGHTS_PER_S:g}: {ok}); RMS {r['rms_m']:.3f} m")


if __name__ == "__main__":
    main()
