"""Plants of the emulator: the 6-DoF rigid body and the paper plant adapter."""

from __future__ import annotations

import numpy as np
import pytest

from offboard import frames
from offboard.dynamics import paper_plant, rigid_body
from offboard.dynamics.rk4 import rk4_step
from sim_bridge.plants import (
    NoisySensors,
    NominalModel,
    PaperPlant,
    RigidBodyPlant,
    SensorNoise,
    TrueState,
    VehicleLimits,
    WindModel,
)

G = 9.81


def no_drag_params(mass_kg: float = 1.5, tau_s: float = 0.0) -> rigid_body.RigidBodyParams:
    return rigid_body.RigidBodyParams(
        mass_kg, np.diag([0.03, 0.04, 0.05]), G, np.zeros(3), np.zeros(3), np.zeros(3), tau_s
    )


def make_rigid(
    params: rigid_body.RigidBodyParams,
    altitude_m: float = 100.0,
    wind: np.ndarray | None = None,
    gust_std: float = 0.0,
    seed: int = 0,
    ground: bool = False,
) -> RigidBodyPlant:
    limits = VehicleLimits(100.0, np.array([5.0, 5.0, 5.0]))
    nominal = NominalModel(params.mass_kg, params.inertia_kg_m2, G)
    wm = WindModel(np.zeros(3) if wind is None else wind, gust_std, 1.0, seed)
    return RigidBodyPlant(
        params,
        limits,
        nominal,
        wm,
        rigid_body.initial_state(np.array([0.0, 0.0, -altitude_m])),
        ground_contact=ground,
    )


def run(plant, seconds: float, thrust_n: float, torque=(0.0, 0.0, 0.0), h: float = 0.004) -> None:
    for _ in range(round(seconds / h)):
        plant.step(h, thrust_n, np.array(torque, float))


def test_rigid_body_hovers_at_weight_thrust():
    p = no_drag_params()
    plant = make_rigid(p)
    run(plant, 2.0, p.mass_kg * G)
    s = plant.true_state()
    np.testing.assert_allclose(s.position_ned_m, [0.0, 0.0, -100.0], atol=1e-9)
    np.testing.assert_allclose(s.specific_force_frd_m_s2, [0.0, 0.0, -G], atol=1e-9)


def test_rigid_body_free_fall_follows_gravity():
    plant = make_rigid(no_drag_params())
    run(plant, 1.0, 0.0)
    s = plant.true_state()
    assert s.velocity_ned_m_s[2] == pytest.approx(G, rel=1e-9)
    assert s.position_ned_m[2] == pytest.approx(-100.0 + 0.5 * G, rel=1e-9)
    np.testing.assert_allclose(s.specific_force_frd_m_s2, 0.0, atol=1e-9)


def test_rigid_body_roll_torque_gives_rate_over_inertia():
    p = no_drag_params()
    plant = make_rigid(p)
    run(plant, 0.5, p.mass_kg * G, torque=(0.06, 0.0, 0.0))
    assert plant.true_state().omega_frd_rad_s[0] == pytest.approx(0.06 / 0.03 * 0.5, rel=1e-6)


def test_rigid_body_motor_lag_reaches_63_percent_after_one_time_constant():
    p = no_drag_params(tau_s=0.05)
    plant = make_rigid(p)
    run(plant, 0.05, 20.0, h=0.001)
    assert plant.true_state().thrust_n == pytest.approx(20.0 * (1.0 - np.exp(-1.0)), rel=1e-4)


def test_rigid_body_quadratic_and_linear_drag_set_terminal_velocity():
    p = rigid_body.RigidBodyParams(
        1.0,
        np.diag([0.03, 0.03, 0.05]),
        G,
        np.array([0.0, 0.0, 0.5]),
        np.array([0.0, 0.0, 0.2]),
        np.zeros(3),
        0.0,
    )
    plant = make_rigid(p, altitude_m=5000.0)
    run(plant, 60.0, 0.0, h=0.01)
    v_term = (-0.5 + np.sqrt(0.25 + 4 * 0.2 * G)) / (2 * 0.2)  # m g = c_lin v + c_quad v²
    assert plant.true_state().velocity_ned_m_s[2] == pytest.approx(v_term, rel=1e-6)


def test_rigid_body_compiled_step_is_rk4_step_then_normalize_bit_for_bit():
    p = rigid_body.default_params()
    x = rigid_body.initial_state(np.array([1.0, -2.0, -30.0]), frames.quat_from_euler_zyx(0.3, -0.2, 1.1))
    x[3:6] = [2.0, -1.0, 0.5]
    x[10:13] = [0.4, -0.7, 0.2]
    x[13:17] = [12.0, 0.05, -0.03, 0.01]
    torque, wind = np.array([0.2, -0.1, 0.05]), np.array([3.0, -1.0, 0.2])
    for p_case in (p, p._replace(motor_time_constant_s=0.0)):
        expected = rigid_body.normalize_state(
            rk4_step(rigid_body.derivative_held_input, 0.0, x, 0.004, (p_case, 14.0, torque, wind)), 14.0, torque,
            p_case)
        got = rigid_body.rk4_step_held_input(x, 0.004, 14.0, torque, wind, p_case)
        np.testing.assert_array_equal(got, expected)
        assert not np.array_equal(got, x)


def test_rigid_body_plant_step_clips_commands_to_the_limits():
    p = no_drag_params(tau_s=0.0)
    plant = make_rigid(p, altitude_m=50.0)
    plant.step(0.004, 1e6, np.array([7.0, -7.0, np.inf]))
    s = plant.true_state()
    assert s.thrust_n == pytest.approx(plant.limits.max_thrust_n)
    np.testing.assert_array_equal(s.torque_frd_nm, [plant.limits.max_torque_nm[0], -plant.limits.max_torque_nm[1],
                                                    plant.limits.max_torque_nm[2]])


def test_rigid_body_drifts_with_constant_wind():
    p = rigid_body.RigidBodyParams(
        1.0, np.diag([0.03, 0.03, 0.05]), G, np.array([0.3, 0.3, 0.3]), np.zeros(3), np.zeros(3), 0.0
    )
    plant = make_rigid(p, wind=np.array([3.0, -2.0, 0.0]))
    run(plant, 40.0, p.mass_kg * G, h=0.01)
    np.testing.assert_allclose(plant.true_state().velocity_ned_m_s[:2], [3.0, -2.0], rtol=1e-3)


def test_rigid_body_gusts_are_seeded():
    p = rigid_body.default_params()
    a, b, c = (make_rigid(p, gust_std=1.0, seed=s) for s in (3, 3, 4))
    for plant in (a, b, c):
        run(plant, 1.0, p.mass_kg * G)
    np.testing.assert_array_equal(a.true_state().position_ned_m, b.true_state().position_ned_m)
    assert not np.allclose(a.true_state().position_ned_m, c.true_state().position_ned_m)


def test_rigid_body_torque_free_spin_conserves_angular_momentum_and_unit_quaternion():
    p = no_drag_params()
    x0 = rigid_body.initial_state(np.array([0.0, 0.0, -100.0]))
    x0[10:13] = [1.0, 2.0, 3.0]
    plant = make_rigid(p)
    plant.x = x0
    L0 = np.linalg.norm(p.inertia_kg_m2 @ x0[10:13])
    run(plant, 5.0, 0.0, h=0.001)
    s = plant.true_state()
    R = frames.rotation_from_quat(s.q_ned_frd)
    L_ned0 = p.inertia_kg_m2 @ x0[10:13]
    np.testing.assert_allclose(R @ (p.inertia_kg_m2 @ s.omega_frd_rad_s), L_ned0, rtol=1e-6, atol=1e-8)
    assert np.linalg.norm(p.inertia_kg_m2 @ s.omega_frd_rad_s) == pytest.approx(L0, rel=1e-7)
    assert np.linalg.norm(s.q_ned_frd) == pytest.approx(1.0, abs=1e-12)


def test_rigid_body_rests_on_its_gear_below_weight_and_climbs_above():
    p = no_drag_params()
    plant = make_rigid(p, altitude_m=0.0, ground=True)
    run(plant, 1.0, 0.9 * p.mass_kg * G, torque=(0.01, 0.0, 0.0))
    s = plant.true_state()
    assert plant.on_ground()
    # a tenth of the weight on the feet: compressed 0.3 mm of the 3 mm the whole weight gives (equilibrium at 0)
    assert s.position_ned_m[2] == pytest.approx(-0.9 * 0.003, abs=1e-5)
    assert np.linalg.norm(s.position_ned_m[:2]) < 2e-4 and np.linalg.norm(s.velocity_ned_m_s) < 1e-4
    assert np.degrees(plant.tilt_on_ground_rad()) < 0.05  # the roll torque leans it only slightly on its feet
    np.testing.assert_allclose(s.specific_force_frd_m_s2, [0.0, 0.0, -G], atol=1e-3)
    run(plant, 1.0, 1.2 * p.mass_kg * G)
    assert not plant.on_ground()
    assert plant.true_state().position_ned_m[2] == pytest.approx(-0.5 * 0.2 * G, rel=0.01)


def test_limits_clip_thrust_and_torque():
    lim = VehicleLimits(10.0, np.array([1.0, 2.0, 0.5]))
    t, tau = lim.clip(12.0, np.array([-3.0, 1.0, 0.7]))
    assert t == 10.0
    np.testing.assert_array_equal(tau, [-1.0, 1.0, 0.5])
    assert lim.clip(-1.0, np.zeros(3))[0] == 0.0


def make_paper(x0: np.ndarray, ground: bool = False) -> PaperPlant:
    pp = paper_plant.default_params()
    return PaperPlant(
        pp,
        VehicleLimits(30.0, np.array([50.0, 50.0, 50.0])),
        NominalModel(1.0, pp.sigma_kg_m2, G),
        x0,
        ground_contact=ground,
    )


def test_paper_plant_published_state_round_trips_through_frames():
    x0 = np.array([1.0, 2.0, 3.0, 0.1, -0.2, 0.3, 0.4, 0.1, -0.2, 0.05, -0.03, 0.02])
    plant = make_paper(x0)
    plant.step(0.01, 10.5, np.array([0.1, -0.2, 0.05]))
    s = plant.true_state()
    x = plant.x
    np.testing.assert_allclose(frames.ned_to_paper(s.position_ned_m), x[0:3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(frames.ned_to_paper(s.velocity_ned_m_s), x[3:6], rtol=0, atol=1e-15)
    np.testing.assert_allclose(frames.paper_angles_from_quat(s.q_ned_frd), x[6:9], atol=1e-12)
    eta = frames.paper_angles_from_quat(s.q_ned_frd)
    np.testing.assert_allclose(
        frames.paper_rates_from_body_rates(eta, s.omega_frd_rad_s), x[9:12], atol=1e-12
    )


def test_paper_plant_step_matches_rk4_with_generalized_torque():
    x0 = np.array([0.0, 0.0, 5.0, 0.2, 0.0, 0.0, 0.1, 0.05, -0.05, 0.0, 0.01, 0.0])
    plant = make_paper(x0)
    tau_frd = np.array([0.3, -0.1, 0.2])
    plant.step(0.01, 9.9, tau_frd)
    tau_gen = frames.generalized_from_body_torque(x0[6:9].copy(), tau_frd)
    expected = rk4_step(
        paper_plant.plant_derivative_held_input, 0.0, x0, 0.01, (paper_plant.default_params(), 9.9, tau_gen)
    )
    np.testing.assert_array_equal(plant.x, expected)


def test_paper_plant_step_generalized_reproduces_the_offline_input():
    x0 = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.2, 0.1, 0.1, 0.0, 0.0, 0.0])
    plant = make_paper(x0)
    tau_gen = np.array([0.2, -0.3, 0.1])
    plant.step_generalized(0.01, 9.81, tau_gen)
    expected = rk4_step(
        paper_plant.plant_derivative_held_input, 0.0, x0, 0.01, (paper_plant.default_params(), 9.81, tau_gen)
    )
    np.testing.assert_allclose(plant.x, expected, rtol=1e-12, atol=1e-14)


def test_paper_plant_rests_on_ground_without_lift():
    plant = make_paper(np.zeros(12), ground=True)
    for _ in range(100):
        plant.step(0.01, 5.0, np.zeros(3))
    assert plant.on_ground()
    np.testing.assert_array_equal(plant.x, np.zeros(12))
    np.testing.assert_allclose(plant.true_state().specific_force_frd_m_s2, [0.0, 0.0, -G], atol=1e-12)


def test_sensor_noise_is_seeded_and_absent_when_zero():
    s = TrueState(
        0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3), 0.0
    )
    assert NoisySensors(SensorNoise()).measure(s) is s
    noise = SensorNoise(0.1, 0.1, 0.01, 0.01, 0.1, seed=5)
    a, b = NoisySensors(noise).measure(s), NoisySensors(noise).measure(s)
    np.testing.assert_array_equal(a.position_ned_m, b.position_ned_m)
    assert 0.0 < np.linalg.norm(a.position_ned_m) < 1.0
    assert np.linalg.norm(a.q_ned_frd) == pytest.approx(1.0)
