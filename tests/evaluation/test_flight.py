"""Offline flights on the emulator's vehicle: deterministic, measured on the true state, failures named."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from offboard.baselines import make_controller
from offboard.config import load_config
from offboard.evaluation.flight import fly

ROOT = Path(__file__).resolve().parents[2]
AIRFRAME = ROOT / "configs" / "airframe.yaml"
PAPER = ROOT / "configs" / "paper.yaml"
SIM = ROOT / "configs" / "vehicles"


@pytest.fixture(scope="module")
def cfg():
    return load_config(AIRFRAME)


def test_the_same_flight_twice_gives_the_same_metrics_and_another_noise_seed_does_not(cfg, min_jerk):
    ref = min_jerk([0, 0, 3], [2, 1, 4], 0.0, 3.0)
    first = fly(make_controller("se3", cfg, ref), ref, hold_s=0.5).metrics()
    again = fly(make_controller("se3", cfg, ref), ref, hold_s=0.5).metrics()
    other = fly(make_controller("se3", cfg, ref), ref, hold_s=0.5, sim_overrides={"sensors": {"seed": 8}}).metrics()
    assert first == again
    # 100 Hz over the time flown: the join from where the settling hover left the vehicle, then the 3.5 s
    assert first["ok"] and first["control_steps"] == pytest.approx(100 * first["flown_s"], abs=1)
    assert first["control_steps"] >= 350
    assert other["rms_m"] != first["rms_m"]


@pytest.mark.parametrize("name", ["nab", "nab-frozen", "se3", "se3-integral"])
def test_every_controller_tracks_a_climbing_move_on_the_default_vehicle(cfg, min_jerk, name):
    # the non-ideal default: 10 % heavier than told, wind and gusts, noise, a late estimator. Measured: RMS
    # 0.10-0.25 m, max 0.18-0.40 m (se3-integral best, nab-frozen worst) with the configuration's gains.
    ref = min_jerk([0, 0, 5], [8, 2, 7], 0.0, 8.0)
    m = fly(make_controller(name, cfg, ref), ref, hold_s=2.0).metrics()
    assert m["ok"], m["failure"]
    assert m["rms_m"] < 0.6
    assert m["max_error_m"] < 1.0
    assert m["saturated_s"] == 0.0


def test_a_move_beyond_the_tilt_limit_is_flown_saturated_within_the_limit(cfg, min_jerk):
    # 10 m north in 2 s asks about 2.9 m/s² horizontally at its peak (16°); the gains on the error ask more:
    # with the service's 35° tilt limit the setpoint saturates (2.2 s measured) and the vehicle stays near it
    # (37.6° measured: the attitude loop's overshoot).
    ref = min_jerk([0, 0, 5], [10, 0, 5], 0.0, 2.0)
    m = fly(make_controller("se3", cfg, ref), ref, hold_s=3.0, max_error_m=20.0).metrics()
    assert m["ok"], m["failure"]
    assert m["saturated_s"] > 0.0
    assert m["max_tilt_deg"] < 35.0 * 1.25


def test_a_start_away_from_the_reference_is_joined_from_where_the_vehicle_is(cfg, min_jerk):
    ref = min_jerk([0, 0, 5], [0, 0, 5])
    m = fly(make_controller("se3", cfg, ref), ref, hold_s=2.0, start_offset_m=np.array([3.0, 0.0, 0.0]),
            max_error_m=2.0).metrics()
    # as the service flies it: the vehicle settles where it is, a join takes it to the reference's start
    assert m["ok"] and m["max_error_m"] < 0.5, m


def test_an_error_beyond_the_bound_fails_the_flight_at_once(cfg, min_jerk):
    ref = min_jerk([0, 0, 5], [0, 0, 5])
    m = fly(make_controller("se3", cfg, ref), ref, hold_s=2.0, max_error_m=1e-4).metrics()
    assert not m["ok"] and m["failure"].startswith("error beyond bound")
    assert m["flown_s"] < 0.1


class _Weak:
    """A controller asking 40 % of the weight: the vehicle sinks to the ground."""

    def __init__(self, inner):
        self.inner = inner
        self.freeze_learning = False
        self.mass_kg = inner.mass_kg  # what its thrust is computed for: the service's normalization

    def update(self, t_s, state):
        cmd = self.inner.update(t_s, state)
        return cmd._replace(thrust_n=0.4 * cmd.thrust_n, force_desired_n=0.4 * cmd.force_desired_n)

    def set_reference(self, ref):
        self.inner.set_reference(ref)

    def restart(self):
        self.inner.restart()

    def set_output_saturation(self, force_axes=None, torque_axes=None):
        self.inner.set_output_saturation(force_axes, torque_axes)


class _Broken(_Weak):
    """A controller whose command is not finite from 1 s after it was given its reference on."""

    def __init__(self, inner):
        super().__init__(inner)
        self.first_t_s = None

    def set_reference(self, ref):
        super().set_reference(ref)
        self.first_t_s = None

    def update(self, t_s, state):
        cmd = self.inner.update(t_s, state)
        self.first_t_s = t_s if self.first_t_s is None else self.first_t_s
        return cmd._replace(thrust_n=math.nan) if t_s > self.first_t_s + 1.0 else cmd


def test_a_controller_that_cannot_hold_the_weight_crashes(cfg, min_jerk):
    ref = min_jerk([0, 0, 2], [0, 0, 2])
    m = fly(_Weak(make_controller("se3", cfg, ref)), ref, hold_s=6.0, max_error_m=50.0).metrics()
    assert not m["ok"] and m["failure"].startswith("crashed: on the ground")


def test_a_controller_without_usable_commands_fails_after_the_failsafe_delay(cfg, min_jerk):
    ref = min_jerk([0, 0, 5], [0, 0, 5])
    m = fly(_Broken(make_controller("se3", cfg, ref)), ref, hold_s=5.0).metrics()
    assert not m["ok"] and m["failure"].startswith("controller: no usable command")
    assert m["controller_errors"] >= 100  # 1 s of failsafe_after_s at 100 Hz
    assert m["flown_s"] == pytest.approx(2.0, abs=0.05)


@pytest.mark.parametrize("name", ["se3", "nab"])
def test_torque_output_flies_the_papers_plant(name, min_jerk):
    # the paper's plant takes body torques (SET_ACTUATOR_CONTROL_TARGET); the law flies the paper's gains, SE(3)
    # is told the paper's inertia (Σ = 5 kg m²); no compute latency, as the demo's torque flight. Measured RMS
    # 3 mm (se3) and 5 mm (nab): no noise, wind or mass error on this vehicle.
    paper = load_config(PAPER)
    ref = min_jerk([0, 0, 2], [3, 1, 4], 0.0, 6.0)
    m = fly(make_controller(name, paper, ref), ref, sim_config=SIM / "paper.yaml", output="torque", hold_s=2.0,
            controller_latency_s=0.0).metrics()
    assert m["ok"], m["failure"]
    assert m["rms_m"] < 0.02


def test_a_ground_start_arms_takes_off_and_follows_the_climb(cfg, min_jerk):
    ref = min_jerk([0, 0, 0], [0, 0, 3], 0.0, 5.0)
    m = fly(make_controller("se3-integral", cfg, ref), ref, hold_s=2.0).metrics()
    assert m["ok"], m["failure"]
    assert m["max_up_m"] < 0.5  # 0.18 m measured


def test_bad_arguments_are_refused_with_the_name_of_the_argument(cfg, min_jerk):
    ref = min_jerk([0, 0, 5], [0, 0, 5])
    ctrl = make_controller("se3", cfg, ref)
    for kwargs, what in [({"output": "rates"}, "output"), ({"control_rate_hz": 0.0}, "control_rate_hz"),
                         ({"hold_s": -1.0}, "hold_s"), ({"max_error_m": math.nan}, "max_error_m")]:
        with pytest.raises(ValueError, match=what):
            fly(ctrl, ref, **kwargs)


def test_the_result_is_frozen(cfg, min_jerk):
    ref = min_jerk([0, 0, 5], [0, 0, 5])
    r = fly(make_controller("se3", cfg, ref), ref, hold_s=0.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.ok = False  # type: ignore[misc]


def test_the_metrics_have_every_column_of_a_campaign_row(cfg, min_jerk):
    from offboard.evaluation.execute import METRICS, OUTCOME

    ref = min_jerk([0, 0, 5], [0, 0, 5])
    m = fly(make_controller("se3", cfg, ref), ref, hold_s=0.2).metrics()
    assert set(METRICS) | set(OUTCOME) <= set(m)
    assert all(isinstance(m[k], float) and math.isfinite(m[k]) for k in METRICS)


def test_px4_position_flies_offline_by_name_on_the_vehicles_own_position_controller(cfg, min_jerk):
    """``flight_controller("px4-position")`` hands the reference to the in-process vehicle as position targets:
    the vehicle's position controller flies it (softening its MPC_* gains makes the tracking worse), nothing
    saturates on the service's side, and it takes no gains of another controller's kind."""
    from offboard.evaluation.flight import flight_controller

    ref = min_jerk([0, 0, 5], [8, 2, 7], 0.0, 8.0)
    own = fly(flight_controller("px4-position", cfg, ref), ref, hold_s=2.0).metrics()
    soft = fly(flight_controller("px4-position", cfg, ref), ref, hold_s=2.0,
               sim_overrides={"vehicle": {"params": {"MPC_XY_P": 0.3, "MPC_XY_VEL_P_ACC": 1.2}}}).metrics()
    # measured: RMS 11.3 cm, 19.6 cm with the soft gains
    print(f"px4-position offline: RMS {own['rms_m'] * 100:.1f} cm, soft gains {soft['rms_m'] * 100:.1f} cm")
    assert own["ok"] and soft["ok"], (own["failure"], soft["failure"])
    assert own["rms_m"] < 0.4 and own["saturated_s"] == 0.0
    assert own["control_steps"] == pytest.approx(100 * own["flown_s"], abs=1) and own["control_steps"] >= 1000
    assert soft["rms_m"] > 1.3 * own["rms_m"]
    with pytest.raises(ValueError, match="px4-position takes Px4PositionGains"):
        flight_controller("px4-position", cfg, ref, gains=object())
    with pytest.raises(ValueError, match=r"unknown controller 'pid'.*px4-position"):
        flight_controller("pid", cfg, ref)
