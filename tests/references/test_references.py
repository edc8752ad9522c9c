"""Every reference of ``offboard.references``: derivatives, continuity, ramps, limits, yaw profiles, tables."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from offboard.references import (
    Chain,
    Circle,
    ConstantYaw,
    Lemniscate,
    LinearYaw,
    MinimumJerk,
    Reference,
    TableError,
    TableReference,
    TravelYaw,
    quintic_join,
    read_table_csv,
    waypoints,
)

SQUARE = [[0, 0, 2], [4, 0, 2], [4, 4, 2], [0, 4, 2], [0, 0, 2]]
H = 1e-4


def _table() -> np.ndarray:
    t = np.linspace(0.0, 10.0, 51)
    return np.column_stack([t, 2 * np.sin(t / 3), 2 * np.cos(t / 3), 0.1 * t, 0.2 * t])


REFERENCES = {
    "minimum_jerk_travel_yaw": lambda: MinimumJerk([0, 0, 0], [3, 4, 5], 0.0, 20.0, yaw=TravelYaw()),
    "waypoints_through": lambda: waypoints(SQUARE, max_speed_m_s=1.0, yaw=LinearYaw(0.0, 2.0)),
    "waypoints_stopping": lambda: waypoints(SQUARE, durations_s=[4, 4, 4, 4], stop_s=1.0, yaw=TravelYaw()),
    "circle": lambda: Circle([1, 2], 2.0, 3.0, 12.0, laps=2, ramp_s=4.0, yaw=TravelYaw(), clockwise=True),
    "lemniscate": lambda: Lemniscate([0, 0], 2.0, 3.0, 20.0, laps=1.5, ramp_s=5.0, yaw=TravelYaw()),
    "csv_spline": lambda: TableReference(_table()),
    "moved_chain": lambda: Chain([
        quintic_join(0.0, np.zeros((3, 3)), 3.0, np.array([[3, 0, 2], [0, 0, 0], [0, 0, 0.0]])),
        Circle([0, 0], 2.0, 3.0, 12.0, ramp_s=4.0).moved(delay_s=3.0)]),
}


def _interior_times(ref: Reference, n: int = 400) -> np.ndarray:
    return np.linspace(ref.t0_s + 0.01, ref.tf_s - 0.01, n)


def _finite_differences(ref: Reference, t: np.ndarray, h: float = H) -> tuple[np.ndarray, np.ndarray]:
    """(N, 9) central differences of (position, velocity, acceleration) and (N,) of the unwrapped yaw."""
    plus, minus = ref.sample_many(t + h), ref.sample_many(t - h)
    d = (plus[:, 0:9] - minus[:, 0:9]) / (2 * h)
    dyaw = np.angle(np.exp(1j * (plus[:, 12] - minus[:, 12]))) / (2 * h)
    return d, dyaw


def _away_from(t: np.ndarray, breaks: np.ndarray, margin: float) -> np.ndarray:
    return np.all(np.abs(t[:, None] - breaks[None, :]) > margin, axis=1) if breaks.size else np.ones(t.size, bool)


@pytest.mark.parametrize("name", REFERENCES)
def test_velocity_acceleration_jerk_and_yaw_rate_are_the_derivatives_of_position_and_yaw(name: str) -> None:
    ref = REFERENCES[name]()
    assert isinstance(ref, Reference)
    t = _interior_times(ref)
    rows = ref.sample_many(t)
    d, dyaw = _finite_differences(ref, t)
    # the jerk of piecewise quintics and the yaw rate of the travel profile may step at a knot or a threshold:
    # compare jerk and yaw rate away from those
    breaks = np.array(getattr(ref, "knots_s", []), dtype=float)
    if isinstance(ref, Chain):
        breaks = np.array([3.0])
    smooth = _away_from(t, breaks, 2 * H)
    np.testing.assert_allclose(d[:, 0:3], rows[:, 3:6], atol=1e-6)
    np.testing.assert_allclose(d[:, 3:6], rows[:, 6:9], atol=1e-5)
    np.testing.assert_allclose(d[smooth, 6:9], rows[smooth, 9:12], atol=1e-4)
    yaw_smooth = smooth & (np.abs(dyaw - rows[:, 13]) < 1e-3 + 1e-3 * np.abs(rows[:, 13]))
    assert yaw_smooth.mean() > 0.97, f"yaw rate off the yaw's derivative at {np.sum(~yaw_smooth)} of {t.size} times"


@pytest.mark.parametrize("name", REFERENCES)
def test_sample_is_the_row_of_sample_many_and_the_reference_holds_outside_its_interval(name: str) -> None:
    ref = REFERENCES[name]()
    s = ref.sample(0.5 * (ref.t0_s + ref.tf_s))
    row = ref.sample_many(np.array([0.5 * (ref.t0_s + ref.tf_s)]))[0]
    np.testing.assert_array_equal(np.concatenate([*s[:4], [s.yaw_rad, s.yaw_rate_rad_s]]), row)
    after = ref.sample_many(np.array([ref.tf_s + 1.0, ref.tf_s + 100.0]))
    np.testing.assert_allclose(after[:, 0:3], [ref.end_m, ref.end_m], atol=1e-12)
    assert not after[:, 3:12].any() and not after[:, 13].any()
    before = ref.sample(ref.t0_s - 5.0)
    np.testing.assert_allclose(before.position_m, ref.start_m, atol=1e-12)


def test_waypoints_through_are_continuous_in_position_velocity_and_acceleration_at_every_join() -> None:
    ref = waypoints(SQUARE, durations_s=[3.0, 5.0, 3.0, 4.0])
    for knot in ref.knots_s[1:-1]:
        left, right = ref.sample_many(np.array([knot - 1e-9, knot + 1e-9]))
        np.testing.assert_allclose(left[0:9], right[0:9], atol=1e-6)
    # it passes through every waypoint at its time, and rests at both ends
    np.testing.assert_allclose(ref.sample_many(ref.knots_s)[:, 0:3], SQUARE, atol=1e-9)
    for t in (ref.t0_s, ref.tf_s):
        s = ref.sample(t)
        assert np.abs(s.velocity_m_s).max() < 1e-9 and np.abs(s.acceleration_m_s2).max() < 1e-9
    # and does not stop at the inner ones
    assert np.linalg.norm(ref.sample(ref.knots_s[2]).velocity_m_s) > 0.3


def test_minimum_jerk_spline_has_less_jerk_than_stopping_at_each_waypoint_in_the_same_time() -> None:
    through = waypoints(SQUARE, durations_s=[4, 4, 4, 4])
    stopping = waypoints(SQUARE, durations_s=[4, 4, 4, 4], stop_s=0.0)
    t = np.linspace(0.0, 16.0, 16001)
    cost = [float(np.sum(r.sample_many(t)[:, 9:12] ** 2)) for r in (through, stopping)]
    assert cost[0] < 0.5 * cost[1]


def test_a_speed_limit_is_met_exactly_through_the_waypoints_and_by_each_stopping_move() -> None:
    for stop in (None, 1.0):
        ref = waypoints(SQUARE, max_speed_m_s=0.8, stop_s=stop)
        peak = ref.peak_values(20001)["speed_m_s"][0]
        assert peak == pytest.approx(0.8, rel=2e-3), stop
    ref = waypoints(SQUARE, max_speed_m_s=5.0, max_acceleration_m_s2=0.5)
    t = np.linspace(ref.t0_s, ref.tf_s, 20001)
    assert np.linalg.norm(ref.sample_many(t)[:, 6:9], axis=1).max() == pytest.approx(0.5, rel=2e-3)


def test_stopping_waypoints_rest_at_each_corner_for_the_stop() -> None:
    ref = waypoints(SQUARE, durations_s=[4, 4, 4, 4], stop_s=1.5)
    assert ref.tf_s == pytest.approx(16.0 + 3 * 1.5)
    for k in range(1, 4):
        arrive = 4.0 * k + 1.5 * (k - 1)
        rows = ref.sample_many(np.linspace(arrive, arrive + 1.5, 7))
        np.testing.assert_allclose(rows[:, 0:3], np.tile(SQUARE[k], (7, 1)), atol=1e-9)
        assert np.abs(rows[:, 3:9]).max() < 1e-9
        assert np.abs(rows[:-1, 9:12]).max() < 1e-9  # (the next move starts with its jerk step)


@pytest.mark.parametrize("make", [lambda: Circle([0, 0], 1.0, 2.0, 10.0, laps=1.25, ramp_s=3.0),
                                  lambda: Lemniscate([1, 1], 3.0, 2.0, 10.0, laps=2, ramp_s=3.0)],
                         ids=["circle", "lemniscate"])
def test_closed_curves_ramp_in_from_rest_and_ramp_out_to_rest(make) -> None:
    ref = make()
    assert ref.tf_s == pytest.approx(ref.laps * ref.period_s + ref.ramp_s)
    for t in (ref.t0_s, ref.tf_s):
        s = ref.sample(t)
        for v in (s.velocity_m_s, s.acceleration_m_s2, s.jerk_m_s3):
            assert np.abs(v).max() < 1e-9
    # full speed between the ramps: the circle's R ω, the lemniscate's R ω |(cos θ, cos 2θ)| at its crossing
    w = 2 * math.pi / ref.period_s
    mid = ref.sample_many(np.linspace(ref.t0_s + ref.ramp_s, ref.tf_s - ref.ramp_s, 2001))
    speed = np.linalg.norm(mid[:, 3:6], axis=1)
    expected = ref.radius_m * w * (1.0 if isinstance(ref, Circle) else math.sqrt(2.0))
    assert speed.max() == pytest.approx(expected, rel=1e-3)
    # flat, at its height
    np.testing.assert_allclose(ref.sample_many(np.linspace(ref.t0_s, ref.tf_s, 50))[:, 2], ref.center_m[2])


def test_circle_direction_and_start_angle() -> None:
    cw = Circle([0, 0], 0.0, 1.0, 8.0, ramp_s=2.0, clockwise=True, start_angle_rad=math.pi / 2)
    np.testing.assert_allclose(cw.start_m, [0.0, 1.0, 0.0], atol=1e-12)  # east of the centre
    later = cw.sample(cw.t0_s + 3.0).position_m
    assert later[0] < 0.0  # clockwise seen from above: east → south
    ccw = Circle([0, 0], 0.0, 1.0, 8.0, ramp_s=2.0)
    assert ccw.sample(ccw.t0_s + 3.0).position_m[1] < 0.0  # north → west


def test_travel_yaw_faces_the_velocity_holds_at_rest_and_turns_during_a_stop() -> None:
    ref = waypoints(SQUARE, durations_s=[4, 4, 4, 4], stop_s=2.0, yaw=TravelYaw(min_speed_m_s=0.2))
    rows = ref.sample_many(np.linspace(ref.t0_s, ref.tf_s, 4001))
    fast = np.hypot(rows[:, 3], rows[:, 4]) > 0.2
    heading = np.arctan2(rows[fast, 4], rows[fast, 3])
    np.testing.assert_allclose(np.angle(np.exp(1j * (rows[fast, 12] - heading))), 0.0, atol=1e-8)
    # at the very start (at rest) it already faces the first side (north), at the end the last (west)
    assert ref.sample(ref.t0_s).yaw_rad == pytest.approx(0.0, abs=1e-9)
    assert ref.sample(ref.tf_s).yaw_rad == pytest.approx(-math.pi / 2, abs=1e-6)
    # in the stop at the first corner it turns from north to east (+π/2), continuously
    corner = ref.sample_many(np.linspace(4.0, 6.0, 201))[:, 12]
    assert corner[0] == pytest.approx(0.0, abs=0.05) and corner[-1] == pytest.approx(math.pi / 2, abs=0.05)
    assert np.all(np.diff(corner) >= -1e-12)
    jumps = np.abs(np.angle(np.exp(1j * np.diff(rows[:, 12]))))
    assert jumps.max() < 0.05


def test_linear_yaw_turns_at_a_constant_rate_and_a_path_too_slow_keeps_its_yaw() -> None:
    ref = MinimumJerk([0, 0, 0], [1, 0, 0], 0.0, 10.0, yaw=LinearYaw(0.5, 0.5 + 4 * math.pi))
    rows = ref.sample_many(np.array([2.0, 7.0]))
    np.testing.assert_allclose(rows[:, 13], 0.4 * math.pi)
    assert ref.sample(10.0).yaw_rad == pytest.approx(0.5)
    crawl = MinimumJerk([0, 0, 0], [0.1, 0, 0], 0.0, 10.0, yaw=TravelYaw(min_speed_m_s=0.3, yaw_rad=1.0))
    assert np.all(crawl.sample_many(np.linspace(0, 10, 11))[:, 12] == 1.0)


def test_constant_yaw_minimum_jerk_is_the_paper_segment() -> None:
    ref = MinimumJerk([0, 0, 0], [20, 5, 10], 0.0, 60.0, yaw=ConstantYaw(0.3))
    rows = ref.sample_many(np.linspace(0, 60, 7))
    assert np.all(rows[:, 12] == 0.3) and not rows[:, 13].any()


def test_moved_reference_is_translated_and_delayed() -> None:
    base = Lemniscate([0, 0], 2.0, 3.0, 20.0, ramp_s=5.0)
    moved = base.starting_at([10.0, -1.0, 0.5], 100.0)
    np.testing.assert_allclose(moved.start_m, [10.0, -1.0, 0.5])
    assert (moved.t0_s, moved.tf_s) == (100.0, 100.0 + base.tf_s - base.t0_s)
    a, b = base.sample_many(np.array([7.0])), moved.sample_many(np.array([107.0]))
    np.testing.assert_allclose(b[0, 0:3] - a[0, 0:3], [10.0, -1.0, -1.5])
    np.testing.assert_array_equal(b[0, 3:], a[0, 3:])


def test_csv_finite_differences_approach_the_spline_on_a_dense_table(tmp_path: Path) -> None:
    t = np.linspace(0.0, 10.0, 1001)
    table = np.column_stack([t, np.sin(t), np.cos(t), 0.5 * t])
    fd = TableReference(table, method="finite_difference", rate_hz=100.0)
    spline = TableReference(table)
    q = np.linspace(1.0, 9.0, 101)
    a, b = fd.sample_many(q), spline.sample_many(q)
    np.testing.assert_allclose(a[:, 0:3], b[:, 0:3], atol=1e-4)
    np.testing.assert_allclose(a[:, 3:6], b[:, 3:6], atol=1e-3)
    np.testing.assert_allclose(a[:, 6:9], b[:, 6:9], atol=1e-2)
    # the spline's own derivatives: those of sin and cos
    np.testing.assert_allclose(b[:, 3:6], np.column_stack([np.cos(q), -np.sin(q), 0.5 + 0 * q]), atol=1e-6)


@pytest.mark.parametrize("text, problem", [
    ("0,0,0,0\n1,1,0,0\n1,2,0,0\n", "line 3: time 1 s does not increase"),
    ("t,x,y,z\n0,0,0,0\n", "needs at least two rows"),
    ("0,0,0,0\n1,nan,0,0\n", "line 2: not finite"),
    ("0,0,0,0\n1,1,oops,0\n", "line 2: not numbers"),
    ("0,0,0\n", "line 1: expected 4 or 5 columns"),
    ("0,0,0,0\n1,1,0,0,0.5\n", "line 2: 5 columns after lines of 4"),
])
def test_a_bad_table_names_the_file_and_the_line(tmp_path: Path, text: str, problem: str) -> None:
    path = tmp_path / "path.csv"
    path.write_text(text)
    with pytest.raises(TableError) as err:
        read_table_csv(path)
    assert str(err.value).startswith(f"{path}: ") and problem in str(err.value) and "\n" not in str(err.value)


def test_waypoints_refuse_bad_input_with_the_reason() -> None:
    with pytest.raises(ValueError, match="at least two waypoints"):
        waypoints([[0, 0, 0]], max_speed_m_s=1.0)
    with pytest.raises(ValueError, match="waypoint 1 is not finite"):
        waypoints([[0, 0, 0], [1, np.nan, 0]], max_speed_m_s=1.0)
    with pytest.raises(ValueError, match="either durations_s or max_speed_m_s"):
        waypoints([[0, 0, 0], [1, 0, 0]])
    with pytest.raises(ValueError, match="finite and > 0"):
        waypoints([[0, 0, 0], [1, 0, 0]], durations_s=[0.0])
