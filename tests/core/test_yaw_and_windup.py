"""The controller flying an independent 6-DoF rigid body at any heading, its clock after errors, and anti-windup.

The flights are user loops: the rigid body (``offboard.dynamics.rigid_body``, NED/FRD, quaternions) is sampled at
100 Hz, converted to the paper frame with ``offboard.frames``, and the command is held over the 10 ms (ZOH) while
the plant integrates in 2 ms RK4 steps. Two ways to fly it:

torque
    ``tau_body_frd_nm`` applied as the body torque, on a rigid body with the paper's mass and inertia
    (m = 1 kg, J = Σ = 5 I), for which the paper's gains (``configs/paper.yaml``) are made.
attitude
    A PX4-like attitude P + body-rate PID loop (``sim_bridge.control``, PX4's default gains) follows
    ``q_ned_frd`` with the feed-forward ``body_rates_desired_frd_rad_s``, on the default 1.5 kg quadrotor, with the
    gains for a vehicle's own attitude loop (``configs/airframe.yaml``, the mass set to the vehicle's).

The reference is the first 25 s of Section V's move, at the heading ψ_d the vehicle starts at.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from offboard.config import load_config
from offboard.control.controller import DegenerateDemandError, NeuroAdaptiveBackstepping, NonFiniteError
from offboard.control.law import LawParams
from offboard.control.trajectory import MinimumJerk, hover
from offboard.dynamics import rigid_body
from offboard.frames import (
    ned_to_paper,
    paper_angles_from_quat,
    paper_rates_from_body_rates,
    paper_to_ned,
    quat_from_paper_angles,
    wrap_pi,
)
from sim_bridge.control import AttitudeGains, RateController, attitude_rate_setpoint

ROOT = Path(__file__).resolve().parents[2]
CONTROL_DT_S = 0.01
PLANT_DT_S = 0.002
FLIGHT_S = 25.0
HEADINGS_DEG = [0.0, 30.0, 60.0, 90.0, 180.0, -170.0]

# the paper's 1 kg vehicle with J = 5·I as a rigid body: the default airframe's drag, instant motors
PAPER_RIGID_BODY = rigid_body.default_params()._replace(mass_kg=1.0, inertia_kg_m2=np.diag([5.0, 5.0, 5.0]),
                                                        motor_time_constant_s=0.0)
QUADROTOR = rigid_body.default_params()
PX4_ATTITUDE_GAINS = AttitudeGains(np.array([6.5, 6.5, 2.8]), np.radians([220.0, 220.0, 200.0]))
PX4_RATE_GAINS = (18.0, 8.0, 0.05)  # P, I, D of the emulator's rate loop (rad/s² per rad/s, per rad, per rad/s²)
QUADROTOR_MAX_TORQUE_NM = np.array([1.0, 1.0, 0.3])


@dataclass
class Flight:
    rms_m: float  # RMS of |ζ_d − ζ| over the samples flown
    diverged_at_s: float | None  # first sample with |e1| > 5 m, a law error or a non-finite state
    heading_rad: np.ndarray  # ψ at each sample


def paper_state(x: np.ndarray) -> np.ndarray:
    """Rigid-body state (17,) → the controller's (ζ, ζ̇, η, η̇) in the paper frame."""
    eta = paper_angles_from_quat(x[6:10].copy())
    return np.concatenate([ned_to_paper(x[0:3].copy()), ned_to_paper(x[3:6].copy()), eta,
                           paper_rates_from_body_rates(eta, x[10:13].copy())])


def fly(law: LawParams, reference: MinimumJerk, output: str, duration_s: float = FLIGHT_S,
        new_reference_at: tuple[float, MinimumJerk] | None = None) -> Flight:
    """Fly the rigid body from rest at the reference's start and heading (see the module docstring)."""
    plant = PAPER_RIGID_BODY if output == "torque" else QUADROTOR
    x = rigid_body.initial_state(paper_to_ned(reference.start_m.copy()),
                                 quat_from_paper_angles(np.array([reference.yaw_rad, 0.0, 0.0])))
    ctrl = NeuroAdaptiveBackstepping(law, reference)
    rates = RateController(plant.inertia_kg_m2, QUADROTOR_MAX_TORQUE_NM, *PX4_RATE_GAINS)
    errors, headings = [], []
    diverged = None
    no_wind = np.zeros(3)
    for k in range(round(duration_s / CONTROL_DT_S)):
        t = k * CONTROL_DT_S
        if new_reference_at is not None and t >= new_reference_at[0]:
            ctrl.set_reference(new_reference_at[1])
            new_reference_at = None
        s = paper_state(x)
        try:
            cmd = ctrl.update(t, s)
        except (DegenerateDemandError, NonFiniteError):
            diverged = t
            break
        e1 = ctrl.reference.sample(t)[0] - s[0:3]
        if not (np.isfinite(e1).all() and np.linalg.norm(e1) <= 5.0):
            diverged = t
            break
        errors.append(e1)
        headings.append(s[6])
        for _ in range(round(CONTROL_DT_S / PLANT_DT_S)):
            if output == "torque":
                torque = cmd.tau_body_frd_nm
            else:
                rate_sp = attitude_rate_setpoint(x[6:10], cmd.q_ned_frd, PX4_ATTITUDE_GAINS,
                                                 cmd.body_rates_desired_frd_rad_s)
                torque = rates.update(rate_sp, x[10:13], PLANT_DT_S)
            x = rigid_body.rk4_step_held_input(x, PLANT_DT_S, cmd.thrust_n, torque, no_wind, plant)
    rms = math.sqrt(np.mean(np.sum(np.square(errors), axis=1))) if errors else math.inf
    return Flight(rms, diverged, np.array(headings))


def laws() -> dict[str, LawParams]:
    return {
        "torque": load_config(ROOT / "configs" / "paper.yaml").law,
        "attitude": load_config(ROOT / "configs" / "airframe.yaml").law._replace(mass_kg=QUADROTOR.mass_kg),
    }


def section_v(yaw_rad: float) -> MinimumJerk:
    return MinimumJerk(np.zeros(3), np.array([20.0, 5.0, 10.0]), 0.0, 60.0, yaw_rad)


@pytest.fixture(scope="module")
def flights() -> dict[tuple[str, float], Flight]:
    """Every (output, heading) flight, flown once for the module."""
    return {(output, deg): fly(law, section_v(math.radians(deg)), output)
            for output, law in laws().items() for deg in HEADINGS_DEG}


@pytest.mark.parametrize("output", ["torque", "attitude"])
@pytest.mark.parametrize("heading_deg", HEADINGS_DEG[1:])
def test_rigid_body_tracks_at_every_heading_as_it_does_facing_north(flights, output, heading_deg):
    north, flight = flights[output, 0.0], flights[output, heading_deg]
    assert north.diverged_at_s is None and north.rms_m < 0.05  # the ψ = 0 flight it is compared with tracks
    assert flight.diverged_at_s is None
    assert flight.rms_m <= 1.2 * north.rms_m
    # and it keeps its heading (at 180° the measured ψ flips between ±π; the error is wrapped)
    assert np.abs(wrap_pi(flight.heading_rad - math.radians(heading_deg))).max() < math.radians(2.0)


@pytest.mark.parametrize("output", ["torque", "attitude"])
def test_a_new_reference_across_plus_minus_pi_turns_the_short_way(output):
    """From ψ_d = 175° to −175° after 3 s of the move: the vehicle turns 10° through 180°, not 350° back."""
    law = laws()[output]
    flight = fly(law, section_v(math.radians(175.0)), output, duration_s=12.0,
                 new_reference_at=(3.0, section_v(math.radians(-175.0))))
    assert flight.diverged_at_s is None and flight.rms_m < 0.05
    off_180 = np.abs(wrap_pi(flight.heading_rad - math.pi))
    assert off_180.max() < math.radians(7.0)  # never more than 5° (plus overshoot) from 180°
    assert abs(wrap_pi(flight.heading_rad[-1] - math.radians(-175.0))) < math.radians(1.0)


# ---------------------------------------------------------------------------------------------- clock after errors


def _moving_state() -> np.ndarray:
    x = np.zeros(12)
    x[0:3] = [0.3, -0.2, 0.1]  # off the hover reference and turning: r1, r2 ≠ 0, so ∫r and Ŵ move every step
    x[9:12] = [0.02, -0.03, 0.01]
    return x


def test_a_run_of_failed_updates_is_not_integrated_by_the_next_good_one(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping(paper_cfg.law, hover(np.zeros(3)))
    x = _moving_state()
    for k in range(3):
        ctrl.update(0.01 * k, x)
    i1, i2 = ctrl.integrals
    ctrl.update(0.03, x)
    nominal1, nominal2 = np.abs(ctrl.integrals[0] - i1).max(), np.abs(ctrl.integrals[1] - i2).max()
    assert nominal1 > 0.0 and nominal2 > 0.0  # one 10 ms step of ∫r1, ∫r2
    i1, i2 = ctrl.integrals
    w1 = ctrl.weights[0]
    nan_state = x.copy()
    nan_state[4] = math.nan
    far_above = x.copy()
    far_above[2] = 100.0  # 100 m above the reference: the law pulls down, no upward force (degenerate)
    for k in range(1, 301):  # 3 s of failures, both kinds
        with pytest.raises((NonFiniteError, DegenerateDemandError)):
            ctrl.update(0.03 + 0.01 * k, nan_state if k % 2 else far_above)
    ctrl.update(3.04, x)
    assert np.abs(ctrl.integrals[0] - i1).max() <= nominal1
    assert np.abs(ctrl.integrals[1] - i2).max() <= nominal2
    assert np.abs(ctrl.weights[0] - w1).max() <= 1e-9
    i1 = ctrl.integrals[0]
    ctrl.update(3.05, x)  # and then the zero-order hold runs again
    assert 0.0 < np.abs(ctrl.integrals[0] - i1).max() <= 2 * nominal1


def test_a_failed_first_update_leaves_the_controller_to_initialize_on_the_next(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping(paper_cfg.law, hover(np.zeros(3)))
    with pytest.raises(NonFiniteError):
        ctrl.update(0.0, np.full(12, math.nan))
    ctrl.update(5.0, _moving_state())
    assert not ctrl.integrals[0].any()  # initialized at 5 s: nothing integrated yet
    ctrl.update(5.01, _moving_state())
    assert ctrl.integrals[0].any()


# ---------------------------------------------------------------------------------------------- anti-windup


def _warm(law: LawParams) -> NeuroAdaptiveBackstepping:
    ctrl = NeuroAdaptiveBackstepping(law, hover(np.zeros(3)))
    x = _moving_state()
    ctrl.update(0.0, x)
    ctrl.update(0.01, x)
    return ctrl


@pytest.mark.parametrize("output", ["force", "torque"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_saturated_output_axis_holds_its_integral_and_both_networks(paper_cfg, output, axis):
    """A saturated force axis holds that component of ∫r1, a saturated torque axis that of ∫r2; the other
    integral components go on, and neither network learns."""
    ctrl = _warm(paper_cfg.law)
    before = ctrl.integrals
    w1, w2 = ctrl.weights
    flags = [False, False, False]
    flags[axis] = True
    ctrl.set_output_saturation(**{f"{output}_axes": flags})
    ctrl.update(0.02, _moving_state())
    after = ctrl.integrals
    held, free = (0, 1) if output == "force" else (1, 0)
    assert after[held][axis] == before[held][axis]
    others = [i for i in range(3) if i != axis]
    assert (after[held][others] != before[held][others]).all() and (after[free] != before[free]).all()
    np.testing.assert_array_equal(ctrl.weights[0], w1)
    np.testing.assert_array_equal(ctrl.weights[1], w2)


def test_a_saturation_report_covers_one_interval_and_each_update_clears_it(paper_cfg):
    ctrl = _warm(paper_cfg.law)
    ctrl.set_output_saturation(force_axes=[True, True, True], torque_axes=[True, True, True])
    ctrl.update(0.02, _moving_state())
    held = ctrl.integrals, ctrl.weights
    ctrl.update(0.03, _moving_state())  # not reported again: integrates and learns
    assert (ctrl.integrals[0] != held[0][0]).all() and (ctrl.integrals[1] != held[0][1]).all()
    assert (ctrl.weights[0] != held[1][0]).any() and (ctrl.weights[1] != held[1][1]).any()


def test_without_saturation_reports_the_controller_is_bit_identical(paper_cfg):
    """Reporting 'nothing saturated' every step changes nothing, in both modes."""
    for mode in ("paper", "faithful"):
        law = paper_cfg.with_mode(mode).law
        plain, reported = _warm(law), _warm(law)
        rng = np.random.default_rng(3)
        for k in range(2, 200):
            x = _moving_state() + 0.01 * rng.normal(size=12)
            reported.set_output_saturation([False, False, False], [False, False, False])
            a, b = plain.update(0.01 * k, x), reported.update(0.01 * k, x)
            assert a.thrust_n == b.thrust_n
            np.testing.assert_array_equal(a.tau_generalized_nm, b.tau_generalized_nm)
        np.testing.assert_array_equal(np.concatenate(plain.integrals), np.concatenate(reported.integrals))
        np.testing.assert_array_equal(plain.weights[0], reported.weights[0])


@pytest.mark.parametrize("bad", [[True, False], [True, False, False, False]])
def test_set_output_saturation_rejects_anything_but_three_flags(paper_cfg, bad):
    ctrl = NeuroAdaptiveBackstepping(paper_cfg.law, hover(np.zeros(3)))
    with pytest.raises(ValueError, match="force_axes must have 3 flags"):
        ctrl.set_output_saturation(force_axes=bad)
    with pytest.raises(ValueError, match="torque_axes must have 3 flags"):
        ctrl.set_output_saturation(torque_axes=bad)
