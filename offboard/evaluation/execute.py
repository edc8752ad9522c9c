"""Running a campaign: the runs its table does not hold yet, on local processes or on Ray, one row per run.

The table (``runs.csv``) is appended to as runs finish, so an interrupted campaign loses nothing and a rerun skips
what is there; when every run is in, it is rewritten in run order, so the same campaign file and seeds give the
same table whatever ran it (one process, a pool, or a Ray cluster) and in whatever order the runs finished.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import socket
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from offboard.evaluation.campaign import FACTORS, CampaignSpec, FlightFunction, Run, expand

# What a flight function returns (every key; floats in SI units, NaN where the flight gave none).
METRICS = ("rms_north_m", "rms_east_m", "rms_up_m", "rms_m", "max_error_m", "max_tilt_deg", "saturated_s")
OUTCOME = ("ok", "failure")
RUN_COLUMNS = ("run_id", "index", "mission", "scenario", "controller", "seed", *FACTORS, "path", *OUTCOME, *METRICS)
TABLE_NAME = "runs.csv"


@dataclass(frozen=True)
class CampaignResult:
    """What ``run_campaign`` did: the table's path and rows (run order), and how many runs it flew itself."""

    table_path: Path
    rows: list[dict[str, str]]
    flown: int
    reused: int
    dropped: int
    wall_s: float


def row_for(run: Run, outcome: Mapping[str, Any]) -> dict[str, str]:
    """The table row of ``run`` given its flight's ``outcome`` (``METRICS`` and ``OUTCOME`` keys)."""
    missing = [k for k in (*OUTCOME, *METRICS) if k not in outcome]
    if missing:
        raise ValueError(f"flight result lacks {', '.join(missing)}")
    row = {"run_id": run.run_id, "index": str(run.index), "mission": run.mission, "scenario": run.scenario_label,
           "controller": run.controller, "seed": str(run.seed), "path": "link" if run.needs_link else "offline"}
    for k, v in run.scenario:
        row[k] = _number(v)
    row["ok"] = "1" if outcome["ok"] else "0"
    row["failure"] = str(outcome["failure"] or "").replace("\n", " ")
    for k in METRICS:
        row[k] = _number(float(outcome[k]))
    return row


def _number(v: float) -> str:
    return "nan" if math.isnan(v) else repr(float(v))


def fly_safely(fly: FlightFunction, spec: CampaignSpec, run: Run) -> dict[str, str]:
    """One run's row; an exception in the flight is that run's failure, not the campaign's."""
    try:
        outcome = fly(spec, run)
    except Exception as exc:  # a run that cannot fly is a result (failure and why), the campaign goes on
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        outcome = {"ok": False, "failure": f"error: {message}", **{k: math.nan for k in METRICS}}
    return row_for(run, outcome)


def read_table(path: Path) -> list[dict[str, str]]:
    """Rows of an existing table (none if there is no file); a table with other columns is refused."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != RUN_COLUMNS:
            raise ValueError(f"{path}: not a campaign table of this version (columns differ); use another --out")
        return [row for row in reader if row.get("rms_m") is not None]  # a row cut short by a crash is dropped


def _write_table(path: Path, rows: Iterable[Mapping[str, str]]) -> None:
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=RUN_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


class Progress:
    """One status line: runs done of the total, rate, time left (at most one line a second, and the last one)."""

    def __init__(self, total: int, reused: int, stream: TextIO | None = None, width: int = 30) -> None:
        self.total, self.reused, self.width = total, reused, width
        self.stream = stream if stream is not None else sys.stderr
        self.done = reused
        self.start = time.monotonic()
        self._last = -math.inf

    def advance(self, n: int = 1) -> None:
        self.done += n
        now = time.monotonic()
        if now - self._last >= 1.0 or self.done == self.total:
            self._last = now
            self.stream.write(self.line(now) + "\n")
            self.stream.flush()

    def line(self, now: float) -> str:
        flown = self.done - self.reused
        elapsed = max(now - self.start, 1e-9)
        rate = flown / elapsed
        left = self.total - self.done
        eta = f"{left / rate:.0f} s left" if rate > 0 and left else ("done" if not left else "")
        filled = int(self.width * self.done / max(self.total, 1))
        bar = "#" * filled + "." * (self.width - filled)
        return f"campaign [{bar}] {self.done}/{self.total} runs, {rate:.2f} runs/s, {eta}".rstrip(", ")


def run_campaign(spec: CampaignSpec, out_dir: Path, fly: FlightFunction, *, jobs: int | None = None,
                 ray_address: str | None = None, use_ray: bool = False, progress: TextIO | None = None,
                 runs: list[Run] | None = None) -> CampaignResult:
    """Fly every run of ``spec`` that ``out_dir/runs.csv`` does not hold yet and return the whole table.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (``load_campaign``).
    out_dir : Path
        Where the table goes (created).
    fly : FlightFunction
        ``fly(spec, run) -> mapping`` with the ``OUTCOME`` and ``METRICS`` keys; a module-level function (it is
        sent to worker processes).
    jobs : int, optional
        Local worker processes (default: the machine's cores; 1 flies in this process).
    use_ray, ray_address : bool, str
        Schedule the runs on Ray instead: a local runtime (started, or the one running) or the cluster at
        ``ray_address`` (implies ``use_ray``).
    """
    started = time.monotonic()
    if ray_address is not None:
        check_reachable(ray_address)
    out_dir.mkdir(parents=True, exist_ok=True)
    table_path = out_dir / TABLE_NAME
    all_runs = runs if runs is not None else expand(spec)
    wanted = {r.run_id: r.index for r in all_runs}
    existing = read_table(table_path)
    # a row carried over keeps its flight and takes this campaign's index (a table begun by a campaign of fewer
    # factor values holds the same runs at other places)
    kept = {row["run_id"]: {**row, "index": str(wanted[row["run_id"]])} for row in existing
            if row["run_id"] in wanted}
    dropped = len({row["run_id"] for row in existing}) - len(kept)
    _write_table(table_path, sorted(kept.values(), key=lambda r: int(r["index"])))
    todo = [r for r in all_runs if r.run_id not in kept]
    bar = Progress(len(all_runs), len(kept), progress)
    rows = dict(kept)
    with table_path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=RUN_COLUMNS)

        def record(row: dict[str, str]) -> None:
            writer.writerow(row)
            f.flush()
            rows[row["run_id"]] = row
            bar.advance()

        if not todo:
            pass
        elif use_ray or ray_address is not None:
            _run_on_ray(spec, todo, fly, ray_address, record)
        elif (jobs or os.cpu_count() or 1) <= 1:
            for run in todo:
                record(fly_safely(fly, spec, run))
        else:
            _run_on_processes(spec, todo, fly, jobs or os.cpu_count() or 1, record)
    ordered = sorted(rows.values(), key=lambda r: int(r["index"]))
    _write_table(table_path, ordered)
    return CampaignResult(table_path, ordered, len(todo), len(kept), dropped, time.monotonic() - started)


def _run_on_processes(spec: CampaignSpec, todo: list[Run], fly: FlightFunction, jobs: int,
                      record: Callable[[dict[str, str]], None]) -> None:
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        queue = iter(todo)
        pending: set[Future[dict[str, str]]] = set()
        try:
            for run in itertools.islice(queue, 2 * jobs):
                pending.add(pool.submit(fly_safely, fly, spec, run))
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    record(fut.result())
                    nxt = next(queue, None)
                    if nxt is not None:
                        pending.add(pool.submit(fly_safely, fly, spec, nxt))
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Refuse a ``HOST:PORT`` Ray address that does not accept connections (Ray itself would wait minutes).

    Other forms (``auto``, ``ray://…``) are left to Ray."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "/" in address:
        return
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise RuntimeError(f"cannot reach the Ray cluster at {address} ({exc.strerror or exc})") from None


def _run_on_ray(spec: CampaignSpec, todo: list[Run], fly: FlightFunction, address: str | None,
                record: Callable[[dict[str, str]], None]) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError("Ray is not installed: pip install 'offboard-nab[ray]' (or run without --ray)") from None
    started_here = not ray.is_initialized()
    if started_here:
        # Without an address, a runtime of our own ("local"): never a cluster that happens to run on this machine
        # (a `ray start`, or RAY_ADDRESS), which plain ray.init() would join without a word.
        ray.init(address=address if address is not None else "local", include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    try:
        remote = ray.remote(num_cpus=1)(fly_safely)
        pending = {remote.remote(fly, spec, run) for run in todo}
        while pending:
            done, rest = ray.wait(list(pending), num_returns=1)
            pending = set(rest)
            for ref in done:
                record(ray.get(ref))
    finally:
        if started_here:
            ray.shutdown()
