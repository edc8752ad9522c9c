"""Offline flights per second per core: a 60 s flight of each controller on the emulator's vehicle, in process.

The flight: Section V's displacement (20, 5, 10) m as a 55 s minimum-jerk move from 5 m up, then a 5 s hold, on
``configs/vehicles/default.yaml`` (rigid body at 250 Hz with 1 kHz physics, noise, wind, estimator delay), the
controller at 100 Hz with attitude output; one process (one core). CPU time (``time.process_time``: the figure
per core, whatever else the machine runs), median of a few flights after a warm-up.
Targets: >= 1 flight per second per core with the rigid body, >= 5 with the paper's plant. The paper's plant is
timed two ways: through the same offline flight (the emulator's vehicle with ``configs/vehicles/paper.yaml``, the law at
100 Hz, torque output; its engaged phase is ``offboard.evaluation.compiled_flight``'s compiled loop, the same
flight as the Python loop), and as the replication's compiled closed loop (``offboard.simulation``: the law and the
plant in one compiled RK4 loop at the paper's 0.01 s, the law only).
"""

from __future__ import annotations

import os
import time

import numpy as np

from bench._common import figure
from offboard.baselines import make_controller
from offboard.config import load_config
from offboard.configtools import REPO_ROOT
from offboard.control.names import TRACKING_CONTROLLERS
from offboard.evaluation.flight import fly
from offboard.references import MinimumJerk

TARGET_FLIGHTS_PER_S = 1.0
TARGET_PAPER_FLIGHTS_PER_S = 5.0
FLIGHT_S = 60.0
HOLD_S = 5.0


def bench_flight(name: str, repeats: int = 3) -> dict[str, float]:
    """CPU time of a 60 s flight of controller ``name`` (median of ``repeats``), and its RMS error."""
    cfg = load_config(REPO_ROOT / "configs" / "airframe.yaml")
    ref = MinimumJerk(np.array([0.0, 0.0, 5.0]), np.array([20.0, 5.0, 15.0]), 0.0, FLIGHT_S - HOLD_S)
    fly(make_controller(name, cfg, ref), ref, hold_s=0.5)  # warm-up: compile or load every kernel
    walls = []
    rms = float("nan")
    for _ in range(repeats):
        ctrl = make_controller(name, cfg, ref)
        t0 = time.process_time()
        result = fly(ctrl, ref, hold_s=HOLD_S)
        walls.append(time.process_time() - t0)
        rms = result.rms_norm_m
    wall = float(np.median(walls))
    return {"wall_s": wall, "flights_per_s": 1.0 / wall, "rms_m": rms}


def bench_paper_plant(repeats: int = 3) -> dict[str, float]:
    """CPU time of a 60 s flight of the law on the paper's plant: through the offline flight, and as the
    replication's compiled closed loop (median of ``repeats`` each)."""
    from offboard.simulation import run_replication

    cfg = load_config(REPO_ROOT / "configs" / "paper.yaml")
    ref = MinimumJerk(np.array([0.0, 0.0, 5.0]), np.array([20.0, 5.0, 15.0]), 0.0, FLIGHT_S - HOLD_S)
    sim = REPO_ROOT / "configs" / "vehicles" / "paper.yaml"
    fly(make_controller("nab", cfg, ref), ref, hold_s=0.5, sim_config=sim, output="torque")
    flight, compiled = [], []
    for _ in range(repeats):
        t0 = time.process_time()
        fly(make_controller("nab", cfg, ref), ref, hold_s=HOLD_S, sim_config=sim, output="torque")
        flight.append(time.process_time() - t0)
    run_replication(cfg)  # warm-up
    for _ in range(repeats):
        t0 = time.process_time()
        run_replication(cfg)
        compiled.append(time.process_time() - t0)
    return {"flight_s": float(np.median(flight)), "compiled_s": float(np.median(compiled))}


def main() -> list[dict[str, object]]:
    cpu = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set(range(os.cpu_count() or 1))
    print(f"   60 s flight on configs/vehicles/default.yaml, 100 Hz attitude output, one process "
          f"({len(cpu)} cores here)")
    rows = []
    for name in TRACKING_CONTROLLERS:
        r = bench_flight(name)
        met = r["flights_per_s"] >= TARGET_FLIGHTS_PER_S
        ok = "ok" if met else "BELOW TARGET"
        print(f"   {name:13s} {r['wall_s']:6.2f} s per flight = {r['flights_per_s']:5.2f} flights/s/core "
              f"(target >= {TARGET_FLIGHTS_PER_S:g}: {ok}); RMS {r['rms_m']:.3f} m")
        rows.append(figure(f"60 s offline flight, rigid body, {name}", f"{r['flights_per_s']:.2f} flights/s/core",
                           f">= {TARGET_FLIGHTS_PER_S:g}", met))
    p = bench_paper_plant()
    for label, key in (("offline flight, configs/vehicles/paper.yaml, torque", "flight_s"),
                       ("replication's compiled loop (the law only)", "compiled_s")):
        rate = 1.0 / p[key]
        met = rate >= TARGET_PAPER_FLIGHTS_PER_S
        ok = "ok" if met else "BELOW TARGET"
        print(f"   paper plant, {label}: {p[key]:5.2f} s CPU per 60 s flight = {rate:5.2f} flights/s/core "
              f"(target >= {TARGET_PAPER_FLIGHTS_PER_S:g}: {ok})")
        rows.append(figure(f"60 s flight on the paper plant, {label}", f"{rate:.2f} flights/s/core",
                           f">= {TARGET_PAPER_FLIGHTS_PER_S:g}", met))
    return rows


if __name__ == "__main__":
    main()
