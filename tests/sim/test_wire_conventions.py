"""The emulator's wire conventions, pinned from outside the project: pymavlink's own quaternion and rotation
helpers and hand-derived cases, never ``offboard.frames`` (the controller's side of the link)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import rotmat
from pymavlink.dialects.v20 import common as mav
from pymavlink.quaternion import QuaternionBase

from sim_bridge import wire
from sim_bridge.config import Home, load_sim_config
from sim_bridge.plants import TrueState
from sim_bridge.telemetry import Published, attitude, attitude_quaternion, local_position_ned, odometry

from .conftest import command, run

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "vehicles"

ARM, SET_MODE = mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_CMD_DO_SET_MODE
RNG = np.random.default_rng(2026)
DEG = math.pi / 180.0


def _random_unit_quats(n: int) -> list[np.ndarray]:
    qs = [q / np.linalg.norm(q) for q in RNG.normal(size=(n, 4))]
    # and the branches of the matrix-to-quaternion step: half turns about each axis, a quarter turn
    qs += [np.array([0.0, 1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]),
           np.array([math.sqrt(0.5), 0.0, 0.0, -math.sqrt(0.5)]), np.array([0.01, 0.7, -0.7, 0.1])]
    return [q / np.linalg.norm(q) for q in qs]


def _pymavlink_euler_q(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return np.asarray(QuaternionBase([roll, pitch, yaw]).q, float)


def _same_rotation(q: np.ndarray, p: np.ndarray, atol: float = 1e-12) -> bool:
    return bool(np.allclose(q, p, atol=atol) or np.allclose(q, -p, atol=atol))


# ------------------------------------------------------------------------------------------ against pymavlink


def test_rotation_from_quat_is_pymavlinks_dcm_hamilton_w_first_body_to_ned():
    for q in _random_unit_quats(200):
        np.testing.assert_allclose(wire.rotation_from_quat(q), QuaternionBase(list(q)).dcm, atol=1e-12)
    q = _random_unit_quats(1)[0]
    np.testing.assert_allclose(wire.rotation_from_quat(3.0 * q), QuaternionBase(list(q)).dcm, atol=1e-12)


def test_quat_from_rotation_is_pymavlinks_quaternion_of_the_dcm_with_w_non_negative():
    for q in _random_unit_quats(200):
        dcm = QuaternionBase(list(q)).dcm
        ours = wire.quat_from_rotation(dcm)
        assert ours[0] >= 0.0
        assert _same_rotation(ours, np.asarray(QuaternionBase(dcm).q, float), atol=1e-9)
        assert _same_rotation(ours, q, atol=1e-12)


def test_euler_zyx_both_ways_is_pymavlinks_euler():
    for _ in range(200):
        roll, yaw = RNG.uniform(-math.pi, math.pi, 2)
        pitch = RNG.uniform(-1.5, 1.5)
        q = wire.quat_from_euler_zyx(roll, pitch, yaw)
        assert q[0] >= 0.0 and _same_rotation(q, _pymavlink_euler_q(roll, pitch, yaw))
        np.testing.assert_allclose(wire.euler_zyx_from_quat(q), QuaternionBase(list(q)).euler, atol=1e-10)
        np.testing.assert_allclose(wire.euler_zyx_from_quat(q), [roll, pitch, yaw], atol=1e-10)
        assert wire.yaw_from_quat(q) == pytest.approx(yaw, abs=1e-10)


def test_euler_zyx_is_rotmats_from_euler():
    for _ in range(50):
        roll, pitch, yaw = RNG.uniform(-1.5, 1.5, 3)
        m = rotmat.Matrix3()
        m.from_euler(roll, pitch, yaw)
        dcm = np.array([[m.a.x, m.a.y, m.a.z], [m.b.x, m.b.y, m.b.z], [m.c.x, m.c.y, m.c.z]])
        np.testing.assert_allclose(wire.rotation_from_quat(wire.quat_from_euler_zyx(roll, pitch, yaw)), dcm,
                                   atol=1e-12)


def test_quat_multiply_and_conjugate_are_pymavlinks_product_and_inverse():
    qs = _random_unit_quats(60)
    for a, b in zip(qs[:30], qs[30:60], strict=True):
        np.testing.assert_allclose(wire.quat_multiply(a, b), (QuaternionBase(list(a)) * QuaternionBase(list(b))).q,
                                   atol=1e-12)
        np.testing.assert_allclose(wire.quat_conjugate(a), QuaternionBase(list(a)).inversed.q, atol=1e-12)


# ------------------------------------------------------------------------------------------ hand-derived cases


def test_a_90_degree_yaw_points_body_x_east_and_body_y_south():
    q = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])  # a quarter turn about down
    R = wire.rotation_from_quat(q)
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)  # nose east
    np.testing.assert_allclose(R @ [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], atol=1e-15)  # right side south
    np.testing.assert_allclose(wire.euler_zyx_from_quat(q), [0.0, 0.0, math.pi / 2], atol=1e-15)
    assert _same_rotation(wire.quat_from_euler_zyx(0.0, 0.0, math.pi / 2), q)


def test_a_30_degree_roll_right_puts_the_right_side_down_and_the_thrust_east():
    q = np.array([math.cos(15 * DEG), math.sin(15 * DEG), 0.0, 0.0])
    R = wire.rotation_from_quat(q)
    np.testing.assert_allclose(R @ [0.0, 1.0, 0.0], [0.0, math.cos(30 * DEG), 0.5], atol=1e-15)  # east and down
    np.testing.assert_allclose(wire.thrust_axis_ned(q), [0.0, 0.5, -math.cos(30 * DEG)], atol=1e-15)  # east, up
    np.testing.assert_allclose(wire.euler_zyx_from_quat(q), [30 * DEG, 0.0, 0.0], atol=1e-15)


def test_a_10_degree_nose_up_pitch_raises_the_nose_and_tilts_the_thrust_backwards():
    q = np.array([math.cos(5 * DEG), 0.0, math.sin(5 * DEG), 0.0])
    R = wire.rotation_from_quat(q)
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [math.cos(10 * DEG), 0.0, -math.sin(10 * DEG)], atol=1e-15)
    np.testing.assert_allclose(wire.thrust_axis_ned(q), [-math.sin(10 * DEG), 0.0, -math.cos(10 * DEG)],
                               atol=1e-15)  # south and up
    np.testing.assert_allclose(wire.euler_zyx_from_quat(q), [0.0, 10 * DEG, 0.0], atol=1e-15)


def test_level_thrust_points_up_and_ned_up_is_minus_down():
    np.testing.assert_allclose(wire.thrust_axis_ned(np.array([1.0, 0.0, 0.0, 0.0])), [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(wire.ned_to_paper(np.array([1.0, 2.0, -3.0])), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(wire.paper_to_ned(np.array([1.0, 2.0, 3.0])), [1.0, 2.0, -3.0])
    assert wire.wrap_pi(math.pi) == pytest.approx(-math.pi) and wire.wrap_pi(-3 * math.pi / 2) == pytest.approx(
        math.pi / 2)


# ------------------------------------------------------------------------------------------ the paper plant


def _paper_q_pymavlink(eta: np.ndarray) -> QuaternionBase:
    """``Rz(ψ) Rx(φ) Ry(θ)`` composed from pymavlink's single-axis quaternions."""
    psi, theta, phi = eta
    return (QuaternionBase([0.0, 0.0, psi]) * QuaternionBase([phi, 0.0, 0.0])) * QuaternionBase([0.0, theta, 0.0])


def test_paper_angles_give_eq5s_thrust_direction_turned_by_the_heading():
    for _ in range(100):
        psi, theta, phi = RNG.uniform(-3.0, 3.0), RNG.uniform(-1.2, 1.2), RNG.uniform(-1.2, 1.2)
        eta = np.array([psi, theta, phi])
        eq5 = np.array([-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)])
        heading = np.array([[math.cos(psi), -math.sin(psi), 0.0], [math.sin(psi), math.cos(psi), 0.0], [0, 0, 1]])
        q = wire.quat_from_paper_angles(eta)
        np.testing.assert_allclose(wire.ned_to_paper(wire.thrust_axis_ned(q)), heading @ eq5, atol=1e-12)
        np.testing.assert_allclose(wire.rotation_from_paper_angles(eta), _paper_q_pymavlink(eta).dcm, atol=1e-12)


def test_body_rates_of_the_paper_angles_are_the_rotations_derivative():
    """``ω×`` = ``Rᵀ dR/dt`` by central differences of the pymavlink-built attitude along ``η + t η̇``."""
    h = 1e-6
    for _ in range(50):
        eta, eta_dot = RNG.uniform(-1.0, 1.0, 3), RNG.uniform(-2.0, 2.0, 3)
        R = _paper_q_pymavlink(eta).dcm
        dR = (_paper_q_pymavlink(eta + h * eta_dot).dcm - _paper_q_pymavlink(eta - h * eta_dot).dcm) / (2 * h)
        W = R.T @ dR
        np.testing.assert_allclose(W + W.T, 0.0, atol=1e-8)
        np.testing.assert_allclose(wire.body_rates_from_paper_rates(eta, eta_dot), [W[2, 1], W[0, 2], W[1, 0]],
                                   atol=1e-8)


def test_generalized_torque_does_the_same_work_as_the_body_torque():
    for _ in range(50):
        eta, eta_dot, tau_frd = RNG.uniform(-1.0, 1.0, 3), RNG.normal(size=3), RNG.normal(size=3)
        tau = wire.generalized_from_body_torque(eta, tau_frd)
        assert tau @ eta_dot == pytest.approx(tau_frd @ wire.body_rates_from_paper_rates(eta, eta_dot), abs=1e-12)
        np.testing.assert_allclose(wire.body_torque_from_generalized(eta, tau), tau_frd, atol=1e-10)


# ------------------------------------------------------------------------------------------ the messages


def _published() -> tuple[Published, TrueState]:
    q = _pymavlink_euler_q(25 * DEG, -10 * DEG, 120 * DEG)
    s = TrueState(time_s=12.345678, position_ned_m=np.array([3.0, -4.0, -10.0]),
                  velocity_ned_m_s=np.array([1.5, 2.5, -0.5]), q_ned_frd=q,
                  omega_frd_rad_s=np.array([0.1, -0.2, 0.3]), specific_force_frd_m_s2=np.array([0.0, 0.0, -9.81]),
                  thrust_n=15.0)
    home = Home(latitude_deg=47.397742, longitude_deg=8.545594, altitude_m=488.0)
    return Published(time_s=s.time_s, est=s, home=home, home_ned_m=np.zeros(3), position_valid=True,
                     armed=True), s


def test_attitude_message_is_pymavlinks_euler_of_the_state_and_body_rates():
    p, _ = _published()
    m = attitude(p)
    np.testing.assert_allclose([m.roll, m.pitch, m.yaw], [25 * DEG, -10 * DEG, 120 * DEG], atol=1e-6)
    np.testing.assert_allclose([m.rollspeed, m.pitchspeed, m.yawspeed], [0.1, -0.2, 0.3], atol=1e-7)
    assert m.time_boot_ms == 12346


def test_attitude_quaternion_message_is_w_first_with_body_rates():
    p, s = _published()
    m = attitude_quaternion(p)
    np.testing.assert_allclose([m.q1, m.q2, m.q3, m.q4], s.q_ned_frd, atol=1e-7)
    np.testing.assert_allclose(QuaternionBase([m.q1, m.q2, m.q3, m.q4]).euler, [25 * DEG, -10 * DEG, 120 * DEG],
                               atol=1e-6)
    np.testing.assert_allclose([m.rollspeed, m.pitchspeed, m.yawspeed], [0.1, -0.2, 0.3], atol=1e-7)


def test_local_position_ned_message_is_position_and_velocity_in_ned():
    p, _ = _published()
    m = local_position_ned(p)
    np.testing.assert_allclose([m.x, m.y, m.z, m.vx, m.vy, m.vz], [3.0, -4.0, -10.0, 1.5, 2.5, -0.5], atol=1e-6)


def test_odometry_message_is_px4s_ned_estimate_velocity_in_ned_rates_in_frd():
    p, s = _published()
    m = odometry(p)
    assert (m.frame_id, m.child_frame_id) == (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_NED)
    assert m.time_usec == 12_345_678
    np.testing.assert_allclose([m.x, m.y, m.z], [3.0, -4.0, -10.0], atol=1e-6)
    np.testing.assert_allclose([m.vx, m.vy, m.vz], [1.5, 2.5, -0.5], atol=1e-6)  # NED axes: not rotated
    np.testing.assert_allclose(m.q, s.q_ned_frd, atol=1e-7)
    np.testing.assert_allclose([m.rollspeed, m.pitchspeed, m.yawspeed], [0.1, -0.2, 0.3], atol=1e-7)
    assert math.isnan(m.pose_covariance[0]) and math.isnan(m.velocity_covariance[0])


# ------------------------------------------------------------------------------------------ end to end


def _over_the_wire(msg: mav.MAVLink_message) -> mav.MAVLink_message:
    """``msg`` packed by a ground station (255/190) and decoded from the bytes, as the emulator receives it."""
    buf = msg.pack(mav.MAVLink(None, srcSystem=255, srcComponent=190))
    decoded = mav.MAVLink(None).parse_buffer(buf)
    assert decoded is not None and len(decoded) == 1
    return decoded[0]


def _attitude_target(q: np.ndarray, thrust: float) -> mav.MAVLink_message:
    ignore_rates = (mav.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                    | mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                    | mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
    return _over_the_wire(mav.MAVLink_set_attitude_target_message(0, 1, 1, ignore_rates, list(q), 0.0, 0.0, 0.0,
                                                                  thrust))


def _vehicle(config: str):
    from sim_bridge.vehicle import Vehicle

    return Vehicle(load_sim_config(CONFIGS / config, {"vehicle": {"estimator_init_s": 0.0}}))


@pytest.mark.parametrize("config", ["ideal.yaml", "paper.yaml"])
def test_a_hand_built_20_degree_roll_right_tilts_the_vehicle_right_and_accelerates_it_east(config):
    q = _pymavlink_euler_q(20 * DEG, 0.0, 0.0)  # roll right, heading north
    v = _vehicle(config)
    command(v, ARM, 1)
    send = lambda: v.handle(_attitude_target(q, 0.7))  # noqa: E731
    send()
    command(v, SET_MODE, 1, 6, 0)
    run(v, 1.0, send)
    s1 = v.true_state()
    run(v, 1.0, send)
    s2 = v.true_state()
    roll, pitch, yaw = QuaternionBase(list(s2.q_ned_frd)).euler
    # measured: roll 19.92° (ideal rigid body) / 20.15° (paper plant), pitch and yaw 0, east +3.2 / +9.7 m/s in 1 s
    assert roll == pytest.approx(20 * DEG, abs=0.5 * DEG) and abs(pitch) < 0.5 * DEG and abs(yaw) < 0.5 * DEG
    assert (wire.rotation_from_quat(s2.q_ned_frd) @ [0.0, 1.0, 0.0])[2] > 0.3  # the right side is down
    assert s2.position_ned_m[2] < -1.0  # it flew: 0.7 is above hover
    a_east = s2.velocity_ned_m_s[1] - s1.velocity_ned_m_s[1]  # m/s gained over 1 s
    assert a_east > 1.0
    assert abs(s2.velocity_ned_m_s[0] - s1.velocity_ned_m_s[0]) < 0.1 * a_east


def test_full_normalized_thrust_is_max_thrust_upward_and_zero_thrust_stays_down():
    """SET_ATTITUDE_TARGET.thrust 1 at level is ``max_thrust_n`` along ``-z_frd``: the body climbs at
    ``max_thrust_n / m - g`` (measured 9.81 against 10.19 m/s² on the ideal vehicle: motor lag and drag)."""
    level = np.array([1.0, 0.0, 0.0, 0.0])
    for thrust in (1.0, 0.0):
        v = _vehicle("ideal.yaml")
        command(v, ARM, 1)
        send = lambda thrust=thrust, v=v: v.handle(_attitude_target(level, thrust))  # noqa: E731
        send()
        command(v, SET_MODE, 1, 6, 0)
        up = []
        for _ in range(60):
            send()
            v.step()
            s = v.true_state()
            up.append((s.time_s, -s.velocity_ned_m_s[2], -s.position_ned_m[2]))
        if thrust == 0.0:
            assert max(u[2] for u in up) < 1e-9
            continue
        k0 = next(k for k, u in enumerate(up) if u[1] > 0.0)  # lift-off
        (t1, v1, _), (t2, v2, _) = up[k0 + 10], up[k0 + 35]
        m, g = v.plant.params.mass_kg, v.plant.params.gravity_m_s2
        assert (v2 - v1) / (t2 - t1) == pytest.approx(v.plant.limits.max_thrust_n / m - g, rel=0.1)


def test_no_module_of_the_emulator_imports_offboard_frames():
    """The emulator's side of the link takes its conventions from ``sim_bridge.wire`` only (read from the sources,
    so that a new module cannot bring the controller's conventions back unnoticed)."""
    import ast
    from pathlib import Path

    import sim_bridge

    offenders = []
    for path in sorted(Path(sim_bridge.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module == "offboard" and any(
                    a.name == "frames" for a in node.names):
                offenders.append(path.name)
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("offboard.frames"):
                offenders.append(path.name)
            elif isinstance(node, ast.Import) and any(a.name.startswith("offboard.frames") for a in node.names):
                offenders.append(path.name)
    assert len(list(Path(sim_bridge.__file__).parent.glob("*.py"))) > 10
    assert offenders == []
