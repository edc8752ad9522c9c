"""Closed curves flown a number of laps: a circle and a lemniscate (figure-eight), with a smooth ramp in and out.

Both are a shape f(θ) flown along a phase θ(t) whose rate ramps from 0 to ω = 2π/period over ``ramp_s``, stays
at ω, and ramps back to 0 over the last ``ramp_s`` (the rate follows the minimum-jerk shape, so θ̇, θ̈ and θ⃛ are 0
at both ends: velocity, acceleration and jerk start and end at zero). The phase covers ``2π laps``; the whole
reference lasts ``laps·period + ramp_s``. Derivatives by the chain rule: ζ̇ = f′θ̇, ζ̈ = f″θ̇² + f′θ̈,
ζ⃛ = f‴θ̇³ + 3f″θ̇θ̈ + f′θ⃛. Paper frame (north, east, up), SI units.
"""

from __future__ import annotations

import math
from abc import abstractmethod

import numpy as np

from offboard.references.base import SAMPLE_SIZE
from offboard.references.core import PathReference, as_times, hold_outside
from offboard.references.yaw import YawProfile, smoothstep


class PhaseReference(PathReference):
    """A shape ``f(θ)`` flown along the ramped phase of the module docstring.

    Parameters
    ----------
    center_m : array_like (2,) or (3,)
        Centre (north, east) in m; a third element is ignored in favour of ``height_m``.
    height_m : float
        Up coordinate of the curve, m.
    radius_m : float
        Size of the curve, m, > 0.
    period_s : float
        Time of one lap at full speed, s, > 0.
    laps : float
        Number of laps, > 0.
    ramp_s : float
        Duration of the ramp in (and of the ramp out), s, > 0 and at most ``laps·period_s``.
    t0_s : float
        Start time, s.
    yaw : YawProfile, optional
        ψ_d along the curve (default constant 0).
    """

    def __init__(self, center_m: np.ndarray, height_m: float, radius_m: float, period_s: float, laps: float = 1.0,
                 ramp_s: float | None = None, t0_s: float = 0.0, yaw: YawProfile | None = None) -> None:
        c = np.asarray(center_m, dtype=float).reshape(-1)
        if c.size not in (2, 3) or not np.all(np.isfinite(c)):
            raise ValueError("center_m must be two finite numbers (north, east)")
        ramp = 0.5 * period_s if ramp_s is None else ramp_s
        for name, value in (("radius_m", radius_m), ("period_s", period_s), ("laps", laps), ("ramp_s", ramp)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not math.isfinite(height_m):
            raise ValueError(f"height_m must be finite, got {height_m}")
        if ramp > laps * period_s:
            raise ValueError(f"ramp_s ({ramp:g} s) must not exceed laps x period_s ({laps * period_s:g} s)")
        self.center_m = np.array([c[0], c[1], float(height_m)])
        self.radius_m, self.period_s, self.laps, self.ramp_s = float(radius_m), float(period_s), float(laps), ramp
        self.t0_s = float(t0_s)
        self.tf_s = self.t0_s + self.laps * self.period_s + self.ramp_s
        from offboard.references.yaw import ConstantYaw

        self.yaw = (yaw or ConstantYaw()).bind(self.t0_s, self.tf_s, self._path_many)

    def phase(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """θ (rad) and its first three time derivatives at ``t_s``, clipped to ``[t0_s, tf_s]``."""
        w = 2.0 * math.pi / self.period_s
        r = self.ramp_s
        u = np.clip(as_times(t_s) - self.t0_s, 0.0, self.tf_s - self.t0_s)
        D = self.tf_s - self.t0_s
        th = w * (r / 2.0 + (u - r))
        d1 = np.full(u.shape, w)
        d2 = np.zeros(u.shape)
        d3 = np.zeros(u.shape)
        ramp_in = u < r
        s = u[ramp_in] / r
        S, dS, ddS, _ = smoothstep(s)
        s2 = s * s  # s⁴ as (s²)² (not a pow call, whose last bit differs between numpy's loops and libm)
        th[ramp_in] = w * r * (s2 * s2) * (2.5 - 3.0 * s + s * s)
        d1[ramp_in], d2[ramp_in], d3[ramp_in] = w * S, w * dS / r, w * ddS / (r * r)
        ramp_out = u > D - r
        s = (D - u[ramp_out]) / r
        S, dS, ddS, _ = smoothstep(s)
        s2 = s * s
        th[ramp_out] = 2.0 * math.pi * self.laps - w * r * (s2 * s2) * (2.5 - 3.0 * s + s * s)
        d1[ramp_out], d2[ramp_out], d3[ramp_out] = w * S, -w * dS / r, w * ddS / (r * r)
        return th, d1, d2, d3

    @abstractmethod
    def shape(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """f(θ) − centre and its first three θ-derivatives, each (N, 3), m."""

    def _path_many(self, t: np.ndarray) -> np.ndarray:
        th, d1, d2, d3 = self.phase(t)
        f, f1, f2, f3 = self.shape(th)
        a, b, c = d1[:, None], d2[:, None], d3[:, None]
        out = np.zeros((t.size, SAMPLE_SIZE))
        out[:, 0:3] = self.center_m + f
        out[:, 3:6] = f1 * a
        out[:, 6:9] = f2 * a * a + f1 * b
        out[:, 9:12] = f3 * (a * a * a) + 3.0 * f2 * a * b + f1 * c
        hold_outside(out, t, self.t0_s, self.tf_s)
        return out



class Circle(PhaseReference):
    """A horizontal circle of ``radius_m`` about ``center_m`` at ``height_m``, starting at angle ``start_angle_rad``
    (from north towards east) and turning counter-clockwise seen from above (north → west) when
    ``clockwise`` is false, clockwise (north → east) when true. Peak acceleration ``radius ω²``."""

    def __init__(self, center_m: np.ndarray, height_m: float, radius_m: float, period_s: float, laps: float = 1.0,
                 ramp_s: float | None = None, t0_s: float = 0.0, yaw: YawProfile | None = None,
                 start_angle_rad: float = 0.0, clockwise: bool = False) -> None:
        if not math.isfinite(start_angle_rad):
            raise ValueError(f"start_angle_rad must be finite, got {start_angle_rad}")
        self.start_angle_rad, self.direction = float(start_angle_rad), (1.0 if clockwise else -1.0)
        super().__init__(center_m, height_m, radius_m, period_s, laps, ramp_s, t0_s, yaw)

    def shape(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        R, k = self.radius_m, self.direction
        ang = self.start_angle_rad + k * theta
        c, s = np.cos(ang), np.sin(ang)
        z = np.zeros_like(c)
        return (np.column_stack([R * c, R * s, z]), np.column_stack([-R * k * s, R * k * c, z]),
                np.column_stack([-R * c, -R * s, z]), np.column_stack([R * k * s, -R * k * c, z]))


class Lemniscate(PhaseReference):
    """A figure-eight (the lemniscate of Gerono) about ``center_m`` at ``height_m``:
    ``(north, east) = centre + (R sin θ, (R/2) sin 2θ)``, ``radius_m`` = R the half-length along north. It starts
    and ends at the centre (where the two loops cross), heading north-east. Peak acceleration about 2.1 R ω²
    (between the crossing and the tips)."""

    def shape(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        R = self.radius_m
        s1, c1, s2, c2 = np.sin(theta), np.cos(theta), np.sin(2 * theta), np.cos(2 * theta)
        z = np.zeros_like(s1)
        return (np.column_stack([R * s1, 0.5 * R * s2, z]), np.column_stack([R * c1, R * c2, z]),
                np.column_stack([-R * s1, -2.0 * R * s2, z]), np.column_stack([-R * c1, -4.0 * R * c2, z]))
