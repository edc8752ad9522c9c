"""`offboard replicate` end to end, and its one-line errors."""

import json

from offboard.cli import main
from offboard.trajectory_table import TRAJECTORY_COLUMNS


def test_replicate_writes_trajectory_metrics_and_six_figures(tmp_path, capsys):
    assert main(["replicate", "--mode", "faithful", "--duration", "2", "--out", str(tmp_path)]) == 0
    lines = (tmp_path / "trajectory.csv").read_text().splitlines()
    assert lines[0] == ",".join(TRAJECTORY_COLUMNS)
    assert len(lines) == 1 + 201
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert set(m["rms_error_m"]) == {"x", "y", "z"} and m["mode"] == "faithful"
    assert any("wall" in k for k in m) and m["thrust_n"]["min"] > 9.0
    assert sorted(p.name for p in tmp_path.glob("fig*.png")) == [
        "fig1_trajectories.png", "fig2_errors.png", "fig3_thrust.png", "fig4_tau1.png", "fig5_tau2.png",
        "fig6_tau3.png"]
    assert "RMS tracking error" in capsys.readouterr().out


def test_replicate_with_a_seed_uses_other_weights(tmp_path):
    assert main(["replicate", "--seed", "5", "--duration", "1", "--no-figures", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "trajectory.csv").exists()


def test_bad_config_path_is_a_one_line_error_with_exit_2(tmp_path, capsys):
    assert main(["replicate", "--config", str(tmp_path / "none.yaml"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "file not found" in err


def test_plot_redraws_figures_from_a_trajectory_csv(tmp_path):
    assert main(["replicate", "--duration", "1", "--no-figures", "--out", str(tmp_path)]) == 0
    assert main(["plot", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("fig*.png"))) == 6
