"""The service's joins (``offboard.service.mission.join_into``): into a reference's start, and back into it after an
offboard loss where it was left."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from offboard.references import Lemniscate, TravelYaw
from offboard.service.mission import JOIN_SPEED_M_S, START_WITHIN_M, join_into


def _vehicle(t_s: float, position_m, velocity_m_s=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(t_s=t_s, position_m=np.array(position_m, float), velocity_m_s=np.array(velocity_m_s, float),
                           eta_rad=np.array([yaw_rad, 0.0, 0.0]))


def test_rejoin_after_a_loss_goes_from_the_vehicle_into_the_reference_where_it_was_left_and_flies_the_rest() -> None:
    ref = Lemniscate([0, 0], 2.5, 3.0, 20.0, ramp_s=5.0, yaw=TravelYaw())
    left_at = 11.0  # the reference's time at the loss; the vehicle braked 1.5 m away and it is now t = 30 s
    vehicle = _vehicle(30.0, ref.sample(left_at).position_m + np.array([1.2, -0.9, 0.0]), [0.1, 0.0, 0.0], yaw_rad=-2.0)
    joined = join_into(ref, left_at, vehicle)
    t_end = joined.parts[1].t0_s + (left_at - ref.t0_s)  # where the join hands over
    assert t_end - 30.0 == pytest.approx(1.875 * 1.5 / JOIN_SPEED_M_S)
    start = joined.sample(30.0)
    np.testing.assert_allclose(start.position_m, vehicle.position_m, atol=1e-12)
    np.testing.assert_allclose(start.velocity_m_s, vehicle.velocity_m_s, atol=1e-12)
    assert start.yaw_rad == pytest.approx(-2.0)
    # at the hand-over: the reference's own position, velocity and acceleration at the point of the loss
    for t in (t_end - 1e-9, t_end + 1e-9):
        s, r = joined.sample(t), ref.sample(left_at)
        np.testing.assert_allclose(np.concatenate([s.position_m, s.velocity_m_s, s.acceleration_m_s2]),
                                   np.concatenate([r.position_m, r.velocity_m_s, r.acceleration_m_s2]), atol=1e-6)
        assert math.cos(s.yaw_rad - r.yaw_rad) == pytest.approx(1.0, abs=1e-9)
    # then the rest of the reference, delayed by the time lost: nothing of it is skipped
    later = np.linspace(t_end, joined.tf_s, 50)
    np.testing.assert_allclose(joined.sample_many(later), ref.sample_many(later - (t_end - left_at)), atol=1e-12)
    assert joined.tf_s == pytest.approx(ref.tf_s + t_end - left_at)


def test_the_start_join_climbs_from_the_ground_to_the_references_start_or_is_skipped_when_already_there() -> None:
    ref = Lemniscate([0, 0], 2.5, 3.0, 20.0, ramp_s=5.0)
    joined = join_into(ref, ref.t0_s, _vehicle(4.0, [0.0, 0.0, 0.0]), START_WITHIN_M)
    rows = joined.sample_many(np.linspace(4.0, joined.tf_s, 4001))
    assert rows[0, 2] == pytest.approx(0.0) and np.all(np.diff(rows[:, 2][rows[:, 2] < 2.5]) >= -1e-12)
    np.testing.assert_allclose(joined.end_m, ref.end_m, atol=1e-12)
    assert joined.tf_s == pytest.approx(4.0 + max(2.0, 1.875 * 2.5 / JOIN_SPEED_M_S) + ref.duration_s)
    near = join_into(ref, ref.t0_s, _vehicle(4.0, [0.05, 0.0, 2.5]), START_WITHIN_M)
    assert (near.t0_s, near.tf_s) == (4.0, 4.0 + ref.duration_s)
    np.testing.assert_array_equal(near.sample_many(np.array([9.0])), ref.sample_many(np.array([5.0])))
