"""``offboard demo | sim | replicate | plot | faults`` and every ``--help``: each option once through the console
script, with what it does checked (files written, what the vehicle sent, what the metrics say)."""

from __future__ import annotations

import json
import math
import signal
import time

import numpy as np
import pytest

from offboard.cli import _COMMANDS
from tests.cli.conftest import (
    DATA,
    FLIGHT_TIMEOUT_S,
    REPO,
    SIM_YAML,
    Process,
    csv_rows,
    fly,
    offboard,
    sim_config,
    vehicle_log,
)

# the first flight must not wait for two processes compiling the kernels at once
pytestmark = pytest.mark.usefixtures("compiled_kernels")

SUBCOMMANDS = tuple(name for name, _, _ in _COMMANDS)
FIGURE_NAMES = ["fig1_trajectories.png", "fig2_errors.png", "fig3_thrust.png", "fig4_tau1.png", "fig5_tau2.png",
                "fig6_tau3.png"]
# a flight with attitude setpoints: the thrust and the attitude sent, not the law's torques
ATTITUDE_FIGURE_NAMES = ["fig1_trajectories.png", "fig2_errors.png", "fig3_thrust.png", "fig4_psi.png",
                         "fig5_theta.png", "fig6_phi.png"]


# ------------------------------------------------------------------------------------------------- help


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_help_of_each_subcommand_prints_its_usage(command: str) -> None:
    proc = offboard(command, "--help")
    assert proc.returncode == 0 and proc.stdout.startswith(f"usage: offboard {command}"), proc.stdout
    assert proc.stderr == ""


def test_help_lists_every_subcommand() -> None:
    proc = offboard("--help")
    assert proc.returncode == 0
    assert all(c in proc.stdout for c in SUBCOMMANDS)


# ------------------------------------------------------------------------------------------------- demo


def test_demo_writes_metrics_logs_and_figures_of_an_attitude_flight(tmp_path) -> None:
    """``offboard demo --out DIR`` (the default output: attitude, lockstep, figures)."""
    out = tmp_path / "demo"
    proc = offboard("demo", "--out", out, timeout_s=FLIGHT_TIMEOUT_S + 60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["ok"] and m["output"] == "attitude" and m["clock"] == "lockstep"
    # the estimate's RMS error per axis over the trajectory and the hold on the non-ideal default vehicle
    # (measured 1.3 / 1.3 / 1.2 cm, its 1 cm position noise included): about 3x that
    assert 0.0 < max(m["rms_x_m"], m["rms_y_m"], m["rms_z_m"]) < 0.05
    assert m["final_mode"] in ("AUTO.LAND", "AUTO.LOITER", "OFFBOARD", "POSCTL")  # PX4's names, not Mode.X
    assert "ground to ground (lift-off to touchdown): RMS " in proc.stdout and " cm" in proc.stdout
    assert sorted(p.name for p in out.glob("fig*.png")) == ATTITUDE_FIGURE_NAMES
    assert (out / "plan_north_east.png").stat().st_size > 0  # the flight from above, every flight
    for name in ("controller.csv", "trajectory.csv", "flight.tlog", "emulator.tlog"):
        assert (out / "logs" / name).stat().st_size > 0
    assert m["sim_time_s"] > 3.0 * m["flight_wall_s"]  # lockstep: faster than the wall clock (the demo's default)


def test_demo_output_torque_flies_the_paper_plant_with_torques_and_no_figures(tmp_path) -> None:
    """``--output torque --no-figures``."""
    out = tmp_path / "demo"
    proc = offboard("demo", "--out", out, "--output", "torque", "--no-figures", timeout_s=FLIGHT_TIMEOUT_S + 60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["ok"] and m["output"] == "torque" and "figures" not in m
    assert not list(out.glob("*.png"))
    v = vehicle_log(out / "logs" / "emulator.tlog")
    assert v.received.get("SET_ACTUATOR_CONTROL_TARGET", 0) > 1000 and "SET_ATTITUDE_TARGET" not in v.received


def test_demo_realtime_paces_the_vehicle_by_the_wall_clock(tmp_path) -> None:
    """``--realtime``: simulated time advances as the wall clock does (lockstep runs several times faster).
    The demo is stopped with Ctrl-C (SIGINT) once the trajectory has run a few seconds."""
    out = tmp_path / "demo"
    demo = Process(["demo", "--out", out, "--realtime", "--no-figures"], tmp_path, "demo")
    try:
        assert demo.wait_for_output("trajectory started", FLIGHT_TIMEOUT_S), demo.stdout + demo.stderr
        time.sleep(3.0)
    finally:
        demo.stop(signal.SIGINT, timeout_s=30.0)
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(out / "logs" / "emulator.tlog"), dialect="common")
    samples = []
    while (m := conn.recv_match(type="ODOMETRY")) is not None:
        samples.append((m._timestamp, m.time_usec * 1e-6))
    conn.close()
    (wall0, sim0), (wall1, sim1) = samples[0], samples[-1]
    assert sim1 - sim0 > 2.0
    assert (sim1 - sim0) / (wall1 - wall0) < 1.2  # never ahead of the wall clock (lockstep: several times)


# ------------------------------------------------------------------------------------------------- sim


def test_sim_duration_stops_by_itself_and_verbose_logs_at_info(tmp_path) -> None:
    """``--duration S`` (with --lockstep --config --udp-in -v --tlog): it stops after S simulated seconds."""
    tlog = tmp_path / "sim.tlog"
    proc = offboard("sim", "--lockstep", "--vehicle", SIM_YAML, "--udp-in", "127.0.0.1:0", "--duration", "0.2",
                    "-v", "--tlog", tlog, timeout_s=FLIGHT_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("offboard sim: lockstep ")  # the emulator's clock, as it runs
    assert "offboard sim: stopped" in proc.stdout and "INFO" in proc.stderr
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(tlog), dialect="common")
    last = None
    while (m := conn.recv_match(type="ODOMETRY")) is not None:
        last = m.time_usec * 1e-6
    conn.close()
    assert last is not None and 0.19 <= last <= 0.25


def test_sim_realtime_with_speed_paces_by_the_wall_clock(tmp_path) -> None:
    """``--realtime --speed 0.25`` over a config in lockstep mode with a 1 ms step timeout: at a quarter of real
    time, 0.5 simulated seconds take at least 2 s of wall time (lockstep with that timeout: a fraction of it)."""
    cfg = sim_config(tmp_path, clock={"mode": "lockstep", "lockstep_timeout_s": 0.001})
    sim = Process(["sim", "--realtime", "--speed", "0.25", "--vehicle", cfg, "--udp-in", "127.0.0.1:0",
                   "--duration", "0.5"], tmp_path, "sim")
    try:
        assert sim.wait_for_output("Ctrl-C stops", FLIGHT_TIMEOUT_S), sim.stderr
        started = time.monotonic()
        sim.proc.wait(FLIGHT_TIMEOUT_S)
        elapsed = time.monotonic() - started
    finally:
        rc = sim.stop()
    assert rc == 0 and sim.stdout.startswith("offboard sim: realtime "), sim.stdout + sim.stderr
    assert elapsed >= 1.8, elapsed  # a lower bound: a slow machine only makes it longer


def test_sim_airborne_starts_armed_and_hovering_at_the_altitude(tmp_path) -> None:
    tlog = tmp_path / "sim.tlog"
    proc = offboard("sim", "--lockstep", "--vehicle", SIM_YAML, "--airborne", "5", "--udp-in", "127.0.0.1:0",
                    "--duration", "0.2", "--tlog", tlog, timeout_s=FLIGHT_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr
    v = vehicle_log(tlog)
    assert v.armed and all(v.armed)
    assert v.positions_ned_m and all(abs(z + 5.0) < 0.1 for _, _, z in v.positions_ned_m)


# ------------------------------------------------------------------------------------------------- replicate


def test_replicate_mode_dt_duration_and_no_figures(tmp_path) -> None:
    """``--mode faithful --dt 0.005 --duration 2 --no-figures --out DIR``."""
    proc = offboard("replicate", "--mode", "faithful", "--dt", "0.005", "--duration", "2", "--no-figures",
                    "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["mode"] == "faithful" and m["dt_s"] == 0.005 and m["steps"] == 400 and m["simulated_s"] == 2.0
    assert len(csv_rows(tmp_path / "trajectory.csv")) == 401
    assert not list(tmp_path.glob("*.png"))


def test_replicate_seed_changes_the_weights_and_draws_the_figures(tmp_path) -> None:
    """``--seed N`` (figures on by default): another V gives another torque history than the listing's V."""
    seeded, listed = tmp_path / "seed", tmp_path / "listing"
    assert offboard("replicate", "--seed", "7", "--duration", "1", "--out", seeded).returncode == 0
    assert offboard("replicate", "--duration", "1", "--no-figures", "--out", listed).returncode == 0
    u_seed = [float(r["tau2"]) for r in csv_rows(seeded / "trajectory.csv")]
    u_list = [float(r["tau2"]) for r in csv_rows(listed / "trajectory.csv")]
    assert len(u_seed) == len(u_list) and not np.allclose(u_seed, u_list, rtol=0.0, atol=1e-12)
    assert sorted(p.name for p in seeded.glob("fig*.png")) == FIGURE_NAMES


def test_replicate_config_v1_v2_read_the_weights_from_the_files(tmp_path) -> None:
    """``--config FILE --v1 A --v2 B``: the configured weights reproduce the file's own; negated ones differ."""
    v1, v2 = np.loadtxt(REPO / "configs" / "weights" / "v1.csv"), np.loadtxt(REPO / "configs" / "weights" / "v2.csv")
    np.savetxt(tmp_path / "v1.csv", -v1)
    np.savetxt(tmp_path / "v2.csv", -v2)
    cfg = DATA / "scenario.yaml"
    base, flipped = tmp_path / "base", tmp_path / "flipped"
    assert offboard("replicate", "--config", cfg, "--no-figures", "--out", base).returncode == 0
    proc = offboard("replicate", "--config", cfg, "--v1", tmp_path / "v1.csv", "--v2", tmp_path / "v2.csv",
                    "--no-figures", "--out", flipped)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((base / "metrics.json").read_text())
    assert m["config"] == str(cfg) and m["simulated_s"] == 3.0  # the file's 3 s, not the default 60 s
    u_base = [float(r["tau2"]) for r in csv_rows(base / "trajectory.csv")]
    u_flip = [float(r["tau2"]) for r in csv_rows(flipped / "trajectory.csv")]
    assert not np.allclose(u_base, u_flip, rtol=0.0, atol=1e-12)


# ------------------------------------------------------------------------------------------------- plot


def test_plot_redraws_the_figures_into_out(tmp_path) -> None:
    """``offboard plot DIR --out OUT`` on a replication."""
    assert offboard("replicate", "--duration", "1", "--no-figures", "--out", tmp_path / "rep").returncode == 0
    proc = offboard("plot", tmp_path / "rep", "--out", tmp_path / "figs")
    assert proc.returncode == 0, proc.stderr
    assert "replication" in proc.stdout
    assert sorted(p.name for p in (tmp_path / "figs").glob("*.png")) == [*FIGURE_NAMES, "plan_north_east.png"]
    assert not list((tmp_path / "rep").glob("*.png"))


def test_plot_of_an_attitude_flight_draws_the_attitude_and_thrust_it_sent_not_torques(tmp_path) -> None:
    """A flight log directory with metrics.json's ``output: attitude``: Figures 3-6 are the normalized thrust and
    the attitude sent (against the vehicle's); without its controller.csv, the law's torques labelled "computed by
    the law, not sent" (they differ from the same table drawn as a torque flight's)."""
    import matplotlib.image as mpimg

    from offboard.plots import paper_figures, read_sent, read_table

    f = fly(tmp_path, ["--arm"])
    assert f.run.returncode == 0, f.run.stdout + f.run.stderr
    proc = offboard("plot", f.log_dir, "--out", tmp_path / "figs")
    assert proc.returncode == 0 and "flight with attitude setpoints" in proc.stdout, proc.stdout + proc.stderr
    assert sorted(p.name for p in (tmp_path / "figs").glob("fig*.png")) == ATTITUDE_FIGURE_NAMES
    sent = read_sent(f.log_dir / "controller.csv")
    table = read_table(f.log_dir / "trajectory.csv")
    assert sent is not None and len(sent.t_s) == len(table) and sent.t_s[0] == 0.0
    assert np.all((sent.thrust > 0.0) & (sent.thrust < 1.0))
    # the vehicle follows the attitude sent: within a few degrees on a calm flight
    assert np.max(np.abs(sent.eta_setpoint_rad[:, 1:] - sent.eta_rad[:, 1:])) < np.radians(10.0)
    (tmp_path / "t").mkdir()
    (tmp_path / "a").mkdir()
    paper_figures(table, tmp_path / "t", output="torque")
    paper_figures(table, tmp_path / "a", output="attitude")  # no controller.csv: the law's torques, labelled
    labelled = mpimg.imread(tmp_path / "a" / "fig4_tau1.png")
    plain = mpimg.imread(tmp_path / "t" / "fig4_tau1.png")
    assert labelled.shape == plain.shape and not np.array_equal(labelled, plain)


# ------------------------------------------------------------------------------------------------- faults


def test_faults_quick_only_out_verbose(tmp_path) -> None:
    """``offboard faults --quick --only clean --out DIR -v``: one shortened flight, its logs, the service's lines."""
    proc = offboard("faults", "--quick", "--only", "clean", "--out", tmp_path, "-v", timeout_s=FLIGHT_TIMEOUT_S + 60)
    # whether the flight keeps its bounds is tests/reliability's business: status 0 (pass) or 1 (fail), a table
    assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr, proc.stdout + proc.stderr
    rows = [line for line in proc.stdout.splitlines() if line.startswith("| ") and "| scenario |" not in line
            and not line.startswith("|---")]
    assert len(rows) == 1 and rows[0].startswith("| clean |"), rows  # --only
    assert "[service1] OFFBOARD engaged" in proc.stdout  # -v
    log = tmp_path / "clean" / "service1" / "controller.csv"  # --out
    x_ref = [float(r["x_ref_m"]) for r in csv_rows(log)]
    # --quick: the leg is 0.15 x the paper's 20 m north (the full flight's, 0.3 x); a resume may re-base it a little
    assert math.isclose(max(x for x in x_ref if math.isfinite(x)), 3.0, abs_tol=0.5)
