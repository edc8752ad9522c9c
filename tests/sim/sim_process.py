"""``offboard sim`` (the installed console script) in a subprocess, for tests that fly it with stock clients.

The emulator sends to the client's port from its own free local port on loopback, without a ground station link
unless asked; its output (with ``-v``: every STATUSTEXT it sends) goes to a log file the test can read. The process
is ended by its pid (SIGTERM, then SIGKILL) when the ``with`` block ends, whatever happens in it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from .conftest import free_udp_port

READY_TEXT = "Ctrl-C stops"  # the line `offboard sim` prints once its link is open
START_TIMEOUT_S = 180.0  # it compiles its kernels first when the cache is cold (1-2.5 min on a 2-core machine)


def offboard_executable() -> Path:
    """The ``offboard`` console script of the interpreter running the tests."""
    exe = Path(sys.executable).with_name("offboard")
    if not exe.exists():
        raise FileNotFoundError(f"{exe}: the project is not installed in this interpreter's environment")
    return exe


class SimProcess:
    """A running ``offboard sim``: its ``proc``, ``log_path`` and the ports it uses."""

    def __init__(self, proc: subprocess.Popen[bytes], log_path: Path, local_port: int) -> None:
        self.proc = proc
        self.log_path = log_path
        self.local_port = local_port

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")

    def status_texts(self) -> list[str]:
        """The STATUSTEXTs the emulator logged (``-v``), in order."""
        marker = "sim_bridge: STATUSTEXT "
        return [line.split(marker, 1)[1].strip() for line in self.output().splitlines() if marker in line]


@contextlib.contextmanager
def offboard_sim(client_port: int, log_path: Path, *extra: str, speed: float = 1.0) -> Iterator[SimProcess]:
    """``offboard sim --udp-out 127.0.0.1:CLIENT_PORT --udp-in 127.0.0.1:FREE --no-gcs --speed SPEED -v EXTRA...``."""
    local_port = free_udp_port()
    args = [str(offboard_executable()), "sim", "--udp-out", f"127.0.0.1:{client_port}", "--udp-in",
            f"127.0.0.1:{local_port}", "--speed", f"{speed:g}", "-v", *extra]
    if "--gcs-udp-out" not in extra:
        args.append("--no-gcs")
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
    sim = SimProcess(proc, log_path, local_port)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while READY_TEXT not in sim.output():
            if proc.poll() is not None:
                raise RuntimeError(f"offboard sim exited with {proc.returncode}:\n{sim.output()[-2000:]}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"offboard sim did not start in {START_TIMEOUT_S:g} s:\n{sim.output()[-2000:]}")
            time.sleep(0.1)
        yield sim
    finally:
        stop_by_pid(proc)


def stop_by_pid(proc: subprocess.Popen[bytes], timeout_s: float = 15.0) -> None:
    """End ``proc`` by its pid: SIGTERM, then SIGKILL if it has not exited within ``timeout_s``."""
    if proc.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=timeout_s)
