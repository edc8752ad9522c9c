"""Bad input on the command line: one line on stderr naming the option or the key, exit status 2, no traceback.

Every case runs the installed console script in a subprocess and fails before any flight or simulation.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.cli.conftest import DATA, REPO, free_udp_port, key_file, offboard, one_line_error, service_config

BINARY = bytes(range(128, 256)) * 4  # not UTF-8


def _run(tmp_path: Path, *args: object) -> str:
    """``offboard run`` on a free loopback port with the test settings (nothing listens: it must fail first)."""
    return one_line_error(offboard("run", "--udp", f"127.0.0.1:{free_udp_port()}", "--log-dir", tmp_path / "logs",
                                   *args))


# -------------------------------------------------------------------------------------------- config files


@pytest.mark.parametrize("command", ["run", "sim", "replicate"])
def test_a_binary_config_file_is_refused_by_name(command: str, tmp_path: Path) -> None:
    bad = tmp_path / "binary.yaml"
    bad.write_bytes(BINARY)
    extra = ["--out", tmp_path] if command == "replicate" else ["--udp-in", "127.0.0.1:0"] if command == "sim" else []
    flag = "--vehicle" if command == "sim" else "--config"
    err = one_line_error(offboard(command, flag, bad, *extra))
    assert "binary.yaml" in err and "not a YAML text file" in err


def test_an_unknown_top_level_key_is_reported_although_a_required_key_is_missing(tmp_path: Path) -> None:
    text = (DATA / "scenario.yaml").read_text().replace("\ncontroller:", "\ncontroler:")
    (tmp_path / "typo.yaml").write_text(text.replace("../../../configs", str(REPO / "configs")))
    err = one_line_error(offboard("replicate", "--config", tmp_path / "typo.yaml", "--out", tmp_path))
    assert "controler: unknown key" in err and "did you mean controller" in err


def test_a_missing_key_names_the_unknown_key_that_looks_like_it(tmp_path: Path) -> None:
    text = (DATA / "scenario.yaml").read_text().replace("  duration_s:", "  duration:")
    (tmp_path / "typo.yaml").write_text(text.replace("../../../configs", str(REPO / "configs")))
    err = one_line_error(offboard("replicate", "--config", tmp_path / "typo.yaml", "--out", tmp_path))
    assert "simulation.duration_s: missing" in err and "unknown key here: duration" in err


# -------------------------------------------------------------------------------------------- replicate


@pytest.mark.parametrize(("args", "expected"), [
    (["--duration", "1e9"], "--duration: 1e+09 s at dt 0.01 s is 1e+11 steps; at most"),
    (["--duration", "inf"], "--duration must be finite and > 0"),
    (["--duration", "nan"], "--duration must be finite and > 0"),
    (["--duration", "-1"], "--duration must be finite and > 0"),
    (["--dt", "0"], "--dt must be finite and > 0"),
    (["--seed", "-1"], "--seed must be an integer in 0"),
    (["--dt", "7"], "--dt: must be at most a tenth of the trajectory's tf - t0 = 60 s"),
    (["--dt", "0.5", "--duration", "0.25"], "--dt: must not exceed the duration (0.25 s)"),
    (["--duration", "0.005"], "--duration: simulation.dt_s"),
    (["--seed", "3", "--v1", "a.csv", "--v2", "b.csv"], "--seed draws V1 and V2; it cannot be combined"),
    (["--v1", "a.csv"], "--v1 and --v2 go together"),
    (["--v1", "missing1.csv", "--v2", "missing2.csv"], "--v1: file not found"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_replicate_bad_option_is_one_line_naming_it(args: list[str], expected: str, tmp_path: Path) -> None:
    err = one_line_error(offboard("replicate", *args, "--no-figures", "--out", tmp_path))
    assert expected in err, err
    assert "paper.yaml: simulation" not in err.split(":", 2)[1]  # the option, not the file, comes first
    assert not (tmp_path / "trajectory.csv").exists()


def test_replicate_duration_limit_is_stated_in_steps_and_memory(tmp_path: Path) -> None:
    import dataclasses
    import re

    import numpy as np

    from offboard.config import load_config
    from offboard.simulation import run_replication

    err = one_line_error(offboard("replicate", "--duration", "1e9", "--out", tmp_path))
    found = re.search(r"at most (\d+) steps \(512 MiB of histories with 10 hidden units\)", err)
    assert found, err
    limit = int(found.group(1))
    # the limit is what 512 MiB of a replication's real histories hold (with room for the tables written beside)
    cfg = load_config(REPO / "configs" / "paper.yaml")
    result = run_replication(cfg)
    per_step = sum(getattr(result, f.name).nbytes for f in dataclasses.fields(result)
                   if isinstance(getattr(result, f.name), np.ndarray)) / len(cfg.time_grid())
    assert 0.5 * 2**29 <= limit * per_step <= 2**29, (limit, per_step)


# -------------------------------------------------------------------------------------------- run


@pytest.mark.parametrize(("args", "expected"), [
    (["--rate", "-5"], "--rate must be > 0"),
    (["--rate", "nan"], "--rate must be > 0 and finite"),
    (["--rate", "inf"], "--rate must be > 0 and finite"),
    (["--target-system", "300"], "--target-system must be a MAVLink system id, 1..255, got 300"),
    (["--target-system", "0"], "--target-system must be a MAVLink system id, 1..255, got 0"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_run_bad_option_is_one_line_naming_it(args: list[str], expected: str, tmp_path: Path) -> None:
    assert expected in _run(tmp_path, "--config", service_config(tmp_path), *args)


def test_run_controller_config_error_names_the_option(tmp_path: Path) -> None:
    err = _run(tmp_path, "--config", service_config(tmp_path), "--controller-config", tmp_path / "missing.yaml")
    assert err.startswith("offboard run: error: --controller-config: ") and "missing.yaml: file not found" in err


@pytest.mark.parametrize(("args", "expected"), [
    (["--udp", "nope"], "expected HOST:PORT"),
    (["--udp-out", "127.0.0.1"], "HOST:PORT"),
    (["--tcp", "127.0.0.1:99999"], "99999"),
    (["--serial", "/nonexistent/tty:57600"], "cannot open /nonexistent/tty"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_run_bad_link_is_one_line(args: list[str], expected: str, tmp_path: Path) -> None:
    err = one_line_error(offboard("run", *args, "--config", service_config(tmp_path), "--log-dir", tmp_path))
    assert expected in err


# -------------------------------------------------------------------------------------------- signing keys


def _key_cases(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    cases = {
        "missing": (tmp_path / "none.key", "signing key file not found"),
        "short": (key_file(tmp_path / "short.key", b"0123456789abcdef"), "the file has 16 bytes"),
        "malformed": (key_file(tmp_path / "bad.key", b"zz" * 32), "32 raw bytes or 64 hex digits"),
        "group-readable": (key_file(tmp_path / "group.key", mode=0o640), "chmod 600"),
        "world-readable": (key_file(tmp_path / "world.key", mode=0o604), "chmod 600"),
    }
    (tmp_path / "dir.key").mkdir()
    cases["directory"] = (tmp_path / "dir.key", "must be a regular file")
    return cases


@pytest.mark.parametrize("command", ["run", "sim"])
@pytest.mark.parametrize("case", ["missing", "short", "malformed", "group-readable", "world-readable", "directory"])
def test_bad_signing_key_file_is_one_line_naming_the_option(command: str, case: str, tmp_path: Path) -> None:
    path, expected = _key_cases(tmp_path)[case]
    if command == "run":
        err = _run(tmp_path, "--config", service_config(tmp_path), "--signing-key", path)
    else:
        err = one_line_error(offboard("sim", "--udp-in", "127.0.0.1:0", "--signing-key", path))
    assert "--signing-key" in err and expected in err, err
    assert "0123456789abcdef" not in err  # never the key itself


@pytest.mark.skipif(os.getuid() != 0, reason="giving a file to another user needs root")
@pytest.mark.parametrize("command", ["run", "sim"])
def test_signing_key_of_another_user_is_refused(command: str, tmp_path: Path) -> None:
    path = key_file(tmp_path / "theirs.key")
    os.chown(path, 12345, 12345)
    if command == "run":
        err = _run(tmp_path, "--config", service_config(tmp_path), "--signing-key", path)
    else:
        err = one_line_error(offboard("sim", "--udp-in", "127.0.0.1:0", "--signing-key", path))
    assert "--signing-key" in err and "belongs to another user" in err


# -------------------------------------------------------------------------------------------- sim


@pytest.mark.parametrize(("args", "expected"), [
    (["--duration", "nan"], "--duration must be > 0 and finite"),
    (["--duration", "-1"], "--duration must be > 0 and finite"),
    (["--speed", "0"], "--speed must be > 0"),
    (["--lockstep", "--speed", "2"], "--speed applies to --realtime only"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_sim_bad_option_is_one_line_naming_it(args: list[str], expected: str) -> None:
    assert expected in one_line_error(offboard("sim", "--udp-in", "127.0.0.1:0", *args))


# -------------------------------------------------------------------------------------------- plot


def test_plot_of_a_binary_file_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "fig.png").write_bytes(b"\x89PNG\r\n\x1a\n" + BINARY)
    assert "not a trajectory CSV (not text)" in one_line_error(offboard("plot", tmp_path / "fig.png"))


def test_plot_of_a_text_file_that_is_not_a_trajectory_is_one_line(tmp_path: Path) -> None:
    err = one_line_error(offboard("plot", REPO / "configs" / "paper.yaml", "--out", tmp_path))
    assert "not a trajectory CSV (missing columns" in err


def test_plot_of_a_run_without_samples_is_one_line(tmp_path: Path) -> None:
    from offboard.trajectory_table import TRAJECTORY_COLUMNS

    (tmp_path / "trajectory.csv").write_text(",".join(TRAJECTORY_COLUMNS) + "\n")
    assert "no samples" in one_line_error(offboard("plot", tmp_path))
    assert not list(tmp_path.glob("*.png"))


def test_plot_of_a_directory_without_a_trajectory_is_one_line(tmp_path: Path) -> None:
    assert "no trajectory.csv in" in one_line_error(offboard("plot", tmp_path))


@pytest.mark.parametrize("command", ["demo", "replicate", "faults"])
def test_out_onto_a_file_is_one_line_naming_it(command: str, tmp_path: Path) -> None:
    (tmp_path / "a_file").write_text("not a directory\n")
    err = one_line_error(offboard(command, "--out", tmp_path / "a_file"))
    assert "a_file: a file is where a directory must be" in err
