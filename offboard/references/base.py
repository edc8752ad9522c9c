"""The reference protocol: what every reference (segment, waypoints, circle, lemniscate, CSV, hover) provides.

Everything is in the paper frame (north, east, up; see ``offboard.frames``) and SI units. A reference is defined on
``[t0_s, tf_s]`` and held at its end point (zero velocity, acceleration, jerk and yaw rate) outside it.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

# Column layout of ``Reference.sample_many``: position (3), velocity (3), acceleration (3), jerk (3), yaw, yaw rate.
SAMPLE_POSITION = slice(0, 3)
SAMPLE_VELOCITY = slice(3, 6)
SAMPLE_ACCELERATION = slice(6, 9)
SAMPLE_JERK = slice(9, 12)
SAMPLE_YAW = 12
SAMPLE_YAW_RATE = 13
SAMPLE_SIZE = 14


class ReferenceSample(NamedTuple):
    """One sample of a reference at time t.

    Attributes
    ----------
    position_m : ndarray (3,)
        ζ_d = (north, east, up), m.
    velocity_m_s : ndarray (3,)
        ζ̇_d, m/s.
    acceleration_m_s2 : ndarray (3,)
        ζ̈_d, m/s².
    jerk_m_s3 : ndarray (3,)
        d³ζ_d/dt³, m/s³.
    yaw_rad : float
        ψ_d, rad (the paper's ψ: heading from north towards east, as PX4's yaw).
    yaw_rate_rad_s : float
        ψ̇_d, rad/s.
    """

    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    jerk_m_s3: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float

    @staticmethod
    def from_row(row: np.ndarray) -> ReferenceSample:
        """From one (SAMPLE_SIZE,) row in ``sample_many``'s layout."""
        return ReferenceSample(row[SAMPLE_POSITION], row[SAMPLE_VELOCITY], row[SAMPLE_ACCELERATION],
                               row[SAMPLE_JERK], float(row[SAMPLE_YAW]), float(row[SAMPLE_YAW_RATE]))


@runtime_checkable
class Reference(Protocol):
    """What the law, the offline simulation and the service accept as a reference."""

    @property
    def t0_s(self) -> float:
        """Start time, s."""
        ...

    @property
    def tf_s(self) -> float:
        """End time, s; the reference holds its end point after it."""
        ...

    def sample(self, t_s: float) -> ReferenceSample:
        """The reference at ``t_s`` (s)."""
        ...

    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        """The reference at each of ``t_s`` (N,): (N, SAMPLE_SIZE) in the ``SAMPLE_*`` column layout."""
        ...
