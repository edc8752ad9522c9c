"""Every controller with its default and its tuned gains on a few missions and vehicles: a table in Markdown.

``python -m offboard.evaluation.compare --gains configs/baselines/gains.yaml configs/missions/square.yaml
configs/missions/figure8.yaml`` flies each mission once per controller × gains × vehicle offline
(``offboard.evaluation.flight``: attitude output at 100 Hz, 5 s hold) and prints the RMS position error (m) of
each flight, or why it failed (``px4-position``: PX4's default MPC_* gains against the tuned ones, each made the
vehicle's parameters). The vehicles are the tuning's (``offboard.baselines.tuning.SCENARIOS``) and the
same default vehicle in 3 m/s of steady wind with 1.5 m/s gusts (a day the tuning did not see).
A quick look, not a campaign: one seed per cell (``offboard campaign`` gives the statistics).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

from offboard.baselines.factory import Gains, default_gains, load_gains
from offboard.baselines.px4_position import PX4_POSITION, Px4PositionGains
from offboard.baselines.tuning import DEFAULT_CONTROLLER_CONFIG, SCENARIOS, TuningScenario
from offboard.config import load_config
from offboard.configtools import ConfigError, load_yaml
from offboard.control.names import CONTROLLERS
from offboard.evaluation.flight import DEFAULT_SIM_CONFIG, flight_controller, fly
from offboard.evaluation.scenario import vehicle_overrides
from offboard.missions import load_mission

HOLD_S = 5.0
WINDY = TuningScenario("3 m/s wind, 1.5 m/s gusts", {"wind_m_s": 3.0, "gust_std_m_s": 1.5}, 2)


def _cell(result_ok: bool, rms_m: float, failure: str) -> str:
    return f"{rms_m:.3f}" if result_ok and math.isfinite(rms_m) else f"failed ({failure.split(':')[0]})"


def compare(gains_path: str | Path, missions: Sequence[str | Path],
            controller_config: str | Path = DEFAULT_CONTROLLER_CONFIG,
            sim_config: str | Path = DEFAULT_SIM_CONFIG) -> list[str]:
    """The table's lines (Markdown): one row per mission × vehicle, one column per controller × gains."""
    cfg = load_config(controller_config)
    tuned = load_gains(gains_path)
    vehicle = load_yaml(sim_config)
    names = [n for n in CONTROLLERS if n in tuned]
    header = ["mission", "vehicle", *[f"{n} {kind}" for n in names for kind in ("default", "tuned")]]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for path in missions:
        reference, _ = load_mission(path)
        for sc in (*SCENARIOS, WINDY):
            overrides = vehicle_overrides(vehicle, sc.factors, sc.seed)
            cells = []
            for name in names:
                default: Gains = (Px4PositionGains.defaults() if name == PX4_POSITION
                                  else default_gains(name, cfg.law))
                for gains in (default, tuned[name]):
                    r = fly(flight_controller(name, cfg, reference, gains), reference, sim_config=sim_config,
                            sim_overrides=overrides, hold_s=HOLD_S)
                    cells.append(_cell(r.ok, r.rms_norm_m, r.failure))
            lines.append("| " + " | ".join([Path(path).stem, sc.name, *cells]) + " |")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m offboard.evaluation.compare``: print the table."""
    parser = argparse.ArgumentParser(prog="python -m offboard.evaluation.compare", description=__doc__.splitlines()[0])
    parser.add_argument("missions", nargs="+", help="mission files (configs/missions/*.yaml)")
    parser.add_argument("--gains", required=True, help="gains file (offboard.baselines.tuning's output)")
    parser.add_argument("--config", default=str(DEFAULT_CONTROLLER_CONFIG), help="the law's configuration")
    parser.add_argument("--sim", default=str(DEFAULT_SIM_CONFIG), help="the emulator's vehicle file")
    args = parser.parse_args(argv)
    try:
        lines = compare(args.gains, args.missions, args.config, args.sim)
    except (ConfigError, ValueError) as exc:
        parser.error(str(exc).splitlines()[0])
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
