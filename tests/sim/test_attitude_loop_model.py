"""``offboard.vehicles.attitude_loop``, the linear model of the vehicle's PX4 attitude and rate loops that
``offboard check`` flies the attitude output through, steps like the emulator's own loops."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav
from scipy.linalg import expm

from offboard import frames
from offboard.configtools import REPO_ROOT
from offboard.vehicles import attitude_loop, load_vehicle_file
from sim_bridge.vehicle import Vehicle

from .conftest import attitude_sp, command, run

STEP_RAD = 0.05


def _model_step(a: np.ndarray, b: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    n = a.shape[0]
    out = np.empty(t_s.shape[0])
    for i, t in enumerate(t_s):
        m = np.zeros((n + 1, n + 1))
        m[:n, :n], m[:n, n] = a * t, b * t
        out[i] = expm(m)[0, n]  # the angle after t of a unit step from rest
    return out


def _flown_step(name: str, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """The emulator's roll (axis 0) or pitch (1) after a STEP_RAD attitude step in hover, per vehicle step."""
    cfg = load_vehicle_file(REPO_ROOT / "configs" / "vehicles" / f"{name}.yaml")
    v = Vehicle(cfg)
    run(v, 1.2)
    hover = float(v.params["MPC_THR_HOVER"])
    command(v, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    attitude_sp(v, hover + 0.1)
    command(v, mav.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    run(v, 1.0, lambda: attitude_sp(v, hover + 0.1))
    run(v, 1.0, lambda: attitude_sp(v, hover))
    assert -v.true_state().position_ned_m[2] > 0.3  # in the air, off the ground's contact
    angles = [0.0, 0.0]
    angles[axis] = STEP_RAD
    q = frames.quat_from_euler_zyx(angles[0], angles[1], 0.0)
    t, out = [], []
    for k in range(100):
        attitude_sp(v, hover, q)
        v.step()
        t.append((k + 1) * v.dt_s)
        out.append(frames.euler_zyx_from_quat(v.true_state().q_ned_frd)[axis] / STEP_RAD)
    return np.array(t), np.array(out)


@pytest.mark.parametrize("name", ["x500_2kg", "micro_30g"])
@pytest.mark.parametrize("axis", [0, 1])
def test_the_px4_cascade_model_steps_like_the_emulators_attitude_loop(name, axis):
    t, flown = _flown_step(name, axis)
    model = attitude_loop(load_vehicle_file(REPO_ROOT / "configs" / "vehicles" / f"{name}.yaml"))
    assert model is not None
    a, b = model.channels[axis]
    predicted = _model_step(a, b, t)

    def when(curve: np.ndarray, level: float) -> float:
        return float(t[int(np.argmax(curve >= level))])

    for level in (0.1, 0.5, 0.9):
        print(f"{name} axis {axis}: {level:.0%} at {when(flown, level) * 1000:.0f} ms flown, "
              f"{when(predicted, level) * 1000:.0f} ms modelled")
        assert when(predicted, level) == pytest.approx(when(flown, level), abs=0.012)
    assert np.max(np.abs(predicted - flown)) < 0.1  # measured 0.0x


def test_a_vehicle_without_a_mixer_has_no_cascade_model():
    assert attitude_loop(load_vehicle_file(REPO_ROOT / "configs" / "vehicles" / "paper.yaml")) is None
