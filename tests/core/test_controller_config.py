"""The ``controller:`` section for a library user: alone it builds the law; zero K_i and F switch those terms off
(and the law runs); ``output_gains`` chooses the position gains by output; axis orders as documented."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.config import load_config, load_controller_config
from offboard.configtools import ConfigError
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.control.types import VehicleState
from offboard.dynamics.paper_plant import plant_derivative
from offboard.references import MinimumJerk, hover
from tests.core.test_check import PAPER_YAML, write_config


def test_a_controller_section_alone_builds_the_law(tmp_path):
    path = write_config(tmp_path, {}, only_controller=True)
    scenario = load_config(path)  # a scenario too: the plant the controller is told, the paper's trajectory
    assert scenario.plant.mass_kg == scenario.law.mass_kg
    np.testing.assert_array_equal(scenario.plant.sigma_kg_m2, scenario.controller.sigma_kg_m2)
    assert scenario.reference.tf_s == load_config(PAPER_YAML).reference.tf_s
    ctrl = load_controller_config(path)
    law = NeuroAdaptiveBackstepping(ctrl.law, hover(np.zeros(3)))
    cmd = law.update(0.0, VehicleState(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)))
    assert cmd.thrust_n == pytest.approx(9.81)
    assert ctrl.switched_off == ()


def _fly_paper_plant(law_params, duration_s=20.0, dt_s=0.01):
    """The law at 100 Hz on the paper plant (no uncertainty), zero-order hold, RK4; returns (controller, errors)."""
    plant = load_config(PAPER_YAML).plant._replace(uncertainty_xyz_gain=0.0, uncertainty_eta_gain=0.0)
    law = NeuroAdaptiveBackstepping(law_params, MinimumJerk([0.0, 0.0, 0.0], [2.0, 1.0, 1.0], 0.0, 10.0))
    x = np.zeros(12)
    errors = []
    for i in range(int(round(duration_s / dt_s))):
        cmd = law.update(i * dt_s, x)
        errors.append(np.linalg.norm(cmd.position_error_m))
        u, tau = cmd.thrust_n, cmd.tau_generalized_nm
        k1 = plant_derivative(x, u, tau, plant)
        k2 = plant_derivative(x + 0.5 * dt_s * k1, u, tau, plant)
        k3 = plant_derivative(x + 0.5 * dt_s * k2, u, tau, plant)
        k4 = plant_derivative(x + dt_s * k3, u, tau, plant)
        x = x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return law, np.array(errors)


def test_zero_integral_and_learning_gains_switch_them_off_and_the_law_still_flies(tmp_path):
    ctrl = load_controller_config(write_config(tmp_path, {"K_i1": 0, "K_i2": 0, "F1": 0, "F2": 0}))
    assert [line.split(":")[0] for line in ctrl.switched_off] == ["K_i1 = 0", "K_i2 = 0", "F1 = 0", "F2 = 0"]
    assert "no integral of r1" in ctrl.switched_off[0] and "network 1 does not learn" in ctrl.switched_off[2]
    law, errors = _fly_paper_plant(ctrl.law)
    w1, w2 = law.weights
    assert not w1.any() and not w2.any()  # the networks never moved
    # and the move was tracked (measured: 1.16 mm at most, 6 µm at the end)
    assert np.all(np.isfinite(errors)) and errors.max() < 4e-3 and errors[-1] < 2e-5


def test_a_singular_integral_gain_says_which_directions_are_off(tmp_path):
    ctrl = load_controller_config(write_config(tmp_path, {"K_i1": [5.0, 5.0, 0.0]}))
    assert ctrl.switched_off == ("K_i1 is singular (zero along some directions): along those, no integral of r1: a "
                                 "steady force the law does not model (wind, a mass error) leaves a position error",)


def test_negative_integral_gain_is_refused_naming_the_key(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_controller_config(write_config(tmp_path, {"F2": -0.01}))
    assert str(info.value).endswith("controller.F2: must be symmetric positive semidefinite (0 turns it off)")


def test_output_gains_choose_the_position_gains_by_the_output_asked_for(tmp_path):
    path = write_config(tmp_path, {"output_gains": {"attitude": {"K_r1": 3.0, "K_i1": 0.5}}})
    base = load_controller_config(path)
    attitude = load_controller_config(path, output="attitude")
    torque = load_controller_config(path, output="torque")
    np.testing.assert_array_equal(base.law.k_r1, 15 * np.eye(3))
    np.testing.assert_array_equal(torque.law.k_r1, 15 * np.eye(3))
    np.testing.assert_array_equal(attitude.law.k_r1, 3 * np.eye(3))
    np.testing.assert_array_equal(attitude.law.k_i1, 0.5 * np.eye(3))
    np.testing.assert_array_equal(attitude.law.lambda1, base.law.lambda1)  # not given: the section's own
    assert (attitude.output, torque.output, base.output) == ("attitude", "torque", None)
    np.testing.assert_array_equal(load_config(path, output="attitude").law.k_r1, 3 * np.eye(3))


@pytest.mark.parametrize("gains, message", [
    ({"hover": {"K_r1": 3.0}}, "controller.output_gains.hover: unknown key"),
    ({"attitude": {"K_r2": 3.0}}, "controller.output_gains.attitude.K_r2: unknown key"),
    ({"attitude": {"Lambda1": 20.0}}, "controller.output_gains.attitude.K_r1: Theorem 1 needs K_r1 - m*Lambda1 > 0"),
])
def test_bad_output_gains_are_named(tmp_path, gains, message):
    with pytest.raises(ConfigError) as info:
        load_controller_config(write_config(tmp_path, {"output_gains": gains}))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_attitude_gains_are_in_angle_order_psi_theta_phi_which_is_body_z_y_x():
    ctrl = load_controller_config(PAPER_YAML)
    law_params = ctrl.law._replace(k_r2=np.diag([30.0, 20.0, 10.0]), gain1=0 * ctrl.law.gain1,
                                   gain2=0 * ctrl.law.gain2)
    law = NeuroAdaptiveBackstepping(law_params, hover(np.zeros(3)))
    # a yaw error only: psi = 0.1 rad, desired 0
    cmd = law.update(0.0, VehicleState(np.zeros(3), np.zeros(3), np.array([0.1, 0.0, 0.0]), np.zeros(3)))
    tau = cmd.tau_generalized_nm
    assert tau[0] == pytest.approx(-30.0 * 1.0 * 0.1) and tau[1] == 0.0 and tau[2] == 0.0  # K_r2[0] Lambda2 e_psi
    body = cmd.tau_body_frd_nm
    assert abs(body[2]) == pytest.approx(3.0) and abs(body[0]) < 1e-12 and abs(body[1]) < 1e-12  # about FRD z
