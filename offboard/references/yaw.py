"""Yaw profiles ψ_d(t) for any path: constant, linear, and facing the direction of travel.

A profile is bound to its path (``bind(t0_s, tf_s, path_many)``) by the reference that uses it, then gives
``yaw_many(t_s, rows) -> (yaw_rad (N,), yaw_rate_rad_s (N,))`` from the times and the path's rows (position,
velocity, acceleration, jerk in the ``SAMPLE_*`` layout, paper frame). ψ is the paper's heading: from north
towards east, rad; values are wrapped into [−π, π), rates are rad/s.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

PathRows = Callable[[np.ndarray], np.ndarray]


def wrap_rad(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped into [−π, π)."""
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def smoothstep(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The quintic smoothstep ``S(u) = 10u³ − 15u⁴ + 6u⁵`` on ``u`` clipped to [0, 1], and S', S'', S'''.

    S rises from 0 to 1 with S' = S'' = 0 at both ends (the minimum-jerk shape)."""
    u = np.clip(u, 0.0, 1.0)
    u2 = u * u
    return (u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - u) ** 2,
            60.0 * u * (1.0 - 3.0 * u + 2.0 * u2), 60.0 * (1.0 - 6.0 * u + 6.0 * u2))


class YawProfile(ABC):
    """ψ_d(t) and ψ̇_d(t) along a path."""

    def bind(self, t0_s: float, tf_s: float, path_many: PathRows) -> YawProfile:
        """This profile for a path defined on ``[t0_s, tf_s]`` whose rows ``path_many(t)`` gives."""
        return self

    @abstractmethod
    def yaw_many(self, t_s: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(ψ_d (N,), ψ̇_d (N,))`` in rad and rad/s at times ``t_s`` with the path's ``rows`` (N, ≥ 9)."""


@dataclass(frozen=True)
class ConstantYaw(YawProfile):
    """ψ_d = ``yaw_rad`` throughout, ψ̇_d = 0."""

    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.yaw_rad):
            raise ValueError(f"yaw_rad must be finite, got {self.yaw_rad}")

    def yaw_many(self, t_s: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.full(len(t_s), float(self.yaw_rad)), np.zeros(len(t_s))


@dataclass(frozen=True)
class LinearYaw(YawProfile):
    """ψ_d from ``start_rad`` at the path's start to ``end_rad`` at its end at a constant rate (turns of more
    than π are allowed: ``end_rad`` is not wrapped); held outside the path's interval.

    Give ``rate_rad_s`` instead of ``end_rad`` for a constant rate from the start (then ``end_rad`` follows).
    """

    start_rad: float = 0.0
    end_rad: float | None = None
    rate_rad_s: float | None = None
    t0_s: float = 0.0
    tf_s: float = 0.0

    def __post_init__(self) -> None:
        if (self.end_rad is None) == (self.rate_rad_s is None):
            raise ValueError("a linear yaw needs exactly one of end_rad and rate_rad_s")
        for name in ("start_rad", "end_rad", "rate_rad_s"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v}")

    def bind(self, t0_s: float, tf_s: float, path_many: PathRows) -> LinearYaw:
        return LinearYaw(self.start_rad, self.end_rad, self.rate_rad_s, t0_s, tf_s)

    @property
    def turn_rate_rad_s(self) -> float:
        """ψ̇_d inside the bound interval, rad/s (``rate_rad_s``, or the turn over the interval; 0 for none)."""
        if self.rate_rad_s is not None:
            return self.rate_rad_s
        assert self.end_rad is not None
        T = self.tf_s - self.t0_s
        return (self.end_rad - self.start_rad) / T if T > 0.0 else 0.0

    def yaw_many(self, t_s: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T = self.tf_s - self.t0_s
        rate = self.turn_rate_rad_s
        tc = np.clip(t_s, self.t0_s, self.tf_s)
        inside = (t_s >= self.t0_s) & (t_s <= self.tf_s) & (T > 0.0)
        return wrap_rad(self.start_rad + rate * (tc - self.t0_s)), np.where(inside, rate, 0.0)


@dataclass(frozen=True)
class TravelYaw(YawProfile):
    """ψ_d faces the horizontal velocity, ``atan2(v_east, v_north)``, with ψ̇_d = (v_n a_e − v_e a_n)/|v_h|².

    Low speed: where the horizontal speed is below ``min_speed_m_s`` (starts, stops, a vertical climb) the
    direction of travel is not defined. There the heading turns from the last heading of travel to the next one
    (the shorter way) with the minimum-jerk shape over the slow interval, so that a vehicle stopping at a corner
    turns in place; before the first motion it holds the first heading of travel, after the last the last one.
    A path that never reaches ``min_speed_m_s`` keeps ``yaw_rad``. The heading is continuous; its rate may step
    where the speed crosses ``min_speed_m_s``.
    """

    min_speed_m_s: float = 0.3
    yaw_rad: float = 0.0
    # filled by bind: (t_start, t_end, yaw_start, turn) per slow interval, and the headings to hold
    _blends: tuple[tuple[float, float, float, float], ...] = field(default=(), repr=False)
    _bounds: tuple[float, float] = field(default=(0.0, 0.0), repr=False)
    _hold: tuple[float, float] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_speed_m_s) and self.min_speed_m_s > 0.0):
            raise ValueError(f"min_speed_m_s must be > 0, got {self.min_speed_m_s}")

    def bind(self, t0_s: float, tf_s: float, path_many: PathRows) -> TravelYaw:
        n = int(min(200_001, max(2, math.ceil((tf_s - t0_s) / 0.01) + 1)))
        t = np.linspace(t0_s, tf_s, n)
        rows = path_many(t)
        v = rows[:, 3:5]
        fast = np.hypot(v[:, 0], v[:, 1]) >= self.min_speed_m_s
        if not np.any(fast):
            return TravelYaw(self.min_speed_m_s, self.yaw_rad, ((t0_s, tf_s, self.yaw_rad, 0.0),), (t0_s, tf_s),
                             (self.yaw_rad, self.yaw_rad))
        heading = np.arctan2(v[:, 1], v[:, 0])
        blends: list[tuple[float, float, float, float]] = []
        first, last = int(np.argmax(fast)), int(n - 1 - np.argmax(fast[::-1]))
        hold = (float(heading[first]), float(heading[last]))
        if first > 0:  # slow start: hold the first heading of travel up to the first fast point
            blends.append((t0_s, float(t[first]), hold[0], 0.0))
        i = first
        while i < last:
            if fast[i + 1]:
                i += 1
                continue
            j = i + 1
            while not fast[j]:
                j += 1
            a, b = float(heading[i]), float(heading[j])
            blends.append((float(t[i]), float(t[j]), a, float(wrap_rad(b - a))))
            i = j
        if last < n - 1:
            blends.append((float(t[last]), tf_s, hold[1], 0.0))
        return TravelYaw(self.min_speed_m_s, self.yaw_rad, tuple(blends), (t0_s, tf_s), hold)

    def yaw_many(self, t_s: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._hold is None:
            raise ValueError("TravelYaw must be bound to its path (bind) before it is sampled")
        vn, ve, an, ae = rows[:, 3], rows[:, 4], rows[:, 6], rows[:, 7]
        speed2 = vn * vn + ve * ve
        yaw = np.arctan2(ve, vn)
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.where(speed2 > 0.0, (vn * ae - ve * an) / np.where(speed2 > 0.0, speed2, 1.0), 0.0)
        for ta, tb, start, turn in self._blends:
            m = (t_s >= ta) & (t_s <= tb)
            if np.any(m):
                T = tb - ta
                s, ds, _, _ = smoothstep((t_s[m] - ta) / T)
                yaw[m] = start + turn * s
                rate[m] = turn * ds / T
        t0, tf = self._bounds
        before, after = t_s < t0, t_s > tf
        yaw[before], rate[before] = self._hold[0], 0.0
        yaw[after], rate[after] = self._hold[1], 0.0
        return wrap_rad(yaw), rate
