"""Offline replication of the paper's Section V: ``offboard replicate``.

``offboard.simulation.run_replication(cfg)`` integrates the law on the paper's plant with RK4 on the configured grid
and re-evaluates the control on that grid (as the listing's main script does); ``write_outputs`` writes
``trajectory.csv`` (the Octave reference's columns), ``metrics.json`` and the paper's Figures 1-6.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from offboard.config import (
    DEFAULT_CONFIG,
    DT_KEY,
    DURATION_KEY,
    ScenarioConfig,
    load_config,
    load_input_weights,
    random_input_weights,
)
from offboard.configtools import ConfigError
from offboard.control.law import (
    NN1_INPUTS,
    NN2_INPUTS,
    OUT_TAU,
    OUT_U,
)
from offboard.missions import describe, load_mission
from offboard.simulation import ReplicationResult, run_replication
from offboard.trajectory_table import TRAJECTORY_COLUMNS


def metrics(result: ReplicationResult) -> dict[str, Any]:
    """Tracking and effort metrics over the valid rows.

    The error is the paper's e1 = ζ_d − ζ (eq. 6), desired minus actual, as in Figure 2 and a flight's
    ``controller.csv``; the Octave reference's ``metrics.csv`` has the opposite sign (its ``final_e*``).
    """
    n = result.steps_done + 1
    err = result.desired_m[:n] - result.state[:n, 0:3]
    u = result.outputs[:n, OUT_U]
    tau = result.outputs[:n, OUT_TAU:OUT_TAU + 3]
    axes = ("x", "y", "z")
    ok = np.isfinite(u)
    return {
        "rms_error_m": {a: float(np.sqrt(np.mean(err[:, i] ** 2))) for i, a in enumerate(axes)},
        "max_abs_error_m": {a: float(np.max(np.abs(err[:, i]))) for i, a in enumerate(axes)},
        "final_error_m": {a: float(err[-1, i]) for i, a in enumerate(axes)},
        "thrust_n": {"min": float(np.min(u[ok])), "max": float(np.max(u[ok])), "mean": float(np.mean(u[ok]))},
        "max_abs_tau_nm": {f"tau{i + 1}": float(np.max(np.abs(tau[ok, i]))) for i in range(3)},
        "simulated_s": float(result.t_s[n - 1] - result.t_s[0]),
        "steps": int(result.steps_done),
        "failure": result.failure,
        "simulation_wall_s": result.wall_s,
    }


def write_trajectory_csv(result: ReplicationResult, path: Path) -> None:
    """``trajectory.csv`` with exactly ``TRAJECTORY_COLUMNS``, one row per output step, %.17g."""
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(TRAJECTORY_COLUMNS)
        for row in result.table()[: result.steps_done + 1]:
            writer.writerow([f"{v:.17g}" for v in row])


def write_outputs(result: ReplicationResult, cfg: ScenarioConfig, out_dir: Path, figures: bool = True) -> dict:
    """Write ``trajectory.csv``, ``metrics.json`` and (optionally) Figures 1-6 into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_trajectory_csv(result, out_dir / "trajectory.csv")
    m = metrics(result)
    m["mode"] = cfg.mode
    m["config"] = cfg.source
    m["dt_s"] = cfg.dt_s
    (out_dir / "metrics.json").write_text(json.dumps(m, indent=2) + "\n")
    if figures:
        from offboard.plots import paper_figures

        m["figures"] = [str(p) for p in paper_figures(result.table()[: result.steps_done + 1], out_dir)]
    return m


# With --mission and no --duration: the simulation runs to the mission's end and this much longer (its hold).
MISSION_HOLD_S = 5.0

# The options that override a key of the scenario file, for errors that name the option.
_TIMING_FLAGS = {DT_KEY: "--dt", DURATION_KEY: "--duration"}


def _scenario_from_flags(args: argparse.Namespace) -> ScenarioConfig:
    """The scenario of ``--config`` with the options applied; errors in an option name the option."""
    from offboard.errors import UserError

    if args.seed is not None and (args.v1 or args.v2):
        raise UserError("--seed draws V1 and V2; it cannot be combined with --v1/--v2")
    if bool(args.v1) != bool(args.v2):
        raise UserError("--v1 and --v2 go together")
    if args.seed is not None and not 0 <= args.seed < 2**63:
        raise UserError(f"--seed must be an integer in 0 .. 2^63 - 1, got {args.seed}")
    for flag, value in (("--dt", args.dt), ("--duration", args.duration)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise UserError(f"{flag} must be finite and > 0, got {value:g}")
    cfg = load_config(args.config, output="torque")
    if args.mode:
        cfg = cfg.with_mode(args.mode)
    if args.seed is not None:
        cfg = cfg.with_input_weights(*random_input_weights(args.seed, cfg.hidden_units))
    elif args.v1:
        L = cfg.hidden_units
        cfg = cfg.with_input_weights(load_input_weights(Path(args.v1), NN1_INPUTS, L, args.v1, "--v1"),
                                     load_input_weights(Path(args.v2), NN2_INPUTS, L, args.v2, "--v2"))
    duration = args.duration
    if args.mission is not None:
        # the mission's reference, the plant at rest at its start, and (without --duration) time to its end + hold
        reference, source = load_mission(args.mission)
        cfg = cfg.with_reference(reference, source)
        x0 = cfg.initial_state.copy()
        x0[0:3] = reference.start_m
        cfg = dataclasses.replace(cfg, initial_state=x0)
        if duration is None:
            dt = args.dt if args.dt is not None else cfg.dt_s
            duration = math.ceil((reference.tf_s + MISSION_HOLD_S) / dt - 1e-9) * dt
    try:
        return cfg.with_timing(dt_s=args.dt, duration_s=duration)
    except ConfigError as exc:
        flag = _TIMING_FLAGS.get(exc.key)
        if flag is not None and getattr(args, flag[2:]) is not None:
            raise UserError(f"{flag}: {exc.problem}") from None
        # the file's value of the other key, made invalid by the option that was given
        given = "--dt" if args.dt is not None else "--duration"
        raise UserError(f"{given}: {exc.key} (from {exc.source}) {exc.problem}") from None


def _refuse_unstable(cfg: ScenarioConfig, args: argparse.Namespace) -> None:
    """Refuse (``UserError``) a law whose torque loop on this plant is unstable at hover, unless ``--force``."""
    import dataclasses

    from offboard.analysis import check_controller, refusal
    from offboard.errors import UserError

    if args.force or cfg.controller is None:
        return
    report = check_controller(dataclasses.replace(cfg.controller, law=cfg.law), "torque", plant=cfg.plant)
    message = refusal(report, str(args.config))
    if message is not None:
        raise UserError(message)


def _has_yaw(reference: Any) -> bool:
    """Whether ψ_d is anywhere non-zero over the reference (sampled at 2001 times)."""
    t = np.linspace(reference.t0_s, reference.tf_s, 2001 if reference.tf_s > reference.t0_s else 1)
    return bool(np.any(reference.sample_many(t)[:, 12] != 0.0))


def _handle(args: argparse.Namespace) -> int:
    cfg = _scenario_from_flags(args)
    _refuse_unstable(cfg, args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)  # before the run: a file in the way is one line (offboard.cli)
    result = run_replication(cfg)
    m = write_outputs(result, cfg, out, figures=not args.no_figures)
    rms = m["rms_error_m"]
    if args.mission is not None:
        print(f"mission {args.mission}: {describe(cfg.reference)}")
    if _has_yaw(cfg.reference):
        print("note: the reference turns the heading; the paper's plant keeps eq. (5) in the world frame (valid for "
              "psi = 0 only), so its thrust is misdirected by psi: fly it on the emulator (offboard demo --mission)")
    print(f"{cfg.mode} mode, dt = {cfg.dt_s:g} s, {m['simulated_s']:.2f} s simulated in {result.wall_s:.3f} s")
    print(f"RMS tracking error (m): x {rms['x']:.3e}  y {rms['y']:.3e}  z {rms['z']:.3e}")
    print(f"thrust (N): {m['thrust_n']['min']:.4f} .. {m['thrust_n']['max']:.4f}")
    if result.failure:
        print(f"stopped early: {result.failure}")
    figures = "" if args.no_figures else ", fig1-6 and plan_north_east PNG"
    print(f"wrote {out / 'trajectory.csv'}, {out / 'metrics.json'}{figures}")
    return 1 if result.failure else 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replicate", help="offline replication of the paper's Section V (figures, metrics, CSV)")
    p.add_argument("--config", default=str(DEFAULT_CONFIG), help="scenario YAML (default configs/paper.yaml)")
    p.add_argument("--mode", choices=["faithful", "paper"], help="override controller.mode")
    p.add_argument("--v1", help="fixed input weights V1 (12*L values, column-major)")
    p.add_argument("--v2", help="fixed input weights V2 (9*L values, column-major)")
    p.add_argument("--seed", type=int, help="draw V1, V2 uniformly in [-1, 1] from this seed instead")
    p.add_argument("--dt", type=float, help="override simulation.dt_s")
    p.add_argument("--duration", type=float, help="override simulation.duration_s")
    p.add_argument("--mission", type=Path, help="fly the reference of this mission file (configs/missions/*.yaml): "
                                                "the plant starts at rest at its start, and runs to its end + "
                                                f"{MISSION_HOLD_S:g} s unless --duration is given")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--force", action="store_true",
                   help="run even when the law linearized at hover on this plant is unstable (offboard check)")
    p.set_defaults(handler=_handle)
