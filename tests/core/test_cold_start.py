"""Cold start: what ``offboard --help``/``--version`` import, where Numba's cache goes, the warm-up's one line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from offboard import __version__
from offboard.cli import build_parser

OFFBOARD = Path(sys.executable).with_name("offboard")
ROOT = Path(__file__).resolve().parents[2]


def _env(tmp_path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "OFFBOARD_NO_JIT",
                                                          "NUMBA_DISABLE_JIT")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    return env


def _imported(stderr: str) -> set[str]:
    """Top-level package names in ``python -X importtime``'s report."""
    out = set()
    for line in stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            out.add(line.rsplit("|", 1)[1].strip().split(".")[0])
    return out


def test_help_and_version_import_neither_numba_nor_numpy(tmp_path: Path) -> None:
    for flag, expected in (("--help", "replicate"), ("--version", f"offboard {__version__}")):
        proc = subprocess.run([sys.executable, "-X", "importtime", str(OFFBOARD), flag], capture_output=True,
                              text=True, timeout=60, env=_env(tmp_path), cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-500:]
        assert expected in proc.stdout
        imported = _imported(proc.stderr)
        assert "offboard" in imported  # the report is there at all
        assert not imported & {"numba", "numpy", "sim_bridge", "pymavlink"}, flag


def test_top_level_listing_is_what_the_subcommands_register() -> None:
    def listing(parser) -> list[tuple[str, str]]:
        sub = next(a for a in parser._actions if a.dest == "command")
        return [(a.dest, a.help) for a in sub._choices_actions]

    assert sorted(listing(build_parser(listing_only=True))) == sorted(listing(build_parser()))


def test_a_subcommand_is_parsed_with_its_own_options_when_only_its_module_is_loaded() -> None:
    args = build_parser("run").parse_args(["run", "--tcp", "127.0.0.1:5760", "--arm"])
    assert callable(args.handler) and args.arm


def test_cache_dir_is_the_source_keyed_one_when_numba_is_imported_first(tmp_path: Path) -> None:
    code = (
        "import numba\n"  # numba first: NUMBA_CACHE_DIR is not set when it reads its configuration
        "import numpy as np\n"
        "from offboard import _jit\n"
        "from offboard.mat3 import mv\n"
        "mv(np.eye(3), np.ones(3))\n"
        "print(numba.core.config.CACHE_DIR)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env=_env(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    cache = Path(proc.stdout.strip().splitlines()[-1])
    assert cache.parent == tmp_path / "xdg" / "offboard" / "numba"
    assert list(cache.rglob("*mv*.nbi")), "the compiled kernel is not in the source-keyed cache"


def test_warm_up_says_it_compiles_only_the_first_time(tmp_path: Path) -> None:
    code = (
        "from offboard._jit import warm_up\n"
        "ran = []\n"
        "print(warm_up(lambda: ran.append(1), 'probe', lambda text: print('SAY', text)))\n"
        "print(warm_up(lambda: ran.append(1), 'probe', lambda text: print('SAY', text)))\n"
        "print(len(ran))\n"
    )
    env = _env(tmp_path)
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.splitlines() == ["SAY compiling control kernels (first run only) …", "True", "False", "2"]
    assert (tmp_path / "cache" / "warm-probe").is_file()


@pytest.mark.parametrize(("controller", "output"), [("nab", "attitude"), ("nab", "torque"),
                                                   ("px4-position", "attitude")])
def test_a_flight_compiles_no_kernel_after_the_service_and_the_emulator_have_warmed_up(controller: str,
                                                                                       output: str) -> None:
    """``offboard run``'s service (``build_service``) and the emulator (``Emulator.start``) compile every kernel
    they fly with before the emulator's clock starts: in a fresh process, a lockstep flight adds no signature to
    any project kernel (on a cold cache each would have compiled mid-flight, stalling the loop for seconds)."""
    import json

    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "core" / "compiled_in_flight.py"), controller,
                           output], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["law_setpoints"] > 100, out  # the law flew the trajectory
    assert out["added"] == {}, f"compiled during the flight: {out['added']}"


def _until_the_run_line(env: dict[str, str], cwd: Path) -> list[str]:
    """``offboard run`` towards a UDP port that never answers, its output up to its ``offboard run: <link>``
    line (then it is stopped: no flight is needed)."""
    import socket

    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    proc = subprocess.Popen([str(OFFBOARD), "run", "--udp-out", f"127.0.0.1:{silent.getsockname()[1]}", "--config",
                             str(ROOT / "tests" / "cli" / "data" / "service.yaml"), "--log-dir", str(cwd / "logs")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=cwd)
    lines: list[str] = []
    try:
        assert proc.stdout is not None
        for _ in range(50):  # bounded: the run line comes within the first few lines
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line.rstrip("\n"))
            if line.startswith("offboard run: udpout"):
                break
    finally:
        proc.kill()
        proc.wait(timeout=60)
        silent.close()
    return lines


def _unwarmed_cache(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    """A copy of this process's kernel cache without its warm-up markers, and an environment that uses it."""
    import shutil

    from offboard import _jit

    cache = tmp_path / "cache"
    source = _jit.cache_dir()
    if source is not None and source.is_dir():
        shutil.copytree(source, cache, ignore=shutil.ignore_patterns("warm-*"))
    env = _env(tmp_path)
    env["NUMBA_CACHE_DIR"] = str(cache)
    return cache, env


def test_offboard_run_says_in_one_line_that_it_compiles_when_the_cache_is_cold(tmp_path: Path) -> None:
    """On a cache that was never warmed for the controller, ``offboard run`` says it compiles before anything else
    (the compiled kernels are copied from this process's cache, so it only has to load them); the next run,
    once the cache is warm, says nothing of it."""
    from offboard import _jit

    cache, env = _unwarmed_cache(tmp_path)
    first = _until_the_run_line(env, tmp_path)
    assert first[:1] == [_jit.COMPILING_LINE] and first[-1].startswith("offboard run: udpout"), first
    assert (cache / "warm-service-nab").is_file()
    second = _until_the_run_line(env, tmp_path)
    assert second[-1].startswith("offboard run: udpout") and _jit.COMPILING_LINE not in second, second


def test_the_services_warm_up_leaves_every_controller_warm_for_offboard_run(tmp_path: Path) -> None:
    """``python -m offboard.warm`` (``make run``/``make test``) warms the service with every controller, so that
    no later ``offboard run --controller ...`` says it compiles."""
    from offboard.control.names import CONTROLLERS

    cache, env = _unwarmed_cache(tmp_path)
    proc = subprocess.run([sys.executable, "-c", "from offboard.warm import service_kernels; service_kernels()"],
                          capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(p.name for p in cache.glob("warm-service-*")) == sorted(f"warm-service-{c}" for c in CONTROLLERS)
