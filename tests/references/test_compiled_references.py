"""The compiled reference programs sample exactly what ``sample_many`` samples (offboard.references.compiled)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offboard.references import (
    Chain,
    Circle,
    ConstantYaw,
    Lemniscate,
    LinearYaw,
    MinimumJerk,
    TableReference,
    TravelYaw,
    hover,
    quintic_join,
    waypoints,
)
from offboard.references.base import SAMPLE_SIZE
from offboard.references.compiled import ROW_OFFSET, reference_program, row_program, sample_program


def _paper_segment() -> MinimumJerk:
    return MinimumJerk(np.array([0.0, 0.0, 1.0]), np.array([2.0, -1.0, 3.0]), 0.0, 20.0, 0.3)


def _join_then(reference, t_join: float = 3.0, at_s: float = 0.0):
    """What the service flies: a quintic join from the vehicle's state, then the reference delayed (join_into)."""
    target = reference.sample(at_s)
    start = np.array([[0.4, -0.2, 0.1], [0.3, 0.1, -0.2], [0.0, 0.0, 0.0]])
    join = quintic_join(t_join - 2.5, start,
                        t_join, np.array([target.position_m, target.velocity_m_s, target.acceleration_m_s2]),
                        LinearYaw(0.1, target.yaw_rad + 2 * math.pi))
    return Chain([join, reference.moved(delay_s=t_join - at_s)], [t_join])


REFERENCES = {
    "hover": hover(np.array([0.5, -0.25, 1.5]), -2.0),
    "paper segment": _paper_segment(),
    "segment with linear yaw": MinimumJerk(np.zeros(3), np.ones(3), 1.0, 6.0, yaw=LinearYaw(0.5, 4.0)),
    "segment with another constant yaw": MinimumJerk(np.zeros(3), np.ones(3), 1.0, 6.0, yaw=ConstantYaw(1.25)),
    "segment with a yaw rate": MinimumJerk(np.zeros(3), np.ones(3), 1.0, 6.0, yaw=LinearYaw(3.0, rate_rad_s=0.7)),
    "moved segment": _paper_segment().moved([0.3, -7.0, 0.125], 12.345),
    "moved twice": _paper_segment().moved([1.0, 2.0, 3.0], 1.5).moved([0.1, 0.2, 0.3], 2.25),
    "join then segment": _join_then(_paper_segment()),
    "rejoined part-way": _join_then(_paper_segment(), 30.0, 7.5),
    "waypoints through": waypoints(np.array([[0, 0, 1], [2, 1, 2], [4, -1, 2], [0, 0, 1.0]]), max_speed_m_s=1.5,
                                   yaw=LinearYaw(0.0, 1.0)),
    "waypoints stopping": waypoints(np.array([[0, 0, 1], [1, 1, 1], [2, 0, 1.0]]), durations_s=np.array([2.0, 3.0]),
                                    stop_s=1.0, t0_s=4.0),
    "moved chain": _join_then(_paper_segment()).moved([0.5, 0.5, -0.5], 4.0),
    "chain of chains": Chain([_join_then(hover(np.ones(3))), _join_then(_paper_segment(), 40.0)], [10.0]),
    "circle": Circle(np.array([1.0, -2.0]), 1.5, 2.0, 8.0),
    "circle clockwise, part-lap, linear yaw": Circle(np.array([0.5, 0.5]), 2.0, 1.25, 5.0, laps=2.3, ramp_s=1.7,
                                                     t0_s=3.0, yaw=LinearYaw(0.2, 7.0), start_angle_rad=2.1,
                                                     clockwise=True),
    "figure-eight": Lemniscate(np.zeros(2), 1.0, 1.5, 10.0, laps=2.0),
    "figure-eight with a yaw rate": Lemniscate(np.array([3.0, 4.0]), 2.5, 0.8, 6.0, laps=1.5, ramp_s=2.0,
                                               t0_s=-1.0, yaw=LinearYaw(-1.0, rate_rad_s=0.3)),
    "join then figure-eight": _join_then(Lemniscate(np.zeros(2), 1.0, 1.5, 10.0, laps=2.0), 4.0, 2.0),
    "moved circle": Circle(np.zeros(2), 1.0, 1.0, 4.0).moved([5.0, 0.0, 0.5], 30.0),
}


def _times(reference) -> np.ndarray:
    rng = np.random.default_rng(7)
    lo, hi = reference.t0_s - 5.0, reference.tf_s + 5.0
    edges = [reference.t0_s, reference.tf_s]
    for part in getattr(reference, "parts", []):
        edges += [part.t0_s, part.tf_s]
    edges += list(getattr(reference, "switch_s", []))
    edges += list(getattr(reference, "knots_s", []))
    if hasattr(reference, "ramp_s"):  # where a closed curve's ramps end and begin
        edges += [reference.t0_s + reference.ramp_s, reference.tf_s - reference.ramp_s]
    edges = np.array(edges)
    near = np.concatenate([edges, np.nextafter(edges, -np.inf), np.nextafter(edges, np.inf)])
    return np.concatenate([rng.uniform(lo, hi, 2000), near, [-1e6, 1e6, 0.0, -0.0]])


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_a_program_samples_the_rows_of_sample_many_to_the_bit(name: str) -> None:
    reference = REFERENCES[name]
    program = reference_program(reference)
    assert program is not None, f"{name} has no program"
    times = _times(reference)
    expected = reference.sample_many(times)
    row = np.empty(SAMPLE_SIZE)
    for t, want in zip(times, expected, strict=True):
        assert sample_program(program, float(t), row)
        assert row.tobytes() == want.tobytes(), f"{name} at t = {t!r}: {row} != {want}"


_TABLE = np.column_stack([np.arange(8.0), np.arange(8.0) ** 2, np.zeros(8), np.ones(8)])
_LATER_TABLE = _TABLE + np.array([2.0, 0.0, 0.0, 0.0])  # starting at 2 s


@pytest.mark.parametrize("reference", [
    TableReference(_TABLE),
    MinimumJerk(np.zeros(3), np.ones(3), 0.0, 5.0, yaw=TravelYaw()),
    Circle(np.zeros(2), 1.0, 1.0, 4.0, yaw=TravelYaw()),
    Chain([quintic_join(0.0, np.zeros((3, 3)), 2.0, np.ones((3, 3))), TableReference(_LATER_TABLE)]),
], ids=["table", "travel yaw", "circle facing its travel", "chain into a table"])
def test_a_reference_with_a_piece_the_programs_do_not_know_has_no_program(reference) -> None:
    assert reference_program(reference) is None


def test_a_time_that_is_not_finite_selects_no_leaf() -> None:
    program = reference_program(_join_then(_paper_segment()))
    assert program is not None
    row = np.empty(SAMPLE_SIZE)
    assert not sample_program(program, math.nan, row)


def test_a_row_program_samples_its_row_at_any_time() -> None:
    program = row_program()
    row_in = np.arange(SAMPLE_SIZE, dtype=float) - 3.5
    program[ROW_OFFSET:ROW_OFFSET + SAMPLE_SIZE] = row_in
    row = np.empty(SAMPLE_SIZE)
    for t in (-10.0, 0.0, 123.456):
        assert sample_program(program, t, row)
        assert row.tobytes() == row_in.tobytes()
