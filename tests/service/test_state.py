"""State assembly: NED/FRD telemetry → the controller's paper frame, validity, pairing, the rate gate."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.quaternion import QuaternionBase

from offboard.service.state import PairAssembler, RateGate, make_sample, sample_from_odometry

NAN21 = [math.nan] * 21
DEG = math.pi / 180.0


def _paper_attitude(eta) -> QuaternionBase:
    """The paper's angles ``(ψ, θ, φ)`` as the attitude ``Rz(ψ) Rx(φ) Ry(θ)``, composed from pymavlink's
    single-axis quaternions (eq. (5)'s thrust direction at ψ = 0; see shared/notes/frames.md)."""
    psi, theta, phi = eta
    return (QuaternionBase([0.0, 0.0, psi]) * QuaternionBase([phi, 0.0, 0.0])) * QuaternionBase([0.0, theta, 0.0])


def _q(eta) -> np.ndarray:
    return np.asarray(_paper_attitude(eta).q, float)


def _body_rates(eta, eta_dot, h: float = 1e-6) -> np.ndarray:
    """Body rates (FRD) of the motion ``η + t η̇``: ``ω× = Rᵀ dR/dt`` by central differences."""
    eta, eta_dot = np.asarray(eta, float), np.asarray(eta_dot, float)
    R = _paper_attitude(eta).dcm
    W = R.T @ (_paper_attitude(eta + h * eta_dot).dcm - _paper_attitude(eta - h * eta_dot).dcm) / (2 * h)
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def _odometry(q, v, child=mavlink2.MAV_FRAME_BODY_FRD, p=(1.0, 2.0, -3.0), rates=(0.1, -0.2, 0.3), t_us=1_500_000):
    return mavlink2.MAVLink_odometry_message(t_us, mavlink2.MAV_FRAME_LOCAL_NED, child, *p, list(q), *v, *rates,
                                             NAN21, NAN21, 0, 0, 100)


def test_odometry_becomes_paper_frame_with_up_positive() -> None:
    eta, eta_dot = np.array([0.4, 0.1, -0.2]), np.array([0.05, -0.1, 0.2])
    q = _q(eta)
    v_ned = np.array([1.0, -0.5, -2.0])
    v_frd = _paper_attitude(eta).dcm.T @ v_ned
    s = sample_from_odometry(_odometry(q, v_frd, rates=_body_rates(eta, eta_dot)), arrival_s=10.0)
    assert s.valid and s.t_s == pytest.approx(1.5)
    np.testing.assert_allclose(s.position_m, [1.0, 2.0, 3.0], atol=1e-6)
    np.testing.assert_allclose(s.velocity_m_s, [1.0, -0.5, 2.0], atol=1e-5)
    np.testing.assert_allclose(s.eta_rad, eta, atol=1e-6)
    np.testing.assert_allclose(s.eta_rate_rad_s, eta_dot, atol=1e-5)


@pytest.mark.parametrize(
    ("roll", "pitch", "yaw", "eta"),
    [(0.0, 0.0, 90 * DEG, (90 * DEG, 0.0, 0.0)),  # heading east
     (30 * DEG, 0.0, 0.0, (0.0, 0.0, 30 * DEG)),  # right side down: φ > 0 pushes east (eq. (5))
     (0.0, 10 * DEG, 0.0, (0.0, 10 * DEG, 0.0)),  # nose up: θ > 0 pushes south
     (0.0, 0.0, -150 * DEG, (-150 * DEG, 0.0, 0.0))],
)
def test_single_axis_attitudes_built_by_pymavlink_become_the_paper_angles(roll, pitch, yaw, eta) -> None:
    q = np.asarray(QuaternionBase([roll, pitch, yaw]).q, float)
    s = sample_from_odometry(_odometry(q, (0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)), arrival_s=0.0)
    np.testing.assert_allclose(s.eta_rad, eta, atol=1e-6)


def test_a_yaw_rate_at_level_and_a_roll_rate_are_the_paper_angle_rates() -> None:
    level = sample_from_odometry(_odometry((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.5)), 0.0)
    np.testing.assert_allclose(level.eta_rate_rad_s, [0.5, 0.0, 0.0], atol=1e-7)  # (ψ̇, θ̇, φ̇)
    rolling = sample_from_odometry(_odometry((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), rates=(0.3, 0.0, 0.0)), 0.0)
    np.testing.assert_allclose(rolling.eta_rate_rad_s, [0.0, 0.0, 0.3], atol=1e-7)


def test_local_position_and_attitude_quaternion_pair_becomes_the_paper_state() -> None:
    eta, eta_dot = np.array([-1.1, 0.2, 0.15]), np.array([0.1, 0.2, -0.3])
    q, w = _q(eta), _body_rates(eta, eta_dot)
    pa = PairAssembler()
    pa.add(mavlink2.MAVLink_local_position_ned_message(2000, 4.0, -1.0, -6.0, 0.5, 0.25, -1.5), 0.0)
    s = pa.add(mavlink2.MAVLink_attitude_quaternion_message(2010, *q, *w), 0.0)
    assert s is not None and s.valid
    np.testing.assert_allclose(s.paper_state, [4.0, -1.0, 6.0, 0.5, 0.25, 1.5, *eta, *eta_dot], atol=1e-5)


def test_odometry_velocity_in_local_frame_is_not_rotated() -> None:
    q = np.asarray(QuaternionBase([0.0, 0.0, 1.0]).q, float)
    s = sample_from_odometry(_odometry(q, (1.0, 0.0, 0.0), child=mavlink2.MAV_FRAME_LOCAL_NED), arrival_s=0.0)
    np.testing.assert_allclose(s.velocity_m_s, [1.0, 0.0, 0.0], atol=1e-6)


def test_odometry_velocity_in_body_frame_is_rotated_by_the_attitude() -> None:
    q = np.asarray(QuaternionBase([0.0, 0.0, 90 * DEG]).q, float)  # facing east: forward is east
    s = sample_from_odometry(_odometry(q, (2.0, 0.0, 0.0), child=mavlink2.MAV_FRAME_BODY_FRD), arrival_s=0.0)
    np.testing.assert_allclose(s.velocity_m_s, [0.0, 2.0, 0.0], atol=1e-6)


def test_odometry_in_a_global_frame_is_refused() -> None:
    msg = _odometry((1, 0, 0, 0), (0, 0, 0))
    msg.frame_id = mavlink2.MAV_FRAME_GLOBAL
    assert sample_from_odometry(msg, 0.0) is None


@pytest.mark.parametrize("bad", ["nan_position", "inf_rate", "zero_quaternion", "nan_time"])
def test_non_finite_or_degenerate_sample_is_invalid(bad: str) -> None:
    p, v, q, w, t = np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), 1.0
    if bad == "nan_position":
        p = np.array([np.nan, 0, 0])
    elif bad == "inf_rate":
        w = np.array([0, np.inf, 0])
    elif bad == "zero_quaternion":
        q = np.zeros(4)
    else:
        t = math.nan
    s = make_sample(t, 0.0, p, v, q, w, "odometry")
    assert not s.valid and np.all(np.isnan(s.position_m))


def test_pair_assembler_emits_only_fresh_pairs() -> None:
    pa = PairAssembler()
    pos = mavlink2.MAVLink_local_position_ned_message(1000, 1.0, 0.0, -2.0, 0.0, 0.0, 0.0)
    att = mavlink2.MAVLink_attitude_quaternion_message(1004, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert pa.add(pos, 0.0) is None
    s = pa.add(att, 0.0)
    assert s is not None and s.t_s == pytest.approx(1.004) and s.position_m[2] == pytest.approx(2.0)
    assert pa.add(att, 0.0) is None  # attitude again, no new position
    assert pa.add(pos, 0.0) is not None


def test_rate_gate_caps_a_250_hz_stream_at_100_hz() -> None:
    gate = RateGate(100.0)
    admitted = sum(gate.admit(k * 0.004) for k in range(2500))  # 10 s at 250 Hz
    assert 990 <= admitted <= 1010


def test_rate_gate_passes_a_jittery_100_hz_stream_whole() -> None:
    gate = RateGate(100.0)
    rng = np.random.default_rng(1)
    t = np.cumsum(0.01 + rng.uniform(-0.001, 0.001, 1000))
    assert sum(gate.admit(float(x)) for x in t) >= 995


def test_rate_gate_passes_250_hz_when_allowed() -> None:
    gate = RateGate(250.0)
    assert all(gate.admit(k * 0.004) for k in range(1000))


def test_sample_packs_the_paper_state_the_controller_takes() -> None:
    eta, eta_dot = np.array([0.3, -0.1, 0.2]), np.array([0.05, -0.1, 0.2])
    s = make_sample(2.0, 0.0, np.array([1.0, 2.0, -3.0]), np.array([0.5, -0.5, 1.0]), _q(eta),
                    _body_rates(eta, eta_dot), "odometry")
    assert s.valid and s.paper_state.shape == (12,)
    np.testing.assert_allclose(s.paper_state, [1.0, 2.0, 3.0, 0.5, -0.5, -1.0, *eta, *eta_dot], atol=1e-7)
    np.testing.assert_allclose(s.eta_rad, eta, atol=1e-12)
    np.testing.assert_allclose(s.position_m, [1.0, 2.0, 3.0], atol=1e-12)
