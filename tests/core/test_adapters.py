"""The ENU/FLU frame maps of offboard.frames and the library's state and command adapters (offboard.adapters)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard import adapters, frames
from offboard.control.types import Command, VehicleState

vec = st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3).map(np.array)
quat = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).map(np.array).filter(lambda q: np.linalg.norm(q) > 0.1)
E3 = np.array([0.0, 0.0, 1.0])


def _random_states(n, seed):
    """Seeded random paper-frame states away from the Z-X-Y singularity (|φ| < 1.4 rad)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield VehicleState(rng.uniform(-50, 50, 3), rng.uniform(-10, 10, 3),
                           np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4)]),
                           rng.uniform(-3, 3, 3))


def _same_attitude(q1, q2):
    return min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max())


# ------------------------------------------------------------------------------------------- frames


@given(vec)
def test_enu_ned_round_trip_swaps_east_and_north_and_flips_up(v):
    ned = frames.enu_to_ned(v)
    np.testing.assert_array_equal(ned, [v[1], v[0], -v[2]])
    np.testing.assert_array_equal(frames.ned_to_enu(ned), v)


@given(vec)
def test_enu_paper_round_trip_swaps_the_first_two_axes(v):
    paper = frames.enu_to_paper(v)
    np.testing.assert_array_equal(paper, [v[1], v[0], v[2]])
    np.testing.assert_array_equal(frames.paper_to_enu(paper), v)
    np.testing.assert_array_equal(frames.ned_to_paper(frames.enu_to_ned(v)), paper)


@given(vec)
def test_flu_frd_round_trip_negates_the_second_and_third_axes(v):
    frd = frames.flu_to_frd(v)
    np.testing.assert_array_equal(frd, [v[0], -v[1], -v[2]])
    np.testing.assert_array_equal(frames.frd_to_flu(frd), v)


@settings(max_examples=200)
@given(quat, vec)
def test_enu_flu_quaternion_round_trip_rotates_vectors_consistently(q, v_flu):
    q = q / np.linalg.norm(q)
    q_ned = frames.q_ned_frd_from_q_enu_flu(q)
    assert abs(np.linalg.norm(q_ned) - 1.0) < 1e-12
    assert _same_attitude(frames.q_enu_flu_from_q_ned_frd(q_ned), q) < 1e-12
    # the same physical vector: body FLU → world ENU equals body FRD → world NED, mapped back to ENU
    via_ned = frames.ned_to_enu(frames.rotation_from_quat(q_ned) @ frames.flu_to_frd(v_flu))
    np.testing.assert_allclose(via_ned, frames.rotation_from_quat(q) @ v_flu, atol=1e-9)


def test_the_paper_frame_is_left_handed_and_ned_enu_frd_flu_are_right_handed():
    def paper_axis(i):
        return frames.ned_to_paper(np.eye(3)[i])  # a NED basis vector in paper coordinates
    # the paper's own basis, in NED: north × east = down, which is −(the paper's up)
    north, east, up = (frames.paper_to_ned(np.eye(3)[i]) for i in range(3))
    np.testing.assert_array_equal(np.cross(north, east), -up)
    assert np.linalg.det(np.column_stack([paper_axis(i) for i in range(3)])) == -1.0
    assert np.linalg.det(np.column_stack([frames.enu_to_ned(np.eye(3)[i]) for i in range(3)])) == 1.0
    assert np.linalg.det(np.column_stack([frames.flu_to_frd(np.eye(3)[i]) for i in range(3)])) == 1.0


# ------------------------------------------------------------------------------------------- state adapters


def test_ned_frd_state_round_trip_over_seeded_random_states():
    for s in _random_states(300, seed=11):
        ned = adapters.ned_frd_from_state(s)
        back = adapters.state_from_ned_frd(*ned)
        np.testing.assert_allclose(back.position_m, s.position_m, atol=1e-12)
        np.testing.assert_allclose(back.velocity_m_s, s.velocity_m_s, atol=1e-12)
        np.testing.assert_allclose(back.eta_rad, s.eta_rad, atol=1e-9)
        np.testing.assert_allclose(back.eta_rate_rad_s, s.eta_rate_rad_s, atol=1e-8)


def test_enu_flu_state_round_trip_over_seeded_random_states():
    for s in _random_states(300, seed=12):
        enu = adapters.enu_flu_from_state(s)
        back = adapters.state_from_enu_flu(*enu)
        np.testing.assert_allclose(back.position_m, s.position_m, atol=1e-12)
        np.testing.assert_allclose(back.velocity_m_s, s.velocity_m_s, atol=1e-12)
        np.testing.assert_allclose(back.eta_rad, s.eta_rad, atol=1e-9)
        np.testing.assert_allclose(back.eta_rate_rad_s, s.eta_rate_rad_s, atol=1e-8)


def test_enu_flu_and_ned_frd_of_one_physical_state_give_the_same_law_state():
    rng = np.random.default_rng(13)
    for s in _random_states(100, seed=14):
        ned = adapters.ned_frd_from_state(s)
        q_enu = frames.q_enu_flu_from_q_ned_frd(ned.q_ned_frd)
        if rng.random() < 0.5:
            q_enu = -q_enu  # q and −q are one attitude
        a = adapters.state_from_ned_frd(*ned)
        b = adapters.state_from_enu_flu(frames.ned_to_enu(ned.position_ned_m), frames.ned_to_enu(ned.velocity_ned_m_s),
                                        q_enu, frames.frd_to_flu(ned.omega_frd_rad_s))
        np.testing.assert_allclose(b.as_array(), a.as_array(), atol=1e-9)


def test_a_level_vehicle_pointing_east_in_enu_has_yaw_plus_90_degrees():
    # ENU/FLU: identity attitude = body x along east; 1 m north, 2 m east, 3 m up, climbing at 1 m/s
    s = adapters.state_from_enu_flu([2.0, 1.0, 3.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(s.position_m, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(s.velocity_m_s, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(s.eta_rad, [math.pi / 2, 0.0, 0.0], atol=1e-12)


def test_a_vehicle_rolled_30_degrees_right_has_phi_plus_30_degrees_in_both_conventions():
    roll = math.radians(30.0)
    # NED/FRD: right side down is a positive rotation about forward
    q_ned = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    a = adapters.state_from_ned_frd(np.zeros(3), np.zeros(3), q_ned, np.zeros(3))
    np.testing.assert_allclose(a.eta_rad, [0.0, 0.0, roll], atol=1e-12)
    # ENU/FLU, pointing north (+90° about up from east), then right side down: also a positive turn about forward
    # (FLU's x is FRD's x; it lifts the left side, FLU +y)
    q_north = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    q_roll = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    left_enu = frames.rotation_from_quat(frames.quat_multiply(q_north, q_roll)) @ np.array([0.0, 1.0, 0.0])
    assert left_enu[2] > 0.49  # the left side is up: rolled right
    b = adapters.state_from_enu_flu(np.zeros(3), np.zeros(3), frames.quat_multiply(q_north, q_roll), np.zeros(3))
    np.testing.assert_allclose(b.eta_rad, [0.0, 0.0, roll], atol=1e-12)
    # its thrust pushes east (paper y > 0), as eq. (5) says for φ > 0
    thrust_paper = frames.ned_to_paper(frames.thrust_axis_ned(frames.quat_from_paper_angles(b.eta_rad)))
    assert thrust_paper[1] > 0.45 and abs(thrust_paper[0]) < 1e-12


def test_a_nose_up_pitch_and_its_rate_in_enu_flu_give_theta_and_theta_dot():
    # pointing north in ENU/FLU, nose up by 10°: a positive turn about FLU y (left) would put the nose down
    pitch = math.radians(10.0)
    q_north = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    q_nose_up = np.array([math.cos(-pitch / 2), 0.0, math.sin(-pitch / 2), 0.0])  # about FLU y (left): nose up is −
    q = frames.quat_multiply(q_north, q_nose_up)
    nose_enu = frames.rotation_from_quat(q) @ np.array([1.0, 0.0, 0.0])
    assert nose_enu[2] > 0.17  # the nose does point up
    s = adapters.state_from_enu_flu(np.zeros(3), np.zeros(3), q, [0.0, -0.2, 0.0])  # pitching further up
    np.testing.assert_allclose(s.eta_rad, [0.0, pitch, 0.0], atol=1e-12)  # θ > 0 is nose up (PX4's sign)
    np.testing.assert_allclose(s.eta_rate_rad_s, [0.0, 0.2, 0.0], atol=1e-12)


@pytest.mark.parametrize("bad, match", [
    (dict(position=[0.0, 0.0]), "position_enu_m must have 3 elements"),
    (dict(position=[0.0, math.nan, 0.0]), "position_enu_m must be finite"),
    (dict(q=[0.0, 0.0, 0.0, 0.1]), "q_enu_flu must be a unit quaternion"),
    (dict(q=[math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]), "Z-X-Y singularity"),
])
def test_bad_states_are_refused_with_one_line_naming_the_argument(bad, match):
    args = dict(position=np.zeros(3), velocity=np.zeros(3), q=[1.0, 0.0, 0.0, 0.0], omega=np.zeros(3)) | bad
    with pytest.raises(ValueError, match=match) as info:
        adapters.state_from_enu_flu(args["position"], args["velocity"], args["q"], args["omega"])
    assert "\n" not in str(info.value)


def test_the_service_telemetry_conversion_is_the_ned_frd_adapter():
    from offboard.service.state import make_sample

    for s in _random_states(20, seed=15):
        ned = adapters.ned_frd_from_state(s)
        sample = make_sample(1.0, 0.0, *ned, source="odometry")
        np.testing.assert_array_equal(sample.paper_state, adapters.state_from_ned_frd(*ned).as_array())


# ------------------------------------------------------------------------------------------- command adapters


def _command(eta_state, eta_d, tau_generalized, eta_rate_d):
    eta_d = np.asarray(eta_d, dtype=float)
    eta_rate_d = np.asarray(eta_rate_d, dtype=float)
    z3 = np.zeros(3)
    return Command(0.0, 12.5, np.asarray(tau_generalized, dtype=float),
                   frames.body_torque_from_generalized(np.asarray(eta_state, dtype=float),
                                                       np.asarray(tau_generalized, dtype=float)),
                   frames.quat_from_paper_angles(eta_d), eta_d, z3, z3, z3, z3, z3, 0.0, 0.0, eta_rate_d,
                   frames.body_rates_from_paper_rates(eta_d, eta_rate_d))


def test_torque_setpoints_are_the_body_torque_on_frd_and_on_flu():
    cmd = _command([0.3, 0.2, -0.1], [0.0, 0.0, 0.0], [0.1, -0.2, 0.3], [0.0, 0.0, 0.0])
    frd = adapters.torque_setpoint_frd(cmd)
    flu = adapters.torque_setpoint_flu(cmd)
    assert frd.thrust_n == flu.thrust_n == 12.5
    np.testing.assert_array_equal(frd.torque_nm, cmd.tau_body_frd_nm)
    np.testing.assert_array_equal(flu.torque_nm, frames.frd_to_flu(cmd.tau_body_frd_nm))


def test_at_hover_a_generalized_yaw_torque_is_a_yaw_torque_about_body_down_and_minus_up():
    # angle order (ψ, θ, φ) is body z, y, x at hover: τ = (1, 0, 0) N·m on ψ is +1 N·m about FRD z
    cmd = _command([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(adapters.torque_setpoint_frd(cmd).torque_nm, [3.0, 2.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(adapters.torque_setpoint_flu(cmd).torque_nm, [3.0, -2.0, -1.0], atol=1e-12)


def test_attitude_setpoints_carry_one_attitude_and_one_rate_vector_in_both_conventions():
    for s in _random_states(50, seed=16):
        cmd = _command(s.eta_rad, s.eta_rad, [0.0, 0.0, 0.0], s.eta_rate_rad_s)
        ned = adapters.attitude_setpoint_ned_frd(cmd)
        enu = adapters.attitude_setpoint_enu_flu(cmd)
        # read back as a state, both give the law's desired angles and angle rates
        a = adapters.state_from_ned_frd(np.zeros(3), np.zeros(3), ned.q, ned.body_rates_rad_s)
        b = adapters.state_from_enu_flu(np.zeros(3), np.zeros(3), enu.q, enu.body_rates_rad_s)
        for got in (a, b):
            np.testing.assert_allclose(got.eta_rad, s.eta_rad, atol=1e-9)
            np.testing.assert_allclose(got.eta_rate_rad_s, s.eta_rate_rad_s, atol=1e-8)
        # the thrust axis: −z of FRD in NED is +z of FLU in ENU
        up_flu_in_enu = frames.rotation_from_quat(enu.q) @ E3
        np.testing.assert_allclose(frames.enu_to_ned(up_flu_in_enu), frames.thrust_axis_ned(ned.q), atol=1e-12)


# ------------------------------------------------------------------------------------------- the library example


def test_the_library_example_flies_its_own_enu_flu_simulator_from_a_controller_section():
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, str(repo / "examples" / "own_simulator.py")], capture_output=True,
                          text=True, timeout=600, cwd=repo, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    line = proc.stdout.strip().splitlines()[-1]
    assert line.startswith("RMS position error ") and line.endswith(" cm over 14 s"), line
    rms_cm = float(line.split()[3])
    assert rms_cm < 0.3  # measured 0.097 cm (a 2.7 m move with a 30 degree turn, torque output)
