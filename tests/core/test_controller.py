"""The controller class as a user calls it from their own loop."""

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink.quaternion import QuaternionBase

from offboard.control.controller import (
    DegenerateDemandError,
    NeuroAdaptiveBackstepping,
    NonFiniteError,
    check_flyable,
)
from offboard.control.trajectory import MinimumJerk, hover
from offboard.control.types import VehicleState
from offboard.dynamics.paper_plant import plant_derivative_held_input
from offboard.dynamics.rk4 import rk4_step
from offboard.simulation import run_replication


def test_first_update_at_rest_commands_hover_thrust_and_level_attitude(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping.from_config(paper_cfg)
    cmd = ctrl.update(0.0, VehicleState.from_array(np.zeros(12)))
    assert cmd.thrust_n == pytest.approx(9.81)
    np.testing.assert_allclose(cmd.q_ned_frd, [1, 0, 0, 0], atol=1e-12)
    assert cmd.tau_body_frd_nm.shape == (3,) and cmd.r1.shape == (3,)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_attitude_setpoint_thrust_axis_points_along_the_desired_force_for_any_yaw(paper_cfg, yaw):
    ctrl = NeuroAdaptiveBackstepping(paper_cfg.law, hover([1.0, -2.0, 3.0], yaw_rad=yaw))
    x = np.zeros(12)
    x[3:6] = [0.5, -0.3, 0.2]
    cmd = ctrl.update(0.0, x)
    f_paper = cmd.force_desired_n
    thrust_axis_ned = -QuaternionBase(list(cmd.q_ned_frd)).dcm[:, 2]  # -z_frd in NED, by pymavlink
    thrust_axis_up = thrust_axis_ned * np.array([1.0, 1.0, -1.0])  # north, east, up
    np.testing.assert_allclose(thrust_axis_up * cmd.thrust_n, f_paper, atol=1e-9)
    assert cmd.eta_desired_rad[0] == pytest.approx(yaw)
    assert QuaternionBase(list(cmd.q_ned_frd)).euler[2] == pytest.approx(yaw, abs=0.2)  # heading about ψ_d


def test_online_controller_flies_the_paper_plant_like_the_offline_paper_replication(paper_cfg):
    """A user loop: sample at 100 Hz, hold the command over the step (ZOH), integrate the plant with RK4."""
    cfg = paper_cfg.with_mode("paper").with_timing(duration_s=20.0)
    offline = run_replication(cfg)
    ctrl = NeuroAdaptiveBackstepping.from_config(cfg)
    x = cfg.initial_state.copy()
    dt = cfg.dt_s
    worst = 0.0
    for k in range(int(round(cfg.duration_s / dt))):
        cmd = ctrl.update(k * dt, x)
        x = rk4_step(plant_derivative_held_input, k * dt, x, dt, (cfg.plant, cmd.thrust_n, cmd.tau_generalized_nm))
        worst = max(worst, np.abs(x[0:3] - offline.state[k + 1, 0:3]).max())
    assert worst < 1e-3
    assert ctrl.weights[0].shape == (10, 3) and np.abs(ctrl.weights[0]).max() > 0.0


def test_frozen_learning_keeps_the_weights(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping.from_config(paper_cfg)
    x = np.zeros(12)
    x[0] = 0.3
    ctrl.update(0.0, x)
    ctrl.update(0.01, x)
    w_before = ctrl.weights[0]
    ctrl.freeze_learning = True
    ctrl.update(0.02, x)
    ctrl.update(0.03, x)
    np.testing.assert_array_equal(ctrl.weights[0], w_before)


def test_nan_state_raises_and_leaves_the_controller_untouched(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping.from_config(paper_cfg)
    ctrl.update(0.0, np.zeros(12))
    ctrl.update(0.01, np.zeros(12))
    w = ctrl.weights
    bad = np.zeros(12)
    bad[7] = np.nan
    with pytest.raises(NonFiniteError, match="non-finite state"):
        ctrl.update(0.02, bad)
    np.testing.assert_array_equal(ctrl.weights[1], w[1])
    assert np.isfinite(ctrl.update(0.02, np.zeros(12)).thrust_n)


def test_demand_without_upward_force_raises_a_clear_error(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping(paper_cfg.law, hover([0.0, 0.0, -100.0]))  # 100 m below: pull down hard
    with pytest.raises(DegenerateDemandError, match="no upward component"):
        ctrl.update(0.0, np.zeros(12))


def test_time_going_backwards_is_an_error(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping.from_config(paper_cfg)
    ctrl.update(1.0, np.zeros(12))
    with pytest.raises(ValueError, match="time went backwards"):
        ctrl.update(0.5, np.zeros(12))


def test_weight_bound_projects_the_weights(paper_cfg):
    law = paper_cfg.law._replace(weight_norm_max=1e-4, gain1=1000 * paper_cfg.law.gain1)
    ctrl = NeuroAdaptiveBackstepping(law, MinimumJerk([0, 0, 0], [5, 0, 0], 0.0, 1.0))
    x = np.zeros(12)
    for k in range(50):
        ctrl.update(k * 0.01, x)
    assert np.linalg.norm(ctrl.weights[0]) <= 1e-4 * (1 + 1e-9)


def test_restart_keeps_the_weights_and_forgets_clock_and_integrals(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping.from_config(paper_cfg)
    x = np.zeros(12)
    x[0] = 0.2
    for k in range(5):
        ctrl.update(10.0 + 0.01 * k, x)
    w = ctrl.weights
    assert np.abs(w[0]).max() > 0.0 and np.abs(ctrl.integrals[0]).max() > 0.0
    ctrl.restart()
    np.testing.assert_array_equal(ctrl.weights[0], w[0])
    assert not ctrl.integrals[0].any()
    ctrl.update(3.0, x)  # an earlier time is fine after a restart: the clock starts again
    ctrl.reset()
    assert not ctrl.weights[0].any()


def _paper_attitude(eta) -> QuaternionBase:
    """``Rz(ψ) Rx(φ) Ry(θ)`` composed from pymavlink's single-axis quaternions (eq. (5) at ψ = 0)."""
    psi, theta, phi = eta
    return (QuaternionBase([0.0, 0.0, psi]) * QuaternionBase([phi, 0.0, 0.0])) * QuaternionBase([0.0, theta, 0.0])


def test_desired_body_rates_are_the_rotation_rate_of_the_desired_attitude(paper_cfg):
    """``ω_d×`` = ``R_dᵀ dR_d/dt`` along ``η_d + t η̇_d``, the attitude built with pymavlink (central differences);
    and the setpoint quaternion is that attitude."""
    ctrl = NeuroAdaptiveBackstepping.from_config(paper_cfg)
    x = np.zeros(12)
    x[3:6] = [0.4, -0.2, 0.1]
    x[9:12] = [0.0, 0.05, -0.02]
    cmd = ctrl.update(0.0, x)
    eta_d, eta_d_rate = cmd.eta_desired_rad, cmd.eta_rate_desired_rad_s
    assert np.abs(eta_d_rate[1:]).max() > 1e-3  # the move makes theta_d, phi_d change
    q_d = np.asarray(_paper_attitude(eta_d).q, float)
    assert np.allclose(cmd.q_ned_frd, q_d, atol=1e-12) or np.allclose(cmd.q_ned_frd, -q_d, atol=1e-12)
    h = 1e-6
    R = _paper_attitude(eta_d).dcm
    W = R.T @ (_paper_attitude(eta_d + h * eta_d_rate).dcm - _paper_attitude(eta_d - h * eta_d_rate).dcm) / (2 * h)
    np.testing.assert_allclose(cmd.body_rates_desired_frd_rad_s, [W[2, 1], W[0, 2], W[1, 0]], atol=1e-9)


@pytest.mark.parametrize("yaw", [1.2, -0.1, 3.14])
def test_check_flyable_refuses_faithful_mode_with_a_desired_yaw(paper_cfg, yaw):
    law = paper_cfg.with_mode("faithful").law
    one_line = r"^faithful mode ignores the desired yaw [^\n]*: fly with mode paper or yaw_rad: 0$"
    with pytest.raises(ValueError, match=one_line):
        check_flyable(law, hover(np.zeros(3), yaw_rad=yaw))


def test_check_flyable_accepts_paper_mode_at_any_yaw_and_faithful_mode_facing_north(paper_cfg):
    check_flyable(paper_cfg.with_mode("paper").law, hover(np.zeros(3), yaw_rad=1.2))
    check_flyable(paper_cfg.with_mode("faithful").law, hover(np.zeros(3), yaw_rad=0.0))
    check_flyable(paper_cfg.with_mode("faithful").law, paper_cfg.reference)


def test_from_config_takes_any_object_with_law_reference_and_with_mode(paper_cfg):
    faithful = SimpleNamespace(law=paper_cfg.with_mode("faithful").law, reference=paper_cfg.reference)
    duck = SimpleNamespace(law=paper_cfg.law, reference=paper_cfg.reference, with_mode=lambda mode: faithful)
    assert NeuroAdaptiveBackstepping.from_config(duck).mode == "paper"
    assert NeuroAdaptiveBackstepping.from_config(duck, "faithful").mode == "faithful"
    assert NeuroAdaptiveBackstepping.from_config(paper_cfg, "faithful").mode == "faithful"


@pytest.mark.parametrize("cfg", [SimpleNamespace(law=None, reference=None), "configs/paper.yaml", 3])
def test_from_config_rejects_what_is_not_a_scenario_config(cfg):
    with pytest.raises(TypeError, match="from_config expects a ScenarioConfig"):
        NeuroAdaptiveBackstepping.from_config(cfg)


def test_the_control_package_imports_neither_config_nor_service_nor_replication_nor_the_emulator():
    """Every module of offboard.control, imported and used in a fresh interpreter, leaves those packages unloaded."""
    code = (
        "import importlib, math, pkgutil, sys\n"
        "from types import SimpleNamespace\n"
        "import numpy as np\n"
        "import offboard.control as c\n"
        "names = [m.name for m in pkgutil.walk_packages(c.__path__, 'offboard.control.')]\n"
        "assert len(names) >= 5, names\n"
        "for name in names:\n"
        "    importlib.import_module(name)\n"
        "from offboard.control.controller import NeuroAdaptiveBackstepping\n"
        "from offboard.control.law import LawParams\n"
        "from offboard.control.trajectory import hover\n"
        "I, L = np.eye(3), 2\n"
        "law = LawParams(1.0, 9.81, I, I, 15 * I, 15 * I, 5 * I, 5 * I, 0.02 * np.eye(L), 0.02 * np.eye(L), 0.01,\n"
        "                np.zeros((12, L)), np.zeros((9, L)), 1, 0, 200.0, 1.0, 1e-6, math.inf)\n"
        "ctrl = NeuroAdaptiveBackstepping.from_config(SimpleNamespace(law=law, reference=hover(np.zeros(3))))\n"
        "assert abs(ctrl.update(0.0, np.zeros(12)).thrust_n - 9.81) < 1e-12\n"
        "bad = sorted(m for m in sys.modules if m == 'sim_bridge' or m.startswith('sim_bridge.') or m in\n"
        "             ('offboard.config', 'offboard.service', 'offboard.replicate'))\n"
        "print(len(names), bad)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split(" ", 1)[1].strip() == "[]"
