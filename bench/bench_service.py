"""Offboard service: socket-to-socket latency against the floor of the stack and MAVSDK; lockstep speed.

Latency (``bench.latency``): at 100, 250 and 1000 Hz, the same ODOMETRY stream from a PX4-looking stimulus,
answered by a bare pymavlink asyncio echo (the floor) and by the ``offboard run`` console script flying its law
side by side (each its own stream, half a period apart, measured over the same seconds), then by an asyncio echo
that decodes nothing and by MAVSDK 4.x ``set_attitude`` with the same law doing the work, each alone. Each row
is stamped just before ``sendto`` and as the answer's datagram is received; ``offboard run``'s own arrival →
send (its CSV, from datagram receipt) is printed beside it. The figures go to ``out/bench/latency.json`` (and,
in a ``python -m bench`` run, into its summary); ``python -m bench.tables`` writes the README's and
docs/service.md's tables from them. Lockstep: emulator + service over loopback UDP, the 60 s flight, simulated
seconds per wall second.

Targets at 250 Hz: ``offboard run`` p50 <= 1.2x the echo's in the same run, p99 <= 1 ms; lockstep >= 30x (the
demo's 60 s trajectory, service in the loop, on the vehicle's clock).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime as dt
import json
import sys
import tempfile
from pathlib import Path

from bench._common import REPO, figure, machine
from bench.latency import CLIENTS, Row, measure_together

TARGET_RATIO_P50 = 1.2
TARGET_P99_US = 1000.0
TARGET_RATE_HZ = 250.0
TARGET_LOCKSTEP_X = 30.0
RATES_HZ = (100.0, 250.0, 1000.0)
TOGETHER = ("echo", "offboard")  # measured side by side: the target is their ratio
DURATION_S = 20.0
RESULTS = REPO / "out" / "bench" / "latency.json"
LABELS = {"raw": "asyncio echo, no decode", "echo": "pymavlink echo (floor)", "offboard": "offboard run",
          "mavsdk": "MAVSDK set_attitude + law",
          "internal": "offboard run, arrival->send"}


async def bench_latency(rates_hz: tuple[float, ...], duration_s: float, clients: tuple[str, ...]) -> list[Row]:
    """Every client at every rate in this one run: the floor and ``offboard run`` side by side (``TOGETHER``:
    their streams half a period apart, measured over the same seconds), the others alone, one after the other."""
    rows: list[Row] = []
    together = tuple(c for c in clients if c in TOGETHER)
    paired = len(together) > 1
    groups = ([together] if paired else []) + [(c,) for c in clients if not (paired and c in TOGETHER)]
    order = {c: i for i, c in enumerate(clients)}
    for rate in rates_hz:
        at_rate: list[Row] = []
        for group in groups:
            try:
                at_rate += await measure_together(group, rate, duration_s)
            except Exception as exc:  # one client's failure must not hide the other rows
                at_rate += [Row(client, rate, duration_s, error=repr(exc)) for client in group]
        rows += sorted(at_rate, key=lambda r: order[r.client])
    return rows


def results_json(rows: list[Row], command: str, lockstep: dict[str, float] | None) -> dict[str, object]:
    """The run's figures (what ``python -m bench.tables`` reads)."""
    out_rows = []
    for r in rows:
        entry: dict[str, object] = {"client": r.client, "rate_hz": r.rate_hz, "duration_s": r.duration_s,
                                    "sent": r.sent, "round_trip_us": r.stats(), "error": r.error}
        if r.client == "offboard":
            entry["internal_us"] = r.stats("internal_us")
        out_rows.append(entry)
    return {"date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), "command": command,
            "machine": machine(), "rows": out_rows, "lockstep": lockstep,
            "targets": {"rate_hz": TARGET_RATE_HZ, "p50_ratio": TARGET_RATIO_P50, "p99_us": TARGET_P99_US}}


def floor_of(results: dict[str, object], rate_hz: float) -> dict[str, float] | None:
    for r in results["rows"]:  # type: ignore[union-attr]
        if r["client"] == "echo" and r["rate_hz"] == rate_hz and r["round_trip_us"]["n"]:
            return r["round_trip_us"]
    return None


def verdict(results: dict[str, object]) -> str:
    """``ok`` / ``MISSED`` of ``offboard run`` at the target rate against the floor measured in the same run."""
    floor = floor_of(results, TARGET_RATE_HZ)
    for r in results["rows"]:  # type: ignore[union-attr]
        if r["client"] == "offboard" and r["rate_hz"] == TARGET_RATE_HZ and r["round_trip_us"]["n"] and floor:
            s = r["round_trip_us"]
            ratio = s["p50"] / floor["p50"]
            ok = ratio <= TARGET_RATIO_P50 and s["p99"] <= TARGET_P99_US
            return (f"{'ok' if ok else 'MISSED'}: at {TARGET_RATE_HZ:g} Hz offboard run p50 {s['p50']:.0f} us = "
                    f"{ratio:.2f}x the floor (target <= {TARGET_RATIO_P50:g}x), p99 {s['p99']:.0f} us "
                    f"(target <= {TARGET_P99_US:g} us)")
    return "no verdict: the target rate's offboard run or floor row is missing"


def print_latency(results: dict[str, object]) -> None:
    print(f"  {'rate':>7s}  {'client':30s} {'n':>6s} {'p50 us':>8s} {'p99 us':>8s} {'max us':>9s} "
          f"{'p50/floor':>9s} {'p99/floor':>9s}")
    for r in results["rows"]:  # type: ignore[union-attr]
        floor = floor_of(results, r["rate_hz"])
        lines = [(LABELS[r["client"]], r["round_trip_us"])]
        if "internal_us" in r:
            lines.append((LABELS["internal"], r["internal_us"]))
        for label, s in lines:
            if not s["n"]:
                print(f"  {r['rate_hz']:5g} Hz  {label:30s} no data{': ' + r['error'] if r['error'] else ''}")
                continue
            ratio = (f"{s['p50'] / floor['p50']:8.2f}x {s['p99'] / floor['p99']:8.2f}x" if floor
                     else f"{'-':>9s} {'-':>9s}")
            print(f"  {r['rate_hz']:5g} Hz  {label:30s} {s['n']:6d} {s['p50']:8.0f} {s['p99']:8.0f} "
                  f"{s['max']:9.0f} {ratio}")
        if r["client"] != "offboard" or not r["round_trip_us"]["n"]:
            continue
        missing = r["sent"] - r["round_trip_us"]["n"]
        if missing:
            print(f"  {'':9s}({missing} of {r['sent']} samples unanswered)")
    print(f"  {verdict(results)}")


def bench_lockstep() -> dict[str, float] | None:
    """The demo's flight in lockstep (attitude on the rigid body, torque on the paper plant): simulated seconds
    per wall second over the 60 s trajectory, and over the whole flight (discovery to landing)."""
    try:
        from offboard.service.demo import fly_demo
    except ImportError:
        return None
    out: dict[str, float] = {}
    for output in ("attitude", "torque"):
        with tempfile.TemporaryDirectory() as d:
            report = fly_demo(Path(d), output=output, lockstep=True, figures=False, quiet=True)
        sim_s, wall_s = report["trajectory_sim_s"], report["trajectory_wall_s"]
        out[f"{output}_trajectory_x"] = sim_s / wall_s
        out[f"{output}_trajectory_wall_s"] = wall_s
        out[f"{output}_flight_x"] = report["sim_time_s"] / report["flight_wall_s"]
        out[f"{output}_flight_sim_s"] = report["sim_time_s"]
        out[f"{output}_rate_hz"] = report["loop"]["steps"] / report["sim_time_s"]
    return out


def print_lockstep(lock: dict[str, float] | None) -> None:
    if lock is None:
        print("lockstep: emulator demo not available in this tree")
        return
    for output, plant in (("attitude", "rigid body: 1 kHz physics, 250 Hz loops, 100 Hz samples"),
                          ("torque", "paper plant: 100 Hz steps and samples")):
        speed = lock[f"{output}_trajectory_x"]
        ok = "ok" if speed >= TARGET_LOCKSTEP_X else "MISSED"
        print(f"lockstep, {output} ({plant}): 60 s trajectory in {lock[f'{output}_trajectory_wall_s']:.2f} s "
              f"wall = {speed:.1f}x (target >= {TARGET_LOCKSTEP_X:g}x) [{ok}]; whole flight "
              f"{lock[f'{output}_flight_sim_s']:.0f} s at {lock[f'{output}_flight_x']:.1f}x "
              f"(machine load {machine()['load_1min']:.1f}: other processes on the cores slow it down)")


def figures(results: dict[str, object]) -> list[dict[str, object]]:
    """The README's rows of this run: the latency verdict at the target rate and the lockstep speeds."""
    rows: list[dict[str, object]] = []
    floor = floor_of(results, TARGET_RATE_HZ)
    for r in results["rows"]:  # type: ignore[union-attr]
        if r["client"] == "offboard" and r["rate_hz"] == TARGET_RATE_HZ and r["round_trip_us"]["n"] and floor:
            s = r["round_trip_us"]
            ratio = s["p50"] / floor["p50"]
            rows.append(figure(f"`offboard run` socket to socket at {TARGET_RATE_HZ:g} Hz (docs/benchmarks.md): "
                               "p50 / floor, p99", f"{ratio:.2f}× / {s['p99'] / 1000:.1f} ms",
                               f"≤ {TARGET_RATIO_P50:g}× / ≤ {TARGET_P99_US / 1000:g} ms",
                               ratio <= TARGET_RATIO_P50 and s["p99"] <= TARGET_P99_US))
    lock = results.get("lockstep")
    if isinstance(lock, dict):
        a, t = lock["attitude_trajectory_x"], lock["torque_trajectory_x"]
        rows.append(figure("lockstep on the vehicle's clock, service in the loop, 60 s trajectory: rigid body at "
                           "1 kHz physics, 100 Hz samples (attitude) / paper plant at 100 Hz (torque)",
                           f"{a:.1f}× / {t:.1f}×", f"≥ {TARGET_LOCKSTEP_X:g}×",
                           min(a, t) >= TARGET_LOCKSTEP_X))
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_service")
    parser.add_argument("--duration", type=float, default=DURATION_S, help="seconds measured per row")
    parser.add_argument("--rates", type=float, nargs="+", default=list(RATES_HZ), metavar="HZ")
    parser.add_argument("--clients", nargs="+", choices=CLIENTS, default=list(CLIENTS))
    parser.add_argument("--skip", choices=("latency", "lockstep"), action="append", default=[])
    parser.add_argument("--out", type=Path, default=RESULTS, help="where the figures go (JSON)")
    args = parser.parse_args(argv if argv is not None else (sys.argv[1:] if __name__ == "__main__" else []))
    command = "python -m bench" + (" " + " ".join(sys.argv[1:]) if sys.argv[1:] else "")
    rows: list[Row] = []
    if "latency" not in args.skip:
        print(f"state-in -> setpoint-out, socket to socket on loopback, the same ODOMETRY stream, "
              f"{args.duration:g} s per row")
        rows = asyncio.run(bench_latency(tuple(args.rates), args.duration, tuple(args.clients)))
    lock = None
    if "lockstep" not in args.skip:
        try:
            lock = bench_lockstep()
        except Exception as exc:  # the emulator's flight must not take the latency figures down with it
            print(f"lockstep: the demo flight failed: {exc!r}")
            args.skip.append("lockstep")
    results = results_json(rows, command, lock)
    if rows:
        print_latency(results)
    if "lockstep" not in args.skip:
        print_lockstep(lock)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"  figures in {args.out} (python -m bench.tables writes the README's and docs' tables from them)")
    return figures(results)


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        main()
