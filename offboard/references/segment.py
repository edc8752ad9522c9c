"""Polynomial references: Section V's minimum-jerk segment, hover, and piecewise quintics (joins, waypoints).

``MinimumJerk`` keeps the compiled quintic ``min_jerk_sample`` that the replication of the paper has always used
(its numbers are the Octave listing's); ``PiecewiseQuintic`` holds any sequence of quintic pieces, built by
``quintic_join`` (position, velocity and acceleration given at both ends) and by ``offboard.references.waypoints``.
Paper frame (north, east, up), SI units.
"""

from __future__ import annotations

import math

import numpy as np

from offboard._jit import njit
from offboard.references.base import SAMPLE_SIZE, SAMPLE_YAW, SAMPLE_YAW_RATE
from offboard.references.core import PathReference, ReferenceBase, as_times, hold_outside
from offboard.references.yaw import ConstantYaw, YawProfile

# Packed minimum-jerk segment for compiled code: (start_m[3], end_m[3], t0_s, tf_s, yaw_rad)
REFERENCE_SIZE = 9


@njit(cache=True)
def min_jerk_sample(packed: np.ndarray, t: float) -> np.ndarray:
    """Sample the quintic ``p0 + (pf - p0)(10s³ - 15s⁴ + 6s⁵)``, ``s = (t - t0)/(tf - t0)``, held outside [t0, tf].

    Returns (12,): position (m), velocity (m/s), acceleration (m/s²), jerk (m/s³). With ``tf == t0`` (or
    ``p0 == pf``) it is a constant (hover) reference.
    """
    out = np.zeros(12)
    t0, tf = packed[6], packed[7]
    T = tf - t0
    if T <= 0.0:
        s = 1.0
        inside = False
    else:
        s = (t - t0) / T
        inside = 0.0 <= s <= 1.0
        if s <= 0.0:
            s = 0.0
        elif s >= 1.0:
            s = 1.0
    s2 = s * s
    s3 = s2 * s
    shape = s3 * (10.0 - 15.0 * s + 6.0 * s2)
    if inside:
        d1 = 30.0 * s2 * (1.0 - s) ** 2 / T
        d2 = 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2) / (T * T)
        d3 = 60.0 * (1.0 - 6.0 * s + 6.0 * s2) / (T * T * T)
    else:
        d1 = 0.0
        d2 = 0.0
        d3 = 0.0
    for i in range(3):
        delta = packed[3 + i] - packed[i]
        out[i] = packed[i] + delta * shape
        out[3 + i] = delta * d1
        out[6 + i] = delta * d2
        out[9 + i] = delta * d3
    return out


@njit(cache=True)
def min_jerk_sample_many(packed: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``min_jerk_sample`` at each of ``t`` (N,) with the constant yaw ``packed[8]``: (N, SAMPLE_SIZE) rows
    (ψ̇_d = 0), the very same numbers."""
    out = np.zeros((t.shape[0], SAMPLE_SIZE))
    for i in range(t.shape[0]):
        out[i, :12] = min_jerk_sample(packed, t[i])
        out[i, SAMPLE_YAW] = packed[8]
    return out


class MinimumJerk(ReferenceBase):
    """Minimum-jerk (quintic) move from ``start_m`` at ``t0_s`` to ``end_m`` at ``tf_s``, zero velocity and
    acceleration at both ends, held at ``end_m`` after ``tf_s`` (and at ``start_m`` before ``t0_s``).

    The jerk is discontinuous at both ends (as for any quintic with these boundary conditions).

    Parameters
    ----------
    start_m, end_m : array_like (3,)
        End points, m, paper frame.
    t0_s, tf_s : float
        Start and end times, s (``t0_s <= tf_s``; equal: a hover).
    yaw_rad : float
        ψ_d, rad, when ``yaw`` is not given.
    yaw : YawProfile, optional
        ψ_d along the move instead of the constant ``yaw_rad``.
    """

    def __init__(self, start_m: np.ndarray, end_m: np.ndarray, t0_s: float, tf_s: float, yaw_rad: float = 0.0,
                 yaw: YawProfile | None = None) -> None:
        start = np.asarray(start_m, dtype=float).reshape(3)
        end = np.asarray(end_m, dtype=float).reshape(3)
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(end))):
            raise ValueError("minimum-jerk end points must be finite")
        if not (math.isfinite(t0_s) and math.isfinite(tf_s)) or tf_s < t0_s:
            raise ValueError(f"minimum-jerk times must satisfy t0_s <= tf_s, got {t0_s} and {tf_s}")
        self._start_m, self._end_m = start, end
        self.t0_s, self.tf_s, self.yaw_rad = float(t0_s), float(tf_s), float(yaw_rad)
        self.packed = np.concatenate([start, end, [self.t0_s, self.tf_s, self.yaw_rad]])
        self.yaw = (ConstantYaw(self.yaw_rad) if yaw is None else yaw).bind(self.t0_s, self.tf_s, self._path_many)
        # ψ_d = packed[8] in the compiled rows unless a profile says otherwise
        self._constant_yaw = isinstance(self.yaw, ConstantYaw) and self.yaw.yaw_rad == self.yaw_rad

    def __repr__(self) -> str:
        return (f"MinimumJerk(start_m={self._start_m.tolist()}, end_m={self._end_m.tolist()}, t0_s={self.t0_s:g}, "
                f"tf_s={self.tf_s:g}, yaw={self.yaw!r})")

    @property
    def start_m(self) -> np.ndarray:
        return self._start_m

    @property
    def end_m(self) -> np.ndarray:
        return self._end_m

    def _path_many(self, t: np.ndarray) -> np.ndarray:
        return min_jerk_sample_many(self.packed, t)

    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        t = as_times(t_s)
        out = min_jerk_sample_many(self.packed, t)
        if not self._constant_yaw:
            out[:, SAMPLE_YAW], out[:, SAMPLE_YAW_RATE] = self.yaw.yaw_many(t, out)
        return out

    @property
    def constant_yaw(self) -> bool:
        """True when ψ_d is the constant ``yaw_rad``."""
        return self._constant_yaw

    def shifted(self, start_m: np.ndarray, t0_s: float) -> MinimumJerk:
        """The same move (same displacement and duration) started from ``start_m`` at ``t0_s``."""
        start = np.asarray(start_m, dtype=float).reshape(3)
        return MinimumJerk(start, start + (self.end_m - self.start_m), t0_s, t0_s + (self.tf_s - self.t0_s),
                           self.yaw_rad, None if self.constant_yaw else self.yaw)


def hover(position_m: np.ndarray, yaw_rad: float = 0.0) -> MinimumJerk:
    """A constant reference at ``position_m`` (m, paper frame) with heading ``yaw_rad``."""
    p = np.asarray(position_m, dtype=float).reshape(3)
    return MinimumJerk(p, p, 0.0, 0.0, yaw_rad)


def quintic_coefficients(duration_s: float, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Coefficients c0..c5 (6, 3) of ``p(τ) = Σ c_k τ^k`` on ``[0, duration_s]`` with position, velocity and
    acceleration ``start = (p0, v0, a0)`` at τ = 0 and ``end = (p1, v1, a1)`` at τ = duration (each (3, 3))."""
    T = float(duration_s)
    p0, v0, a0 = start
    p1, v1, a1 = end
    A = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    rhs = np.array([p1 - (p0 + v0 * T + 0.5 * a0 * T * T), v1 - (v0 + a0 * T), a1 - a0])
    c345 = np.linalg.solve(A, rhs)
    return np.vstack([p0, v0, 0.5 * a0, c345])


class PiecewiseQuintic(PathReference):
    """Quintic pieces in time: piece k is ``Σ_j coefficients[k, j] (t − knots[k])^j`` on ``[knots[k], knots[k+1]]``.

    Held at its end points outside ``[knots[0], knots[-1]]``.

    Parameters
    ----------
    knots_s : ndarray (K + 1,)
        Strictly increasing times, s.
    coefficients : ndarray (K, 6, 3)
        Per piece and power, the coefficients for north, east, up (m/s^j).
    yaw : YawProfile, optional
        ψ_d along the path (default: constant 0).
    """

    def __init__(self, knots_s: np.ndarray, coefficients: np.ndarray, yaw: YawProfile | None = None) -> None:
        knots = np.asarray(knots_s, dtype=float)
        c = np.asarray(coefficients, dtype=float)
        if knots.ndim != 1 or knots.size < 2 or c.shape != (knots.size - 1, 6, 3):
            raise ValueError(f"piecewise quintic: {knots.size} knots need ({knots.size - 1}, 6, 3) coefficients, "
                             f"got {c.shape}")
        if not (np.all(np.isfinite(knots)) and np.all(np.isfinite(c))) or np.any(np.diff(knots) <= 0.0):
            raise ValueError("piecewise quintic: knots must be finite and strictly increasing")
        self.knots_s, self.coefficients = knots, c
        self.t0_s, self.tf_s = float(knots[0]), float(knots[-1])
        self.yaw = (yaw or ConstantYaw()).bind(self.t0_s, self.tf_s, self._path_many)

    def _path_many(self, t: np.ndarray) -> np.ndarray:
        tc = np.clip(t, self.t0_s, self.tf_s)
        k = np.clip(np.searchsorted(self.knots_s, tc, side="right") - 1, 0, self.knots_s.size - 2)
        tau = (tc - self.knots_s[k])[:, None]
        c = self.coefficients[k]  # (N, 6, 3)
        out = np.zeros((t.size, SAMPLE_SIZE))
        out[:, 0:3] = c[:, 0] + tau * (c[:, 1] + tau * (c[:, 2] + tau * (c[:, 3] + tau * (c[:, 4] + tau * c[:, 5]))))
        out[:, 3:6] = c[:, 1] + tau * (2 * c[:, 2] + tau * (3 * c[:, 3] + tau * (4 * c[:, 4] + tau * 5 * c[:, 5])))
        out[:, 6:9] = 2 * c[:, 2] + tau * (6 * c[:, 3] + tau * (12 * c[:, 4] + tau * 20 * c[:, 5]))
        out[:, 9:12] = 6 * c[:, 3] + tau * (24 * c[:, 4] + tau * 60 * c[:, 5])
        hold_outside(out, t, self.t0_s, self.tf_s)
        return out



def quintic_join(t0_s: float, start: np.ndarray, tf_s: float, end: np.ndarray,
                 yaw: YawProfile | None = None) -> PiecewiseQuintic:
    """One quintic from ``start = (p, v, a)`` at ``t0_s`` to ``end = (p, v, a)`` at ``tf_s`` (each (3, 3), SI)."""
    if not tf_s > t0_s:
        raise ValueError(f"a join needs tf_s > t0_s, got {t0_s:g} and {tf_s:g}")
    c = quintic_coefficients(tf_s - t0_s, np.asarray(start, float), np.asarray(end, float))
    return PiecewiseQuintic(np.array([t0_s, tf_s]), c[None], yaw)


def join_duration_s(distance_m: float, speed_m_s: float = 1.0, minimum_s: float = 2.0) -> float:
    """A duration for a rest-to-rest join over ``distance_m``: peak speed ``speed_m_s`` for a minimum-jerk move
    (1.875 × the mean speed), at least ``minimum_s``."""
    return max(minimum_s, 1.875 * distance_m / speed_m_s)
