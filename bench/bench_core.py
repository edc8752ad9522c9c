"""Controller-core benchmarks: one controller step, and the 60 s faithful replication.

Medians of repeated runs, after a warm-up that compiles (or loads from Numba's cache) every kernel.
Targets on the project's 2-core machine: step <= 20 us median; replication simulation <= 0.25 s.
"""

from __future__ import annotations

import time

import numpy as np

from bench._common import figure
from offboard.config import load_config
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.control.types import VehicleState
from offboard.simulation import run_replication

STEP_TARGET_US = 20.0
REPLICATION_TARGET_S = 0.25


def bench_controller_step(n: int = 20000) -> dict[str, float]:
    """``update(t, VehicleState)``: both networks, inverse kinematics, both loops, one weight update."""
    cfg = load_config()
    ctrl = NeuroAdaptiveBackstepping.from_config(cfg)
    rng = np.random.default_rng(0)
    states = [VehicleState.from_array(0.01 * rng.normal(size=12)) for _ in range(256)]
    ctrl.update(0.0, states[0])
    times = np.empty(n)
    for k in range(n):
        s = states[k & 255]
        t0 = time.perf_counter()
        ctrl.update((k + 1) * 0.004, s)
        times[k] = time.perf_counter() - t0
    us = times * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "n": n}


def bench_replication(repeats: int = 7) -> dict[str, float]:
    """The 60 s Section V run in faithful mode (RK4 integration + control recomputed on the grid)."""
    cfg = load_config().with_mode("faithful")
    run_replication(cfg)
    walls = [run_replication(cfg).wall_s for _ in range(repeats)]
    return {"median_s": float(np.median(walls)), "min_s": float(np.min(walls)), "repeats": repeats}


def main() -> list[dict[str, object]]:
    step = bench_controller_step()
    print(f"controller step            median {step['median_us']:7.2f} us   p99 {step['p99_us']:7.2f} us   "
          f"(target <= {STEP_TARGET_US:g} us median)  {'OK' if step['median_us'] <= STEP_TARGET_US else 'MISS'}")
    rep = bench_replication()
    verdict = "OK" if rep["median_s"] <= REPLICATION_TARGET_S else "MISS"
    print(f"60 s faithful replication  median {rep['median_s']:7.3f} s    min {rep['min_s']:7.3f} s    "
          f"(target <= {REPLICATION_TARGET_S:g} s)        {verdict}")
    return [figure("controller step (`update`), median (p99)", f"{step['median_us']:.1f} µs ({step['p99_us']:.0f} µs)",
                   f"≤ {STEP_TARGET_US:g} µs", step["median_us"] <= STEP_TARGET_US),
            figure(f"60 s faithful replication (simulation), median of {rep['repeats']} (min)",
                   f"{rep['median_s']:.2f} s ({rep['min_s']:.2f} s)", f"≤ {REPLICATION_TARGET_S:g} s (Octave ~20 s)",
                   rep["median_s"] <= REPLICATION_TARGET_S)]


if __name__ == "__main__":
    main()
