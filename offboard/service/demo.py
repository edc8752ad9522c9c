"""``offboard demo``: the emulator and the service over loopback UDP, the paper's flight end to end.

arm → OFFBOARD → the paper's minimum-jerk trajectory (from where the vehicle stands) → hold → land, in lockstep
by default (seconds of wall time). Writes into ``--out``: ``metrics.json`` (RMS tracking error per axis under
``rms_*`` keys, loop timing, link counters), ``logs/`` (the service's ``controller.csv``, ``trajectory.csv`` and
``flight.tlog``, the emulator's ``emulator.tlog``) and the paper's Figures 1-6 from the flight.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from offboard.evaluation.sitl import (
    DEMO_CONTROLLER_CONFIGS,
    DEMO_GAINS,
    DEMO_SIM_CLOCK,
    DEMO_VEHICLES,
    LOCKSTEP_SAFETY,
    STATE_RATE_HZ,
    TrueTrack,
)
from offboard.service.autopilot import PX4
from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
from offboard.service.runner import build_service
from offboard.service.summary import summary_lines


async def _fly(out: Path, output: str, lockstep: bool, say, sim_overrides: dict[str, Any] | None = None,
               service_overrides: dict[str, Any] | None = None, mission: Path | None = None,
               vehicle: Path | None = None, controller_config: Path | None = None) -> dict[str, Any]:
    from offboard.vehicles import service_vehicle
    from sim_bridge import Emulator, load_sim_config

    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    overrides: dict[str, Any] = {"clock": dict(DEMO_SIM_CLOCK[output])} if DEMO_SIM_CLOCK[output] else {}
    for key, value in (sim_overrides or {}).items():
        both = isinstance(value, dict) and isinstance(overrides.get(key), dict)
        overrides[key] = {**overrides[key], **value} if both else value
    sim_path = vehicle if vehicle is not None else DEMO_VEHICLES[output]
    sim_cfg = load_sim_config(sim_path, overrides=overrides)
    # Every state sample answered: in lockstep the vehicle waits at each one for its answer.
    changes: dict[str, Any] = dict(arm=True, output=output, end_action="land", max_rate_hz=STATE_RATE_HZ)
    if DEMO_CONTROLLER_CONFIGS[output] is not None:
        changes["controller_config"] = DEMO_CONTROLLER_CONFIGS[output]
    if DEMO_GAINS[output] is not None:
        changes["gains"] = DEMO_GAINS[output]
    if controller_config is not None:  # the user's law, with its own gains (not those tuned for the demo's vehicle)
        changes.update(controller_config=controller_config, gains=None)
    if lockstep:
        changes.update(LOCKSTEP_SAFETY)
    changes["vehicle"] = service_vehicle(sim_cfg)  # as offboard run --vehicle: the file's, until the vehicle says
    changes.update(service_overrides or {})
    cfg = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(**changes)
    service = build_service(cfg, logs, say, mission=mission)
    clock = "lockstep" if lockstep else "realtime"
    track = TrueTrack()  # the emulator's true position against the reference the service flies, every step
    track.service = service
    async with Emulator(sim_cfg, link_url="udpin://127.0.0.1:0", clock=clock,
                        tlog_path=logs / "emulator.tlog") as emu:
        emu.on_step(track)
        _, port = emu.local_address
        say(f"emulator: {sim_path.name} ({clock}) on udp 127.0.0.1:{port}; service output: {output}")
        await service.open(f"udpout://127.0.0.1:{port}")
        wall0 = time.perf_counter()
        sim0 = emu.time_s
        try:
            result = await service.fly()
        finally:
            await service.close()
        flight_wall = time.perf_counter() - wall0
        report: dict[str, Any] = dict(result.metrics)
        report.update(ok=result.ok, message=result.message, sim_time_s=emu.time_s - sim0,
                      flight_wall_s=flight_wall, clock=clock, emulator=emu.counters(),
                      final_mode=PX4.mode_name(emu.vehicle.mode.custom_mode), armed_at_end=bool(emu.vehicle.armed),
                      vehicle_offboard_losses=int(emu.vehicle.offboard_loss_events),
                      crashed=emu.vehicle.crashed or None, true=true_metrics(track))
    return report


def true_metrics(track: TrueTrack) -> dict[str, Any]:
    """What the vehicle truly did (the emulator's true state against the reference the service flew): the error
    per window of the flight (``flight``: lift-off to touchdown; ``takeoff``, ``mission`` (trajectory and hold),
    ``landing``) and the largest tilts of the attitude setpoint and of the body while on the ground."""
    out: dict[str, Any] = {name: w.summary() for name, w in (("flight", track.flight), ("takeoff", track.takeoff),
                                                             ("mission", track.mission),
                                                             ("landing", track.landing))}
    out["ground_setpoint_tilt_max_deg"] = math.degrees(track.ground_setpoint_tilt_rad)
    out["ground_tilt_max_deg"] = math.degrees(track.ground_tilt_rad)
    out["touchdown_setpoint_tilt_max_deg"] = math.degrees(track.touchdown_setpoint_tilt_rad)
    out["touchdown_tilt_max_deg"] = math.degrees(track.touchdown_tilt_rad)
    return out


def fly_demo(out: Path, *, output: str = "attitude", lockstep: bool = True, figures: bool = True,
             quiet: bool = False, sim_overrides: dict[str, Any] | None = None,
             service_overrides: dict[str, Any] | None = None,
             say: Callable[[str], None] | None = None, mission: Path | None = None, vehicle: Path | None = None,
             controller_config: Path | None = None) -> dict[str, Any]:
    """Fly the demo into ``out``; returns the metrics written to ``out/metrics.json``.

    ``vehicle``: the emulator's vehicle file (default ``configs/vehicles/default.yaml``, or the paper's plant for
    torque output); ``controller_config``: the law's file (e.g. what ``offboard tune`` wrote for that vehicle),
    flown with its own gains instead of the demo's tuned ones.

    ``say`` receives the service's progress lines (default: printed, or dropped when ``quiet``). With a
    ``mission`` file the vehicle flies its reference as written (``trajectory_start: config``: a join from the
    ground to the mission's start, then the mission) instead of the paper's segment.
    """
    out.mkdir(parents=True, exist_ok=True)
    if say is None:
        say = (lambda _m: None) if quiet else (lambda m: print(f"  {m}", flush=True))
    if mission is not None:
        service_overrides = {"trajectory_start": "config", **(service_overrides or {})}
    report = asyncio.run(_fly(out, output, lockstep, say, sim_overrides, service_overrides, mission, vehicle,
                              controller_config))
    if figures:
        try:
            from offboard.plots import TrajectoryTableError, paper_figures, read_sent, read_table
        except ImportError:
            report["figures"] = []
        else:
            try:
                table = read_table(out / "logs" / "trajectory.csv")
            except TrajectoryTableError:  # no samples: the flight failed before its trajectory
                report["figures"] = []
            else:
                sent = read_sent(out / "logs" / "controller.csv") if output == "attitude" else None
                report["figures"] = [str(p) for p in paper_figures(table, out, " (flight over MAVLink)",
                                                                   output=output, sent=sent)]
    (out / "metrics.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    return report


def run_demo(out: Path, *, output: str = "attitude", lockstep: bool = True, figures: bool = True,
             mission: Path | None = None, controller: str = "nab", takeoff: str = "law", landing: str = "law",
             vehicle: Path | None = None, controller_config: Path | None = None) -> int:
    """The CLI's ``offboard demo`` (``controller``: ``offboard.service.config.CONTROLLERS``); prints where
    everything is. Exit status 0 when the flight completed."""
    kind = "position targets" if controller == "px4-position" else f"{output} setpoints"
    print(f"offboard demo: emulator + service over loopback UDP ({'lockstep' if lockstep else 'real time'}), "
          f"controller {controller}, {kind}" + (f", mission {mission}" if mission is not None else "")
          + f", take-off by {takeoff}, landing by {landing}; writing {out}")
    if vehicle is not None:
        print(f"offboard demo: vehicle {vehicle}" + (f", law {controller_config}" if controller_config else ""))
    elif controller_config is not None:
        print(f"offboard demo: law {controller_config}")
    report = fly_demo(out, output=output, lockstep=lockstep, figures=figures, mission=mission, vehicle=vehicle,
                      controller_config=controller_config,
                      service_overrides={"controller": controller, "takeoff": takeoff, "landing": landing})
    print(f"offboard demo: {report['message']}: {report['sim_time_s']:.1f} s flown in {report['flight_wall_s']:.1f} s"
          f" wall")
    for line in summary_lines(report):
        print(f"  {line}")
    print(f"  metrics: {out / 'metrics.json'}")
    print(f"  logs:    {out / 'logs'} (controller.csv, trajectory.csv, flight.tlog, emulator.tlog)")
    for p in report.get("figures", []):
        print(f"  figure:  {p}")
    return 0 if report["ok"] else 1
