"""The law follows a turning ψ_d: η̇_d = (ψ̇_d, θ̇_d, φ̇_d) is the time derivative of its η_d along the flow when the
reference's heading turns (the heading frame of the inverse kinematics turns with it).

The flow is the paper plant's, with its thrust direction turned by ψ as on a vehicle (the paper's plant keeps
eq. (5) in the world frame: it holds for ψ = 0 only, see docs/missions.md)."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.config import load_config
from offboard.control.law import MEMORY_SIZE, MODE_PAPER, OUTPUT_SIZE, evaluate, state_size
from offboard.dynamics.paper_plant import plant_derivative

YAW0_RAD, YAW_RATE_RAD_S = 0.3, 0.7


def _row(t: float) -> np.ndarray:
    """A reference row (position, velocity, acceleration, jerk, ψ_d, ψ̇_d): a smooth climbing curve, turning."""
    p = np.array([np.sin(0.5 * t), 0.1 * t**3 / 3.0, 0.2 * t])
    v = np.array([0.5 * np.cos(0.5 * t), 0.1 * t**2, 0.2])
    a = np.array([-0.25 * np.sin(0.5 * t), 0.2 * t, 0.0])
    j = np.array([-0.125 * np.cos(0.5 * t), 0.2, 0.0])
    return np.concatenate([p, v, a, j, [YAW0_RAD + YAW_RATE_RAD_S * t, YAW_RATE_RAD_S]])


@pytest.mark.parametrize("t_s", [1.0, 4.0])
def test_desired_angle_rates_are_the_derivative_of_the_desired_angles_with_a_turning_yaw(t_s: float) -> None:
    cfg = load_config()
    law = cfg.law._replace(mode=MODE_PAPER, gain1=0 * cfg.law.gain1, gain2=0 * cfg.law.gain2)
    plant = cfg.plant._replace(uncertainty_xyz_gain=0.0, uncertainty_eta_gain=0.0)
    n = state_size(law.v1.shape[1])

    def law_at(t: float, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out, z_dot, row = np.empty(OUTPUT_SIZE), np.empty(n), _row(t)
        assert evaluate(t, x, row, row[12], z, np.zeros(MEMORY_SIZE), law, out, z_dot, True) == 0
        return out, z_dot

    x = np.zeros(12)
    x[0:6] = _row(t_s)[0:6] + np.array([0.3, -0.2, 0.1, 0.1, 0.05, -0.02])
    x[6:9] = [_row(t_s)[12] - 0.1, 0.05, -0.04]
    z = np.zeros(n)
    out, z_dot = law_at(t_s, x, z)
    x_dot = plant_derivative(x, out[0], out[1:4], plant)
    psi, th, phi = x[6:9]
    heading = np.array([-np.sin(th), np.cos(th) * np.sin(phi)])  # eq. (5) in the heading frame
    c, s = np.cos(psi), np.sin(psi)
    x_dot[3:6] = out[0] / law.mass_kg * np.array([c * heading[0] - s * heading[1], s * heading[0] + c * heading[1],
                                                  np.cos(th) * np.cos(phi)]) - [0.0, 0.0, law.gravity_m_s2]
    h = 1e-6
    plus = law_at(t_s + h, x + h * x_dot, z + h * z_dot)[0][4:7]
    minus = law_at(t_s - h, x - h * x_dot, z - h * z_dot)[0][4:7]
    rate_fd = (plus - minus) / (2 * h)
    np.testing.assert_allclose(out[24:27], rate_fd, rtol=1e-4, atol=1e-7)
    assert out[24] == pytest.approx(YAW_RATE_RAD_S)
