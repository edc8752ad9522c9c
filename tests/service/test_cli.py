"""``offboard run`` / ``offboard demo`` registration and their one-line errors."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from offboard.cli import build_parser, main


def test_run_and_demo_are_registered() -> None:
    args = build_parser().parse_args(["run", "--tcp", "127.0.0.1:5760", "--arm", "--output", "torque"])
    assert args.tcp == "127.0.0.1:5760" and args.arm and args.output == "torque" and callable(args.handler)
    assert callable(build_parser().parse_args(["demo", "--out", "x"]).handler)


@pytest.mark.parametrize(("argv", "expected"), [
    (["--udp", "nope"], "expected HOST:PORT"),
    (["--serial", "/nonexistent/tty:57600"], "cannot open /nonexistent/tty"),
    (["--rate", "-5"], "--rate must be > 0"),
])
def test_run_bad_input_is_one_line_exit_2(argv, expected, tmp_path: Path, capsys) -> None:
    assert main(["run", *argv, "--log-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and "\n" not in err


def test_run_on_a_busy_port_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        assert main(["run", "--udp", f"127.0.0.1:{s.getsockname()[1]}", "--log-dir", str(tmp_path)]) == 2
    assert "cannot bind" in capsys.readouterr().err


def test_run_with_a_bad_config_key_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    (tmp_path / "s.yaml").write_text("safety:\n  max_tilt: 30\n")
    assert main(["run", "--config", str(tmp_path / "s.yaml"), "--log-dir", str(tmp_path)]) == 2
    assert "safety.max_tilt: unknown key" in capsys.readouterr().err
