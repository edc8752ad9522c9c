"""A campaign's ``output``: the law's setpoints as attitude (the default) or torque, through ``offboard campaign``."""

from __future__ import annotations

from pathlib import Path

from offboard.baselines import make_controller
from offboard.config import load_config
from offboard.configtools import load_yaml
from offboard.evaluation.flight import fly
from offboard.evaluation.scenario import start_offset_m, vehicle_overrides
from offboard.missions import load_mission
from tests.campaigns.table import fly_campaign
from tests.cli.conftest import offboard

DATA = Path(__file__).resolve().parent / "data"
PAPER_TORQUE = DATA / "paper_torque.yaml"  # the paper's plant with noise, torque output: 2 controllers x 2 seeds


def test_a_torque_campaign_flies_each_run_with_torque_output(tmp_path: Path) -> None:
    table = fly_campaign(PAPER_TORQUE, tmp_path / "out")
    assert len(table) == 4 and all(r["ok"] == "1" for r in table)
    cfg = load_config(DATA.parents[2] / "configs" / "paper.yaml")
    reference = load_mission(DATA / "short_move.yaml")[0]
    vehicle = DATA / "paper_noisy.yaml"
    for row in table:
        seed, factors = int(row["seed"]), {"noise_scale": float(row["noise_scale"])}
        kwargs = {"sim_config": vehicle, "sim_overrides": vehicle_overrides(load_yaml(vehicle), factors, seed),
                  "hold_s": 1.0, "start_offset_m": start_offset_m(factors, seed)}
        torque = fly(make_controller(row["controller"], cfg, reference), reference, output="torque", **kwargs)
        attitude = fly(make_controller(row["controller"], cfg, reference), reference, **kwargs)
        assert float(row["rms_m"]) == torque.rms_norm_m != attitude.rms_norm_m, row


def test_an_unknown_output_is_a_one_line_error_naming_the_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(PAPER_TORQUE.read_text().replace("output: torque", "output: rates")
                   .replace("paper_noisy.yaml", str(DATA / "paper_noisy.yaml"))
                   .replace("../../../configs/paper.yaml", str(DATA.parents[2] / "configs" / "paper.yaml"))
                   .replace("short_move.yaml", str(DATA / "short_move.yaml")))
    done = offboard("campaign", bad, "--out", tmp_path / "out")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "output" in lines[0] and "rates" in lines[0] and "Traceback" not in done.stderr
