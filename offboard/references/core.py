"""What every reference shares: ``sample`` from ``sample_many``, its end points, and its moved forms.

``ReferenceBase`` implements the protocol of ``offboard.references.base`` from one method, ``sample_many``.
``Moved`` is any reference translated in space and shifted in time (the service flies a mission from where the
vehicle is, and later than it was written); ``Chain`` flies references one after another (a join, then the
mission). Paper frame (north, east, up), SI units.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from offboard.references.base import SAMPLE_POSITION, SAMPLE_SIZE, SAMPLE_YAW, SAMPLE_YAW_RATE, ReferenceSample


def as_times(t_s: np.ndarray | float) -> np.ndarray:
    """``t_s`` as a float (N,) array (a scalar becomes one element)."""
    if isinstance(t_s, np.ndarray) and t_s.ndim == 1 and t_s.dtype == np.float64:
        return t_s
    return np.atleast_1d(np.asarray(t_s, dtype=float)).reshape(-1)


class ReferenceBase(ABC):
    """A reference defined by ``sample_many``; ``t0_s`` and ``tf_s`` are attributes or properties of the subclass.

    Outside ``[t0_s, tf_s]`` a reference holds its end point (or its start point before ``t0_s``) with zero
    velocity, acceleration, jerk and yaw rate.
    """

    t0_s: float
    tf_s: float
    # True: meant to ask for more than the vehicle can do (a saturation test); the missions' tilt check skips it
    allow_saturation: bool = False

    @abstractmethod
    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        """The reference at each time of ``t_s`` (N,), s: (N, SAMPLE_SIZE) in the ``SAMPLE_*`` column layout."""

    def sample(self, t_s: float) -> ReferenceSample:
        """The reference at ``t_s`` (s): position (m), velocity (m/s), acceleration (m/s²), jerk (m/s³), yaw
        (rad), yaw rate (rad/s)."""
        return ReferenceSample.from_row(self.sample_many(np.array([float(t_s)]))[0])

    @property
    def duration_s(self) -> float:
        """``tf_s - t0_s``, s."""
        return float(self.tf_s - self.t0_s)

    @property
    def start_m(self) -> np.ndarray:
        """Position at ``t0_s`` (m, paper frame)."""
        return self.sample(self.t0_s).position_m.copy()

    @property
    def end_m(self) -> np.ndarray:
        """Position at ``tf_s`` (m, paper frame): where the reference holds after its end."""
        return self.sample(self.tf_s).position_m.copy()

    @property
    def start_yaw_rad(self) -> float:
        """ψ_d at ``t0_s``, rad."""
        return self.sample(self.t0_s).yaw_rad

    @property
    def end_yaw_rad(self) -> float:
        """ψ_d at ``tf_s``, rad."""
        return self.sample(self.tf_s).yaw_rad

    def moved(self, offset_m: np.ndarray | Sequence[float] = (0.0, 0.0, 0.0), delay_s: float = 0.0) -> Moved:
        """This reference translated by ``offset_m`` (m) and started ``delay_s`` (s) later."""
        return Moved(self, offset_m, delay_s)

    def starting_at(self, start_m: np.ndarray | Sequence[float], t0_s: float) -> Moved:
        """This reference translated so that it starts at ``start_m`` (m) at time ``t0_s`` (s)."""
        offset = np.asarray(start_m, dtype=float).reshape(3) - self.start_m
        return Moved(self, offset, float(t0_s) - self.t0_s)

    def peak_values(self, n_samples: int = 4001) -> dict[str, tuple[float, float]]:
        """Largest speed (m/s), horizontal acceleration (m/s²) and tilt ``atan2(|a_h|, g + a_up)`` (rad, with
        g = 9.81 m/s²) over ``[t0_s, tf_s]`` on ``n_samples`` evenly spaced times: ``{name: (value, t_s)}``."""
        t = np.linspace(self.t0_s, self.tf_s, max(2, n_samples)) if self.tf_s > self.t0_s else np.array([self.t0_s])
        rows = self.sample_many(t)
        speed = np.linalg.norm(rows[:, 3:6], axis=1)
        a_h = np.linalg.norm(rows[:, 6:8], axis=1)
        tilt = np.arctan2(a_h, 9.81 + rows[:, 8])
        return {name: (float(v[i]), float(t[i])) for name, v in
                (("speed_m_s", speed), ("horizontal_acceleration_m_s2", a_h), ("tilt_rad", tilt))
                for i in (int(np.argmax(v)),)}


class PathReference(ReferenceBase):
    """A position path (``_path_many``: the (N, SAMPLE_SIZE) rows with position to jerk filled) with a yaw profile
    bound to it (``self.yaw``, an ``offboard.references.yaw`` profile's ``bind`` result)."""

    yaw: Any

    @abstractmethod
    def _path_many(self, t: np.ndarray) -> np.ndarray:
        """Rows at the times ``t`` (N,), s, position to jerk filled and held outside ``[t0_s, tf_s]``."""

    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        t = as_times(t_s)
        out = self._path_many(t)
        out[:, SAMPLE_YAW], out[:, SAMPLE_YAW_RATE] = self.yaw.yaw_many(t, out)
        return out


class Moved(ReferenceBase):
    """``base`` translated by ``offset_m`` (m) and delayed by ``delay_s`` (s): position(t) = base(t - delay) +
    offset; velocity and the rest as the base's at ``t - delay``.

    Parameters
    ----------
    base : ReferenceBase
        The reference as written.
    offset_m : array_like (3,)
        Translation, m, paper frame.
    delay_s : float
        Time shift, s (positive: later).
    """

    def __init__(self, base: ReferenceBase, offset_m: np.ndarray | Sequence[float], delay_s: float) -> None:
        offset = np.asarray(offset_m, dtype=float).reshape(3)
        if not (np.all(np.isfinite(offset)) and np.isfinite(delay_s)):
            raise ValueError("a moved reference needs a finite offset and delay")
        if isinstance(base, Moved):  # one level: offsets and delays add
            offset, delay_s, base = offset + base.offset_m, float(delay_s) + base.delay_s, base.base
        self.base, self.offset_m, self.delay_s = base, offset, float(delay_s)
        self.t0_s = base.t0_s + self.delay_s
        self.tf_s = base.tf_s + self.delay_s

    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        rows = self.base.sample_many(as_times(t_s) - self.delay_s)
        rows[:, SAMPLE_POSITION] += self.offset_m
        return rows


class Chain(ReferenceBase):
    """References flown one after another: part ``i`` from its switch time to the next one's.

    Parameters
    ----------
    parts : sequence of ReferenceBase
        The references in order.
    switch_s : sequence of float, optional
        When each part after the first takes over (``len(parts) - 1`` increasing times, s). Default: each
        part's ``t0_s``, which must then be the previous part's ``tf_s`` (to 1 µs). With explicit times a part
        may be entered after its own start (a reference rejoined part-way).
    """

    def __init__(self, parts: Sequence[ReferenceBase], switch_s: Sequence[float] | None = None) -> None:
        if not parts:
            raise ValueError("a chain needs at least one reference")
        if switch_s is None:
            for a, b in itertools.pairwise(parts):
                if abs(a.tf_s - b.t0_s) > 1e-6:
                    raise ValueError(f"chained references must meet in time: one ends at {a.tf_s:g} s, the next "
                                     f"starts at {b.t0_s:g} s")
            switch_s = [p.t0_s for p in parts[1:]]
        starts = np.asarray(switch_s, dtype=float).reshape(-1)
        if starts.size != len(parts) - 1 or np.any(np.diff(starts) < 0.0) or not np.all(np.isfinite(starts)):
            raise ValueError(f"{len(parts)} chained references need {len(parts) - 1} increasing switch times")
        self.parts = list(parts)
        self.t0_s = parts[0].t0_s
        self.tf_s = parts[-1].tf_s
        self.switch_s = starts  # (len(parts) - 1,) s: when each part after the first takes over

    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        t = as_times(t_s)
        which = np.searchsorted(self.switch_s, t, side="right")
        out = np.empty((t.size, SAMPLE_SIZE))
        for i in np.unique(which):
            mask = which == i
            out[mask] = self.parts[int(i)].sample_many(t[mask])
        return out


def hold_outside(rows: np.ndarray, t: np.ndarray, t0_s: float, tf_s: float) -> None:
    """Zero the derivatives (velocity, acceleration, jerk, yaw rate) of the rows outside ``[t0_s, tf_s]``."""
    outside = (t < t0_s) | (t > tf_s)
    if np.any(outside):
        yaw = rows[outside, SAMPLE_YAW].copy()
        rows[np.ix_(outside, range(3, SAMPLE_SIZE))] = 0.0
        rows[outside, SAMPLE_YAW] = yaw
