"""Tracking error against packet loss on the vehicle's own clock: ``python -m bench.loss_figure``.

Flies ``offboard faults``' clean scenario (the full trajectory, lockstep, the default non-ideal vehicle) with 0, 5,
20, 50, 80 and 95 % of the datagrams lost each way, each with several fault seeds, and draws the maximum and RMS
position error (true state against the reference) per loss rate into ``docs/figures/loss_errors.png``
(``--out``). Prints the figures, the command and the date. Not a ``bench_*`` module: ``python -m bench``
does not run it.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import sys
from pathlib import Path

from bench._common import REPO

LOSS_RATES = (0.0, 0.05, 0.20, 0.50, 0.80, 0.95)


def fly(rates: tuple[float, ...], seeds: int, quick: bool) -> dict[float, list[tuple[float, float, bool]]]:
    """(max error m, RMS error m, passed) per seed, per loss rate (each way)."""
    from offboard.faults import run_scenario, scenarios

    clean = next(s for s in scenarios() if s.name == "clean")
    out: dict[float, list[tuple[float, float, bool]]] = {}
    for p in rates:
        faults = {"drop_probability": p} if p > 0.0 else {}
        out[p] = []
        for seed in range(seeds):
            sc = dataclasses.replace(clean, name=f"loss {p:.0%} each way", uplink=faults, downlink=dict(faults),
                                     seed=seed)
            o = run_scenario(sc, quick=quick)
            out[p].append((o.max_error_m, o.rms_error_m, o.passed))
            print(f"  loss {p:4.0%} seed {seed}: max {o.max_error_m:.4f} m, RMS {o.rms_error_m:.4f} m, "
                  f"{'PASS' if o.passed else 'FAIL'} ({o.message}; {o.wall_s:.1f} s wall)", flush=True)
    return out


def draw(results: dict[float, list[tuple[float, float, bool]]], path: Path, caption: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), constrained_layout=True)
    rates = sorted(results)
    for ax, k, what in ((axes[0], 0, "maximum"), (axes[1], 1, "RMS")):
        for i, p in enumerate(rates):
            values = [r[k] * 100.0 for r in results[p]]
            passed = [r[k] * 100.0 for r in results[p] if r[2]]
            failed = [r[k] * 100.0 for r in results[p] if not r[2]]
            ax.plot([i] * len(passed), passed, "o", color="tab:blue", alpha=0.6,
                    label="passed" if i == 0 else None)
            ax.plot([i] * len(failed), failed, "x", color="tab:red", ms=8,
                    label="failed its bounds" if i == len(rates) - 1 else None)
            ax.plot([i - 0.25, i + 0.25], [sum(values) / len(values)] * 2, "-", color="black", lw=1.5)
        ax.set_xticks(range(len(rates)), [f"{p:.0%}" for p in rates])
        ax.set_yscale("log")
        ax.set_xlabel("datagrams lost, each way")
        ax.set_ylabel(f"{what} position error (cm)")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8, loc="upper left")
    fig.suptitle("Tracking error vs packet loss (lockstep on the vehicle's clock; marks: seeds, bar: mean)",
                 fontsize=10)
    fig.text(0.5, -0.02, caption, ha="center", fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.loss_figure", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="fault seeds per loss rate (default 3)")
    parser.add_argument("--quick", action="store_true", help="the shortened flights of the test suite")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "figures" / "loss_errors.png")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    command = "python -m bench.loss_figure " + " ".join(argv if argv is not None else sys.argv[1:])
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    print(f"{command.strip()} ({date})")
    results = fly(LOSS_RATES, args.seeds, args.quick)
    print("| loss each way | max error (m), mean of seeds | RMS error (m), mean of seeds | passed |")
    print("|---|---|---|---|")
    for p, rows in results.items():
        n = len(rows)
        print(f"| {p:.0%} | {sum(r[0] for r in rows) / n:.4f} | {sum(r[1] for r in rows) / n:.4f} | "
              f"{sum(r[2] for r in rows)}/{n} |")
    draw(results, args.out, f"{command.strip()}, {date}")
    print(f"figure: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
