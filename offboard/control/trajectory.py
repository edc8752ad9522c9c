"""References: the minimum-jerk quintic of Section V and a hover reference.

A reference is sampled as ``sample(t_s) -> (position_m, velocity_m_s, acceleration_m_s2, jerk_m_s3)``, each (3,)
in the paper frame (north, east, up), plus a desired yaw ``yaw_rad``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from offboard._jit import njit

# Packed reference for compiled code: (start_m[3], end_m[3], t0_s, tf_s, yaw_rad)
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


@dataclass(frozen=True)
class MinimumJerk:
    """Minimum-jerk (quintic) move from ``start_m`` at ``t0_s`` to ``end_m`` at ``tf_s``, zero velocity and
    acceleration at both ends, held at ``end_m`` after ``tf_s`` (and at ``start_m`` before ``t0_s``).

    The jerk is discontinuous at both ends (as for any quintic with these boundary conditions).
    """

    start_m: np.ndarray
    end_m: np.ndarray
    t0_s: float
    tf_s: float
    yaw_rad: float = 0.0
    packed: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        start = np.asarray(self.start_m, dtype=float).reshape(3)
        end = np.asarray(self.end_m, dtype=float).reshape(3)
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(end))):
            raise ValueError("minimum-jerk end points must be finite")
        if not (math.isfinite(self.t0_s) and math.isfinite(self.tf_s)) or self.tf_s < self.t0_s:
            raise ValueError(f"minimum-jerk times must satisfy t0_s <= tf_s, got {self.t0_s} and {self.tf_s}")
        object.__setattr__(self, "start_m", start)
        object.__setattr__(self, "end_m", end)
        packed = np.concatenate([start, end, [self.t0_s, self.tf_s, self.yaw_rad]])
        object.__setattr__(self, "packed", packed)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position (m), velocity (m/s), acceleration (m/s²), jerk (m/s³) at ``t_s``, each (3,)."""
        s = min_jerk_sample(self.packed, float(t_s))
        return s[0:3], s[3:6], s[6:9], s[9:12]

    def shifted(self, start_m: np.ndarray, t0_s: float) -> MinimumJerk:
        """The same move (same displacement and duration) started from ``start_m`` at ``t0_s``."""
        start = np.asarray(start_m, dtype=float).reshape(3)
        return MinimumJerk(start, start + (self.end_m - self.start_m), t0_s, t0_s + (self.tf_s - self.t0_s),
                           self.yaw_rad)


def hover(position_m: np.ndarray, yaw_rad: float = 0.0) -> MinimumJerk:
    """A constant reference at ``position_m`` (m, paper frame) with heading ``yaw_rad``."""
    p = np.asarray(position_m, dtype=float).reshape(3)
    return MinimumJerk(p, p, 0.0, 0.0, yaw_rad)

