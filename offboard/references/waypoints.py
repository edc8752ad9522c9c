"""Multi-waypoint minimum-jerk references: through the waypoints, or stopping at each.

``waypoints(points_m, durations_s=... | max_speed_m_s=..., stop_s=None)``:

- through the waypoints (``stop_s`` None): one quintic per segment, at rest at the first and last waypoint, with
  the velocities and accelerations at the inner waypoints chosen to minimise ∫|jerk|² over the whole path (a
  linear least-squares problem; the result is the minimum-jerk spline, continuous in position, velocity and
  acceleration);
- stopping (``stop_s`` >= 0): a rest-to-rest minimum-jerk move per segment, then ``stop_s`` seconds at rest at
  each inner waypoint.

Durations are either given per segment, or derived from a speed limit (and optionally an acceleration limit):
stopping, each move takes ``max(1.875 d / v_max, sqrt(5.7735 d / a_max))`` (the peak speed and acceleration of a
minimum-jerk move over d); through the waypoints, the spline over segment times proportional to those is scaled
in time until its peak speed (and acceleration) meets the limit exactly (scaling every duration by k divides
speeds by k and accelerations by k²).
"""

from __future__ import annotations

import math

import numpy as np

from offboard.references.segment import PiecewiseQuintic, quintic_coefficients
from offboard.references.yaw import YawProfile

# peak speed and acceleration of a rest-to-rest minimum-jerk move over distance d in time T: (1.875 d/T, 5.7735 d/T²)
MIN_JERK_PEAK_SPEED = 1.875
MIN_JERK_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)
MIN_SEGMENT_S = 0.5  # the shortest move a speed limit gives (a waypoint repeated, or very close)


def _jerk_gram(T: float) -> np.ndarray:
    """∫₀ᵀ j(τ)ᵀ j(τ) dτ for j = (6, 24τ, 60τ²)·(c3, c4, c5): the (3, 3) Gram matrix of the jerk."""
    return np.array([[36 * T, 72 * T**2, 120 * T**3],
                     [72 * T**2, 192 * T**3, 360 * T**4],
                     [120 * T**3, 360 * T**4, 720 * T**5]])


def _c345_map(T: float) -> np.ndarray:
    """(3, 6): (c3, c4, c5) of a quintic on [0, T] as a linear map of (p0, v0, a0, p1, v1, a1), one axis."""
    A = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    B = np.array([[-1.0, -T, -0.5 * T * T, 1.0, 0.0, 0.0], [0.0, -1.0, -T, 0.0, 1.0, 0.0],
                  [0.0, 0.0, -1.0, 0.0, 0.0, 1.0]])
    return np.linalg.solve(A, B)


def minimum_jerk_knot_derivatives(points_m: np.ndarray, durations_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (K + 1, 3) at the waypoints of the minimum-jerk spline through ``points_m``
    (K + 1, 3) with segment ``durations_s`` (K,), at rest (v = a = 0) at the first and last point."""
    n = points_m.shape[0]
    inner = n - 2
    v = np.zeros((n, 3))
    a = np.zeros((n, 3))
    if inner <= 0:
        return v, a
    # unknowns x = (v_1, a_1, ..., v_{n-2}, a_{n-2}) per axis; segment k's boundary vector b = S_k x + r_k
    H = np.zeros((2 * inner, 2 * inner))
    g = np.zeros((2 * inner, 3))
    for k, T in enumerate(durations_s):
        M = _c345_map(float(T))
        Q = M.T @ _jerk_gram(float(T)) @ M  # (6, 6) cost of the boundary vector
        S = np.zeros((6, 2 * inner))
        r = np.zeros((6, 3))
        r[0], r[3] = points_m[k], points_m[k + 1]
        for end, knot in ((0, k), (3, k + 1)):
            if 1 <= knot <= n - 2:
                j = 2 * (knot - 1)
                S[end + 1, j] = 1.0
                S[end + 2, j + 1] = 1.0
        H += S.T @ Q @ S
        g += S.T @ Q @ r
    x = np.linalg.solve(H, -g)
    v[1:-1] = x[0::2]
    a[1:-1] = x[1::2]
    return v, a


def _spline(points: np.ndarray, durations: np.ndarray, t0_s: float, yaw: YawProfile | None) -> PiecewiseQuintic:
    v, a = minimum_jerk_knot_derivatives(points, durations)
    coeffs = np.array([quintic_coefficients(T, np.array([points[k], v[k], a[k]]),
                                            np.array([points[k + 1], v[k + 1], a[k + 1]]))
                       for k, T in enumerate(durations)])
    knots = t0_s + np.concatenate([[0.0], np.cumsum(durations)])
    return PiecewiseQuintic(knots, coeffs, yaw)


def _stopping(points: np.ndarray, durations: np.ndarray, stop_s: float, t0_s: float,
              yaw: YawProfile | None) -> PiecewiseQuintic:
    zero = np.zeros(3)
    pieces, lengths = [], []
    for k, T in enumerate(durations):
        if k > 0 and stop_s > 0.0:
            dwell = np.zeros((6, 3))
            dwell[0] = points[k]
            pieces.append(dwell)
            lengths.append(stop_s)
        pieces.append(quintic_coefficients(T, np.array([points[k], zero, zero]), np.array([points[k + 1], zero, zero])))
        lengths.append(float(T))
    return PiecewiseQuintic(t0_s + np.concatenate([[0.0], np.cumsum(lengths)]), np.array(pieces), yaw)


def waypoints(points_m: np.ndarray, *, durations_s: np.ndarray | None = None, max_speed_m_s: float | None = None,
              max_acceleration_m_s2: float | None = None, stop_s: float | None = None, t0_s: float = 0.0,
              yaw: YawProfile | None = None) -> PiecewiseQuintic:
    """A minimum-jerk reference through (or stopping at) ``points_m`` (K + 1, 3), m, paper frame.

    Parameters
    ----------
    points_m : array_like (K + 1, 3)
        The waypoints, at least two, finite.
    durations_s : array_like (K,), optional
        Duration of each segment, s, > 0 (stops not included). Either this or ``max_speed_m_s``.
    max_speed_m_s : float, optional
        Speed limit, m/s, from which the durations follow (see the module docstring).
    max_acceleration_m_s2 : float, optional
        Acceleration limit, m/s², with ``max_speed_m_s``.
    stop_s : float, optional
        Stop at every waypoint and stay this long (s) at each inner one; None: fly through them.
    t0_s : float
        Start time, s.
    yaw : YawProfile, optional
        ψ_d along the path (default constant 0).

    Raises
    ------
    ValueError
        Fewer than two points, non-finite values, wrong shapes, non-positive durations or limits, or neither or
        both of ``durations_s`` and ``max_speed_m_s``.
    """
    points = np.asarray(points_m, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"waypoints must be a list of [north, east, up] points, got shape {points.shape}")
    if points.shape[0] < 2:
        raise ValueError(f"need at least two waypoints, got {points.shape[0]}")
    if not np.all(np.isfinite(points)):
        row = int(np.argwhere(~np.isfinite(points))[0, 0])
        raise ValueError(f"waypoint {row} is not finite")
    if (durations_s is None) == (max_speed_m_s is None):
        raise ValueError("give either durations_s or max_speed_m_s")
    if stop_s is not None and not (math.isfinite(stop_s) and stop_s >= 0.0):
        raise ValueError(f"stop_s must be >= 0, got {stop_s}")
    n_seg = points.shape[0] - 1
    dist = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if durations_s is not None:
        durations = np.asarray(durations_s, dtype=float).reshape(-1)
        if durations.size != n_seg:
            raise ValueError(f"{points.shape[0]} waypoints need {n_seg} durations, got {durations.size}")
        if not np.all(np.isfinite(durations)) or np.any(durations <= 0.0):
            raise ValueError("every duration must be finite and > 0")
        build_limited = False
    else:
        assert max_speed_m_s is not None
        for name, value in (("max_speed_m_s", max_speed_m_s), ("max_acceleration_m_s2", max_acceleration_m_s2)):
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        durations = MIN_JERK_PEAK_SPEED * dist / max_speed_m_s
        if max_acceleration_m_s2 is not None:
            durations = np.maximum(durations, np.sqrt(MIN_JERK_PEAK_ACCELERATION * dist / max_acceleration_m_s2))
        durations = np.maximum(durations, MIN_SEGMENT_S)
        build_limited = stop_s is None
    if stop_s is not None:
        return _stopping(points, durations, stop_s, t0_s, yaw)
    ref = _spline(points, durations, t0_s, yaw)
    if build_limited:
        assert max_speed_m_s is not None
        peaks = ref.peak_values(n_samples=max(4001, 200 * n_seg))
        scale = peaks["speed_m_s"][0] / max_speed_m_s
        if max_acceleration_m_s2 is not None:
            t = np.linspace(ref.t0_s, ref.tf_s, max(4001, 200 * n_seg))
            acc = float(np.max(np.linalg.norm(ref.sample_many(t)[:, 6:9], axis=1)))
            scale = max(scale, math.sqrt(acc / max_acceleration_m_s2))
        if scale > 0.0:
            ref = _spline(points, durations * scale, t0_s, yaw)
    return ref
