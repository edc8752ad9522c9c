"""The README's library example runs as written (with a state of the caller's own) and gives a hover setpoint."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[2] / "README.md"


def test_the_readme_library_example_runs_and_commands_hover_thrust_at_the_figure_eights_start(
        monkeypatch: pytest.MonkeyPatch) -> None:
    text = README.read_text()
    section = text[text.index("## The controller as a library"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(README.parent)
    # the vehicle hovers, level, at the figure-eight's start (2.5 m up, NED)
    scope = {"t_s": 0.0, "p_ned_m": np.array([0.0, 0.0, -2.5]), "v_ned_m_s": np.zeros(3),
             "q_ned_frd": np.array([1.0, 0.0, 0.0, 0.0]), "omega_frd_rad_s": np.zeros(3)}
    exec(compile(code, str(README), "exec"), scope)
    mass_kg = scope["ctrl"].law.mass_kg
    assert scope["thrust_n"] == pytest.approx(mass_kg * 9.81, rel=1e-3)
    assert np.allclose(scope["q_sp_ned_frd"], [1.0, 0.0, 0.0, 0.0], atol=1e-3)
