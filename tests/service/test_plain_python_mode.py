"""``OFFBOARD_NO_JIT=1``, the documented plain-Python mode: the kernels run uncompiled and must answer as compiled.

The fused step's tests (``test_hot_path.py``: frames byte for byte against the service's Python path, the fallback on
states it does not handle) run again in a fresh interpreter with compilation off. Under NumPy 2 the CRC of a frame
computed on ``uint8`` items overflowed there, every ODOMETRY went unanswered and ``offboard demo`` never completed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_the_fused_step_answers_byte_for_byte_in_plain_python() -> None:
    env = {**os.environ, "OFFBOARD_NO_JIT": "1"}
    tests = ["test_the_fused_step_sends_the_python_paths_frames_byte_for_byte",
             "test_the_fused_step_answers_an_odometry_at_rest", "test_a_frame_it_does_not_handle_falls_back_unchanged"]
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "tests/service/test_hot_path.py", "-k", " or ".join(tests)],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "3 passed" in proc.stdout, proc.stdout[-2000:]


def test_plain_python_mode_is_really_uncompiled() -> None:
    code = "from offboard._jit import JIT_ENABLED; from offboard.service import hot_path; " \
           "print(JIT_ENABLED, type(hot_path.finite_sum).__name__)"
    proc = subprocess.run([sys.executable, "-c", code], env={**os.environ, "OFFBOARD_NO_JIT": "1"},
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "function"]


def test_the_demo_flies_ground_to_ground_in_plain_python(tmp_path: Path) -> None:
    """``OFFBOARD_NO_JIT=1 offboard demo --no-figures``: the installed command completes, no callback error, and the
    flight is the compiled one's (1.6 cm true RMS from lift-off to touchdown)."""
    offboard = Path(sys.executable).with_name("offboard")
    env = {**os.environ, "OFFBOARD_NO_JIT": "1"}
    proc = subprocess.run([str(offboard), "demo", "--no-figures", "--out", str(tmp_path / "demo")], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=1200)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output[-3000:]
    assert "Traceback" not in output and "callback" not in output.lower(), output[-3000:]
    metrics = json.loads((tmp_path / "demo" / "metrics.json").read_text())
    assert metrics["ok"] and not metrics["armed_at_end"], metrics["message"]
    assert metrics["true"]["flight"]["rms_m"] < 0.05
