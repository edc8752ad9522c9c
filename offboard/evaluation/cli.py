"""``offboard campaign CAMPAIGN.yaml --out DIR``: fly a robustness campaign and write its table, summary and
figures."""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="fly a robustness campaign (controllers × missions × scenarios × seeds)",
                       description="Fly every run of a campaign file (configs/campaigns/) that DIR/runs.csv does "
                                   "not hold yet, then write DIR/summary.csv, DIR/summary.md and the figures. A "
                                   "rerun into the same DIR resumes.")
    p.add_argument("campaign", type=Path, metavar="CAMPAIGN.yaml", help="the campaign file")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory (created; resumed)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core; 1: in this process)")
    p.add_argument("--ray", action="store_true", help="schedule the runs on Ray (a local runtime unless "
                                                     "--ray-address); needs the ray extra")
    p.add_argument("--ray-address", default=None, metavar="ADDR", help="the Ray cluster to join (implies --ray)")
    p.add_argument("--limit", type=int, default=None, metavar="N",
                   help="fly at most N runs spread over the campaign's cells (each cell's first seed first: a "
                        "quick look at every comparison; the rest on a rerun)")
    p.add_argument("--no-figures", action="store_true", help="table and summary only")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(handler=_main)


def _main(args: argparse.Namespace) -> int:
    from offboard.errors import UserError
    from offboard.evaluation.campaign import expand, load_campaign, spread
    from offboard.evaluation.execute import run_campaign
    from offboard.evaluation.flights import check_scenarios, fly_campaign_run
    from offboard.evaluation.summary import mission_tables, summarize, write_figures, write_summary

    if args.jobs is not None and args.jobs < 1:
        raise UserError("--jobs must be at least 1")
    if args.limit is not None and args.limit < 1:
        raise UserError("--limit must be at least 1")
    spec = load_campaign(args.campaign)
    runs = expand(spec)
    if args.limit is not None:
        runs = spread(runs, args.limit)
    progress = io.StringIO() if args.quiet else sys.stderr
    try:
        check_scenarios(spec, runs)
        result = run_campaign(spec, args.out, fly_campaign_run, jobs=args.jobs, use_ray=args.ray,
                              ray_address=args.ray_address, progress=progress, runs=runs)
    except (ValueError, RuntimeError) as exc:
        raise UserError(str(exc)) from None
    cells = summarize(result.rows)
    _, md_path = write_summary(cells, args.out)
    figures = [] if args.no_figures else write_figures(result.rows, args.out)
    print(mission_tables(cells), end="")
    failed = sum(1 for r in result.rows if r["ok"] != "1")
    print(f"{len(result.rows)} runs ({result.flown} flown now, {result.reused} from the table"
          + (f", {result.dropped} rows of an earlier version dropped" if result.dropped else "")
          + f"), {failed} failed, {result.wall_s:.1f} s; table {result.table_path}, summary {md_path}"
          + (f", {len(figures)} figures" if figures else ""))
    return 0
