"""``offboard faults``: loopback SITL flights of the service against the emulator under link faults.

Each :class:`Scenario` flies the rigid-body emulator (PX4-like inner loops, attitude setpoints) along a
minimum-jerk climb-and-move, with one fault: packet loss, delay with jitter, duplication, reordering, a 2 s
outage, the emulator's link restarted mid-flight, or the service restarted mid-flight. The faults are switched
on when the trajectory starts (the handshake runs on a clean link) and stay on to the end of the flight.

The emulator runs in lockstep on its own clock (``sim_bridge.emulator``): a lost setpoint leaves the last one in
force while virtual time goes on, and delays are virtual, so each flight is reproducible and as hard as the
fault makes it. Scenarios marked ``expect_pass=False`` are beyond what the law tolerates: they show that the
simulation fails a flight when it should (their row says FAIL, as expected).

Measured against the emulator's *true* state at every physics step:

* maximum (and RMS) position error: ``|p_true - p_ref(t)|`` while the service flies a reference (to the end of
  its hold at the end point) and the vehicle is in OFFBOARD: the setpoints in force are the service's, the last
  one received included (until COM_OF_LOSS_T). After a loss the resumed reference starts where the vehicle is;
* time in failsafe: how long, within the mission, the vehicle flew itself (its offboard-loss failsafe, Hold);
  what it does meanwhile is measured by the altitude margin;
* lowest altitude margin: ``min(up_true - up_path)``, where the path altitude is the reference's while the
  service flies the vehicle and, while the vehicle flies itself (its offboard-loss failsafe, Hold), the
  altitude at which it left the path. Negative: below the path.

The suite (``tests/reliability/test_link_faults.py``) runs each scenario with ``quick=True`` (a shorter
trajectory); ``offboard faults`` runs them in full and prints the table.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

# Counters, on either side, of input that was refused (each is one message, frame or garbage run).
SERVICE_REJECTIONS = ("rx_bad_crc", "rx_bad_frames", "rx_unknown_id", "rx_bad_signature")
EMULATOR_REJECTIONS = ("link.rx_bad_crc", "link.rx_bad_frames", "link.rx_unknown_id", "link.rx_bad_signature",
                       "rx_bad_setpoint", "rx_other_target", "rx_error")


@dataclass(frozen=True)
class Scenario:
    """One fault flight and its stated bounds."""

    name: str
    description: str
    uplink: dict[str, Any] = field(default_factory=dict)    # sim_bridge DirectionFaults fields (to the vehicle)
    downlink: dict[str, Any] = field(default_factory=dict)  # ... from the vehicle
    clock: str = "lockstep"
    event: str | None = None          # None | "outage" | "emulator_restart" | "service_restart"
    event_at_fraction: float = 0.5    # when, as a fraction of the trajectory's duration after its start: mid-flight,
                                      # the vehicle well clear of the ground (half the climb done)
    max_error_m: float = 1.0          # bound on the maximum position error
    max_rms_m: float = 0.05           # bound on the RMS position error
    max_drop_m: float = 0.5           # bound on how far below its path the vehicle may go
    slow: bool = False                # the suite runs a shortened version
    must_complete: bool = True        # False: only safety is required (no crash, no drop, Hold on its own)
    expect_pass: bool = True          # False: beyond the law's margin, the flight is expected to fail its bounds
    seed: int = 0                     # the fault injectors' seed (faults.seed)
    controller: str = "nab"           # what flies (offboard.service.config.CONTROLLERS)

    @property
    def rejects_expected(self) -> bool:
        return False


# Bounds for the default (non-ideal) vehicle, a few times what the flights measure (2026-12-25 05:16 UTC,
# docs/reliability.md; the test suite's quick flights in brackets): the maximum error 4-7 cm (2-4) with a
# continuous fault within the margin, 4-16 cm (4-11) through an event; at most 0.20 m (0.24) below the path with a
# continuous fault, 0.09 m (0.07) through an event. Every flight within the margin: RMS at most 5 cm.
MAX_ERROR_M = 0.25
EVENT_MAX_ERROR_M = 0.5
# (loss probability each way, bound on the maximum position error in m); (delay each way in s, bound in m)
LOSS_BOUNDS_M = ((0.05, MAX_ERROR_M), (0.20, MAX_ERROR_M), (0.50, MAX_ERROR_M))
DELAY_BOUNDS_M = ((0.020, MAX_ERROR_M), (0.100, MAX_ERROR_M))
# The demo's tuned gains (configs/baselines/gains.yaml, tuned with the state 60 ms late) track to 5 cm RMS up to
# about 20 ms each way (measured 2026-12-25 on the quick flight, delay + U(0, delay/2) jitter each way: RMS 2.2 /
# 12.3 / 22.6 / 40 cm at 20 / 30 / 40 / 60 ms; 80 ms fails); configs/airframe.yaml's softer gains fly 100 ms at
# 10.6 cm RMS.
TUNED_DELAY_MARGIN_S = 0.025
MAX_DROP_M = 0.8
EVENT_MAX_DROP_M = 0.4


def _both(**faults: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    return dict(faults), dict(faults)


def scenarios() -> list[Scenario]:
    """Every link-fault scenario (and a clean reference flight)."""
    out = [Scenario("clean", "no fault (reference)", max_error_m=MAX_ERROR_M, max_drop_m=MAX_DROP_M)]
    for p, err in LOSS_BOUNDS_M:
        up, down = _both(drop_probability=p)
        out.append(Scenario(f"loss {p:.0%} each way", f"{p:.0%} of datagrams dropped in each direction", up, down,
                            max_error_m=err, max_drop_m=MAX_DROP_M))
    for d, err in DELAY_BOUNDS_M:
        up, down = _both(delay_s=d, jitter_s=d / 2)
        within = d <= TUNED_DELAY_MARGIN_S
        margin = "" if within else (f": beyond the tuned gains' delay margin (about {TUNED_DELAY_MARGIN_S * 1e3:.0f}"
                                    " ms each way)")
        out.append(Scenario(f"delay {d * 1e3:.0f} ms + jitter", f"{d * 1e3:.0f} ms + U(0, {d * 5e2:.0f}) ms each way"
                            + margin, up, down, max_error_m=err, max_drop_m=MAX_DROP_M, expect_pass=within))
    # Beyond the margin: the same bounds as the 100 ms delay and the 50 % loss, which these flights must break.
    up, down = _both(delay_s=0.3, jitter_s=0.15)
    out.append(Scenario("delay 300 ms + jitter", "300 ms + U(0, 150) ms each way: beyond the law's delay margin",
                        up, down, max_error_m=DELAY_BOUNDS_M[-1][1], max_drop_m=MAX_DROP_M, expect_pass=False))
    up, down = _both(drop_probability=0.95)
    out.append(Scenario("loss 95% each way", "95 % of datagrams dropped in each direction: beyond the margin (the "
                        "vehicle's offboard-loss failsafe takes it)", up, down, max_error_m=LOSS_BOUNDS_M[-1][1],
                        max_drop_m=MAX_DROP_M, expect_pass=False))
    up, down = _both(duplicate_probability=0.3)
    out.append(Scenario("duplication 30 %", "30 % of datagrams sent twice, each way", up, down,
                        max_error_m=MAX_ERROR_M, max_drop_m=MAX_DROP_M))
    up, down = _both(reorder_probability=0.2, reorder_delay_s=0.03)
    out.append(Scenario("reordering 20 %", "20 % of datagrams held 30 ms so later ones overtake them, each way",
                        up, down, max_error_m=MAX_ERROR_M, max_drop_m=MAX_DROP_M))
    # Through an event the vehicle flies itself for a while (PX4's Hold without manual control) and sinks a little
    # while it brakes.
    out.append(Scenario("outage 2 s", "nothing passes either way for 2 s (simulated)", event="outage",
                        max_error_m=EVENT_MAX_ERROR_M, max_drop_m=EVENT_MAX_DROP_M))
    out.append(Scenario("emulator restart", "the emulator's link and clock stop while the airframe flies on alone "
                        "for 3 s (its failsafe), then restart on the same port", event="emulator_restart",
                        max_error_m=EVENT_MAX_ERROR_M, max_drop_m=EVENT_MAX_DROP_M))
    out.append(Scenario("service restart", "the service dies without a goodbye; a new instance finds the vehicle "
                        "and resumes from Hold", event="service_restart", max_error_m=EVENT_MAX_ERROR_M,
                        max_drop_m=EVENT_MAX_DROP_M))
    return out


@dataclass
class Outcome:
    """What one scenario flight measured."""

    scenario: Scenario
    ok: bool = False
    message: str = ""
    crashed: bool = False
    max_error_m: float = math.nan
    rms_error_m: float = math.nan
    min_altitude_margin_m: float = math.nan
    failsafe_s: float = 0.0           # mission time the vehicle flew itself (its offboard-loss failsafe), s
    rejected_service: int = 0
    rejected_emulator: int = 0
    fault_counters: dict[str, int] = field(default_factory=dict)
    logs_complete: bool = False
    log_problems: list[str] = field(default_factory=list)
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    fault_t_s: float = math.nan       # simulated time the fault (or the event) began
    results: list[Any] = field(default_factory=list)  # FlightResult of each service instance

    @property
    def passed(self) -> bool:
        """The flight met the scenario's bounds (completed, tracked within the maximum and RMS bounds, no drop,
        logs complete, no crash)."""
        s = self.scenario
        tracked = (self.max_error_m <= s.max_error_m and self.rms_error_m <= s.max_rms_m) if s.must_complete else True
        return ((self.ok or not s.must_complete) and not self.crashed and self.logs_complete and tracked
                and self.min_altitude_margin_m >= -s.max_drop_m)

    @property
    def as_expected(self) -> bool:
        """Passed when it should, failed when it should (and never crashed the service)."""
        return self.passed == self.scenario.expect_pass and not self.crashed


# ---------------------------------------------------------------------------------------------- the flight
# The pieces every link flight shares (the true-state track, the emulator on loopback, the service) are
# offboard.evaluation.sitl's.


def _sim_config(sc: Scenario, quick: bool) -> Any:
    from offboard.evaluation.sitl import DEMO_VEHICLES
    from sim_bridge import load_sim_config

    # The demo's vehicle (rigid body, PX4's default inner-loop gains). A lost sample or setpoint costs no wall
    # time in lockstep (the fault injector says so at once).
    return load_sim_config(DEMO_VEHICLES["attitude"])


def _service_config(sc: Scenario, signing_key_file: Path | None = None) -> Any:
    from offboard.evaluation.sitl import DEMO_GAINS, LOCKSTEP_SAFETY, STATE_RATE_HZ
    from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config

    # The demo's controller: its gains tuned for this vehicle (offboard.baselines.tuning).
    cfg = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(
        arm=True, output="attitude", controller=sc.controller, gains=DEMO_GAINS["attitude"], end_action="hold",
        hold_s=1.0, max_rate_hz=STATE_RATE_HZ, prestream_s=0.5, discovery_timeout_s=20.0, command_timeout_s=1.0,
        command_retries=5)
    if sc.clock == "lockstep":
        cfg = cfg.with_overrides(**LOCKSTEP_SAFETY)
    return cfg


def _reference(quick: bool) -> Any:
    from offboard.references import MinimumJerk

    # The paper's move (20, 5, 10) m in 60 s, scaled: the same mean speed, a shorter flight.
    scale = 0.15 if quick else 0.3
    return MinimumJerk(np.zeros(3), np.array([20.0, 5.0, 10.0]) * scale, 0.0, 60.0 * scale, 0.0)


def _set_faults(emu: Any, sc: Scenario) -> None:
    from sim_bridge.config import DirectionFaults

    for inj, spec in ((emu.uplink_faults, sc.uplink), (emu.downlink_faults, sc.downlink)):
        if inj is not None and spec:
            inj.faults = DirectionFaults(**spec)


async def _fly(sc: Scenario, out_dir: Path, quick: bool, say: Callable[[str], None]) -> Outcome:
    from offboard.evaluation.sitl import DORMANT_FAULTS_KW, TrueTrack, link_service, open_emulator
    from sim_bridge.config import DirectionFaults

    outcome = Outcome(sc)
    sim_cfg = _sim_config(sc, quick)
    # Injectors exist from the start (a placeholder fault), and get the scenario's faults at trajectory start.
    placeholder = DirectionFaults(**DORMANT_FAULTS_KW)
    sim_cfg = dataclasses.replace(sim_cfg, faults=dataclasses.replace(
        sim_cfg.faults, seed=sc.seed, uplink=placeholder, downlink=placeholder))
    cfg = _service_config(sc)
    reference = _reference(quick)
    track = TrueTrack()
    wall0 = time.perf_counter()
    emu, port = await open_emulator(sim_cfg, out_dir / "emulator.tlog", track, clock=sc.clock)
    services: list[Any] = []
    flying = asyncio.Event()
    event_due = asyncio.Event()

    def new_service(index: int) -> Any:
        svc = link_service(cfg, reference, out_dir / f"service{index}", lambda m: say(f"[service{index}] {m}"))
        services.append(svc)
        track.service = svc
        return svc

    def on_trajectory(vehicle: Any) -> None:
        # at the step the trajectory starts (virtual time): the faults on, or the event scheduled
        outcome.fault_t_s = vehicle.time_s
        if sc.event is None:
            _set_faults(emu, sc)
        else:
            duration_s = reference.tf_s - reference.t0_s
            track.at_times.append((vehicle.time_s + sc.event_at_fraction * duration_s, on_event))
        flying.set()

    def on_event(vehicle: Any) -> None:
        outcome.fault_t_s = vehicle.time_s
        if sc.event == "outage":
            for inj in (emu.uplink_faults, emu.downlink_faults):
                inj.faults = DirectionFaults(outages_s=((vehicle.time_s, vehicle.time_s + 2.0),))
        event_due.set()

    track.on_trajectory = on_trajectory

    try:
        svc = new_service(1)
        await svc.open(f"udpout://127.0.0.1:{port}")
        task = asyncio.get_running_loop().create_task(svc.fly())
        await asyncio.wait_for(flying.wait(), 60.0)
        if sc.event is not None:  # (a flight that ends before its event is measured as it is)
            waiter = asyncio.ensure_future(event_due.wait())
            await asyncio.wait({waiter, task}, return_when=asyncio.FIRST_COMPLETED)
            waiter.cancel()
            if event_due.is_set() and sc.event == "emulator_restart":
                emu = await _restart_emulator(emu, port, sim_cfg, sc, out_dir, track)
            elif event_due.is_set() and sc.event == "service_restart":
                track.service = None  # a dead service flies nothing (its phase stays where it died)
                await _kill_service(svc, task)
                outcome.results.append(task.result() if task.done() and not task.cancelled() else None)
                svc = new_service(2)
                await svc.open(f"udpout://127.0.0.1:{port}")
                task = asyncio.get_running_loop().create_task(svc.fly())
        result = await asyncio.wait_for(task, 300.0)
        outcome.results.append(result)
        outcome.ok, outcome.message = result.ok, result.message
    except Exception as exc:  # any exception out of the service is a crash: the table says so
        outcome.crashed = True
        outcome.message = f"{type(exc).__name__}: {exc}"
    finally:
        for s in services:
            with contextlib.suppress(Exception):
                await s.close()
        counters = emu.counters()
        await emu.stop()
    outcome.wall_s = time.perf_counter() - wall0
    outcome.sim_time_s = emu.time_s
    outcome.max_error_m = track.max_error_m if track.samples else math.nan
    outcome.rms_error_m = track.rms_error_m
    outcome.failsafe_s = track.failsafe_s
    outcome.min_altitude_margin_m = track.min_margin_m if math.isfinite(track.min_margin_m) else math.nan
    for s in services:
        link = s.metrics().get("link", {})
        outcome.rejected_service += sum(int(link.get(k, 0)) for k in SERVICE_REJECTIONS)
        outcome.rejected_service += s.stats.invalid_samples + s.stats.out_of_order
    outcome.rejected_emulator = sum(int(counters.get(k, 0)) for k in EMULATOR_REJECTIONS)
    outcome.fault_counters = {k: int(v) for k, v in counters.items()
                              if k.startswith(("uplink.", "downlink.", "clock.unanswered")) and k.split(".")[1] != "in"
                              and v}
    outcome.logs_complete, outcome.log_problems = check_logs(out_dir, services, outcome.fault_t_s)
    return outcome


async def _restart_emulator(emu: Any, port: int, sim_cfg: Any, sc: Scenario, out_dir: Path, track: Any) -> Any:
    """Stop the emulator's link and clock; fly the airframe on, alone, for 3 s (its offboard-loss failsafe takes
    over after COM_OF_LOSS_T and brakes to a hover); restart it on the same port."""
    from offboard.evaluation.sitl import LOCKSTEP_SAFETY, open_emulator

    vehicle = emu.vehicle
    await emu.stop()
    for _ in range(round(3.0 / vehicle.dt_s)):
        vehicle.step()
        track(vehicle)
    vehicle.poll()
    # A restart takes wall time: longer than the service's (lockstep) state age, so it sees the state go stale.
    await asyncio.sleep(1.5 * LOCKSTEP_SAFETY["max_state_age_s"])
    new, _ = await open_emulator(sim_cfg, out_dir / "emulator-2.tlog", track, port=port, clock=sc.clock,
                                 vehicle=vehicle)
    return new


async def _kill_service(svc: Any, task: asyncio.Task[Any]) -> None:
    """The service dies: its socket closes first (nothing more goes out), then its task ends."""
    assert svc.link is not None
    await svc.link.close()
    svc.stop_timers()
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError, Exception):
        await asyncio.wait_for(task, 30.0)
    await svc.close()


# What may be missing from a log at the fault: the samples in flight when it struck (a few physics steps).
_LOG_SLACK_S = 0.05


def check_logs(out_dir: Path, services: list[Any], fault_t_s: float) -> tuple[bool, list[str]]:
    """Every service's controller.csv and flight.tlog parse to the end; the first one's reach the fault."""
    from pymavlink import mavutil

    problems: list[str] = []
    for i in range(1, len(services) + 1):
        d = out_dir / f"service{i}"
        csv = d / "controller.csv"
        try:
            lines = csv.read_text().splitlines()
            header = lines[0].split(",")
            rows = [ln.split(",") for ln in lines[1:]]
            bad = [n for n, r in enumerate(rows) if len(r) != len(header)]
            if bad:
                problems.append(f"{csv}: {len(bad)} malformed rows")
            t_last = float(rows[-1][0]) if rows else -math.inf
            if i == 1 and t_last < fault_t_s - _LOG_SLACK_S:
                problems.append(f"{csv}: ends at t = {t_last:.2f} s, before the fault at {fault_t_s:.2f} s")
        except (OSError, IndexError, ValueError) as exc:
            problems.append(f"{csv}: {exc}")
        tlog = d / "flight.tlog"
        try:
            mlog = mavutil.mavlink_connection(str(tlog), robust_parsing=False)
            n, last_t = 0, -math.inf
            while (m := mlog.recv_match()) is not None:
                n += 1
                if m.get_type() == "ODOMETRY":
                    last_t = m.time_usec * 1e-6
            mlog.close()
            if n == 0:
                problems.append(f"{tlog}: empty")
            elif i == 1 and last_t < fault_t_s - _LOG_SLACK_S:
                problems.append(f"{tlog}: last ODOMETRY at {last_t:.2f} s, before the fault at {fault_t_s:.2f} s")
        except Exception as exc:  # a truncated or corrupt log
            problems.append(f"{tlog}: {type(exc).__name__}: {exc}")
    return not problems, problems


def run_scenario(sc: Scenario, out_dir: Path | None = None, *, quick: bool = False,
                 say: Callable[[str], None] = lambda _m: None) -> Outcome:
    """Fly one scenario (a fresh event loop) and measure it; logs into ``out_dir`` (a temp dir if None)."""
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        return asyncio.run(_fly(sc, out_dir, quick, say))
    with tempfile.TemporaryDirectory(prefix="offboard-faults-") as tmp:
        return asyncio.run(_fly(sc, Path(tmp), quick, say))


# ---------------------------------------------------------------------------------------------- the table


def table(outcomes: list[Outcome]) -> str:
    """The results as a Markdown table."""
    head = ("| scenario | outcome | max position error (m) | RMS position error (m) | in failsafe (s) | "
            "lowest altitude margin (m) | messages rejected (service / emulator) | bounds (error / RMS / drop, m) |\n"
            "|---|---|---|---|---|---|---|---|")
    rows = []
    for o in outcomes:
        s = o.scenario
        verdict = ("PASS" if o.passed else "FAIL") + ("" if s.expect_pass else " (expected: beyond the margin)")
        why = o.message
        if o.crashed:
            why = f"crash: {o.message}"
        elif not o.logs_complete:
            why = "; ".join(o.log_problems[:2])
        rows.append(f"| {s.name} | {verdict}: {why} | {o.max_error_m:.3f} | {o.rms_error_m:.4f} | "
                    f"{o.failsafe_s:.1f} | {o.min_altitude_margin_m:+.3f} | "
                    f"{o.rejected_service} / {o.rejected_emulator} | "
                    f"{s.max_error_m:g} / {s.max_rms_m:g} / {s.max_drop_m:g} |")
    return "\n".join([head, *rows])


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``offboard faults``."""
    p = sub.add_parser("faults", help="fly the link-fault scenarios against the emulator and print the table",
                       description="Loopback SITL flights of the service under link faults: loss, "
                                   "delay, duplication, reordering, outage, emulator and service restarts.")
    p.add_argument("--quick", action="store_true", help="the shortened flights the test suite runs")
    p.add_argument("--only", metavar="TEXT", default=None, help="only scenarios whose name contains TEXT")
    p.add_argument("--out", type=Path, default=Path("out/faults"), help="logs directory (default out/faults)")
    p.add_argument("-v", "--verbose", action="store_true", help="print the service's messages")
    p.set_defaults(handler=_main)


def _main(args: argparse.Namespace) -> int:
    chosen = [s for s in scenarios() if args.only is None or args.only.lower() in s.name.lower()]
    if not chosen:
        from offboard.errors import UserError

        raise UserError(f"--only {args.only!r}: no scenario matches ({', '.join(s.name for s in scenarios())})")
    args.out.mkdir(parents=True, exist_ok=True)  # a file in the way: one line naming it (offboard.cli)
    outcomes = []
    for sc in chosen:
        slug = "".join(c if c.isalnum() else "-" for c in sc.name).strip("-")
        print(f"offboard faults: {sc.name}: {sc.description} ...", flush=True)
        o = run_scenario(sc, args.out / slug, quick=args.quick,
                         say=(lambda m: print(f"    {m}", flush=True)) if args.verbose else (lambda _m: None))
        expected = "" if sc.expect_pass else " (expected)"
        print(f"    {'PASS' if o.passed else 'FAIL'}{expected}: {o.message}; max error {o.max_error_m:.3f} m, RMS "
              f"{o.rms_error_m:.4f} m, {o.failsafe_s:.1f} s in failsafe, lowest "
              f"altitude margin {o.min_altitude_margin_m:+.3f} m, {o.sim_time_s:.1f} s simulated in "
              f"{o.wall_s:.1f} s; faults {o.fault_counters}", flush=True)
        outcomes.append(o)
    print()
    print(table(outcomes))
    print(f"\nlogs in {args.out}")
    return 0 if all(o.as_expected for o in outcomes) else 1
