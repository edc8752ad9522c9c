"""The ``reference:`` section of a scenario or mission file → a reference of ``offboard.references``.

A mission file (``configs/missions/*.yaml``) holds only a ``reference:`` section; ``--mission FILE`` replaces
the scenario's reference with it. The schema (every key in SI units, paper frame: north, east, up)::

    reference:
      type: minimum_jerk | hover | waypoints | circle | lemniscate | csv
      t0_s: 0.0                      # start time, s (not for csv: the file's times)
      yaw: 0.0                       # ψ_d: a number (constant, rad) or a mapping:
                                     #   {type: constant, yaw_rad: 0.0}
                                     #   {type: linear, start_rad: 0.0, end_rad: 3.14}    (or rate_rad_s: 0.1)
                                     #   {type: travel, min_speed_m_s: 0.3, yaw_rad: 0.0} (faces the velocity)
      # minimum_jerk: start_m [3], end_m [3], tf_s (yaw_rad: a constant ψ_d, as the older trajectory section)
      # hover:        start_m [3]
      # waypoints:    points_m [[n, e, u], ...] (two or more), and one of durations_s [K], times_s [K + 1]
      #               (arrival times, increasing) or max_speed_m_s (+ max_acceleration_m_s2);
      #               stop_s: s at rest at each waypoint (omit to fly through them)
      # circle:       center_m [n, e], height_m, radius_m, period_s, laps (1), ramp_s (period/2),
      #               start_angle_rad (0: north of the centre), clockwise (false)
      # lemniscate:   center_m [n, e], height_m, radius_m, period_s, laps (1), ramp_s (period/2)
      # csv:          file (relative to this file), derivatives: spline | finite_difference, smoothing (0),
      #               rate_hz (100, finite_difference)
      allow_saturation: false        # true: fly it even where its acceleration needs more tilt than the limit
                                     # (a saturation test); false: refused (check_tilt)

The older ``trajectory:`` section is read with the same schema. Every problem is a ``ConfigError`` naming the
file and the key (or the CSV's file and line), including a reference whose acceleration the attitude envelope
cannot give (``check_tilt``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from offboard.configtools import ConfigError, Section, load_yaml
from offboard.references import (
    Circle,
    ConstantYaw,
    Lemniscate,
    LinearYaw,
    MinimumJerk,
    TableError,
    TravelYaw,
    YawProfile,
    table_reference_from_csv,
    waypoints,
)
from offboard.references.core import ReferenceBase

TYPES = ("minimum_jerk", "hover", "waypoints", "circle", "lemniscate", "csv")
YAW_TYPES = ("constant", "linear", "travel")


def read_yaw(section: Section, default_rad: float = 0.0) -> YawProfile:
    """The ``yaw`` key of a reference section: a number (constant ψ_d, rad) or a profile mapping."""
    raw = section.raw("yaw", None)
    if raw is None:
        return ConstantYaw(section.number("yaw_rad", default_rad) if section.has("yaw_rad") else default_rad)
    if section.has("yaw_rad"):
        raise section.error("yaw_rad", "give either yaw or yaw_rad, not both")
    if not isinstance(raw, dict):
        return ConstantYaw(section.number("yaw"))
    ys = section.section("yaw")
    kind = ys.string("type", "constant", choices=YAW_TYPES)
    if kind == "constant":
        profile: YawProfile = ConstantYaw(ys.number("yaw_rad", 0.0))
    elif kind == "linear":
        start = ys.number("start_rad", 0.0)
        end, rate = ys.raw("end_rad", None), ys.raw("rate_rad_s", None)
        if (end is None) == (rate is None):
            raise ys.error("end_rad", "give exactly one of end_rad and rate_rad_s")
        profile = LinearYaw(start, ys.number("end_rad") if end is not None else None,
                            ys.number("rate_rad_s") if rate is not None else None)
    else:
        profile = TravelYaw(ys.number("min_speed_m_s", 0.3, positive=True), ys.number("yaw_rad", 0.0))
    ys.close()
    return profile


def _points(section: Section, name: str) -> np.ndarray:
    raw = section.raw(name)
    try:
        pts = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise section.error(name, "must be a list of [north, east, up] points") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise section.error(name, f"must be a list of [north, east, up] points, got shape {pts.shape}")
    if pts.shape[0] < 2:
        raise section.error(name, f"needs at least two points, got {pts.shape[0]}")
    bad = np.argwhere(~np.isfinite(pts))
    if bad.size:
        raise section.error(name, f"point {int(bad[0, 0])} is not finite")
    return pts


def read_reference(section: Section, base_dir: Path) -> ReferenceBase:
    """A reference from a ``reference:`` (or ``trajectory:``) section; closes the section.

    Raises
    ------
    ConfigError
        Naming the file and the dotted key (a CSV problem: the CSV file and its line).
    """
    kind = section.string("type", "minimum_jerk", choices=TYPES)
    ref: ReferenceBase
    if kind in ("minimum_jerk", "hover"):
        start = section.vector("start_m", 3)
        end = section.vector("end_m", 3, start) if kind == "minimum_jerk" else start
        t0 = section.number("t0_s", 0.0)
        tf = section.number("tf_s", t0) if kind == "minimum_jerk" else t0
        if tf < t0:
            raise section.error("tf_s", f"must be >= t0_s ({t0:g} s), got {tf:g}")
        yaw = read_yaw(section)
        ref = MinimumJerk(start, end, t0, tf, yaw.yaw_rad if isinstance(yaw, ConstantYaw) else 0.0,
                          None if isinstance(yaw, ConstantYaw) else yaw)
    elif kind == "waypoints":
        pts = _points(section, "points_m")
        given = [k for k in ("durations_s", "times_s", "max_speed_m_s") if section.has(k)]
        if len(given) != 1:
            raise section.error("durations_s", "give exactly one of durations_s, times_s and max_speed_m_s"
                                + (f" (got {', '.join(given)})" if given else ""))
        durations = None
        speed = accel = None
        if given[0] == "durations_s":
            durations = section.vector("durations_s", pts.shape[0] - 1)
            if np.any(durations <= 0.0):
                raise section.error("durations_s", f"must all be > 0, got {durations.tolist()}")
        elif given[0] == "times_s":
            times = section.vector("times_s", pts.shape[0])
            steps = np.diff(times)
            if np.any(steps <= 0.0):
                i = int(np.argmax(steps <= 0.0)) + 1
                raise section.error("times_s", f"must increase: {times[i]:g} s at waypoint {i} after "
                                               f"{times[i - 1]:g} s")
            if section.has("t0_s"):
                raise section.error("t0_s", "with times_s the start time is times_s[0]")
            durations = steps
        else:
            speed = section.number("max_speed_m_s", positive=True)
            accel = (section.number("max_acceleration_m_s2", positive=True)
                     if section.has("max_acceleration_m_s2") else None)
        t0 = float(times[0]) if given[0] == "times_s" else section.number("t0_s", 0.0)
        stop = section.number("stop_s", min_value=0.0) if section.has("stop_s") else None
        yaw = read_yaw(section)
        ref = waypoints(pts, durations_s=durations, max_speed_m_s=speed, max_acceleration_m_s2=accel, stop_s=stop,
                        t0_s=t0, yaw=yaw)
    elif kind in ("circle", "lemniscate"):
        center = section.vector("center_m", 2)
        height = section.number("height_m")
        radius = section.number("radius_m", positive=True)
        period = section.number("period_s", positive=True)
        laps = section.number("laps", 1.0, positive=True)
        ramp = section.number("ramp_s", period / 2.0, positive=True)
        if ramp > laps * period:
            raise section.error("ramp_s", f"must be at most laps x period_s = {laps * period:g} s, got {ramp:g}")
        t0 = section.number("t0_s", 0.0)
        yaw = read_yaw(section)
        if kind == "circle":
            ref = Circle(center, height, radius, period, laps, ramp, t0, yaw,
                         start_angle_rad=section.number("start_angle_rad", 0.0),
                         clockwise=section.boolean("clockwise", False))
        else:
            ref = Lemniscate(center, height, radius, period, laps, ramp, t0, yaw)
    else:
        name = section.string("file")
        method = section.string("derivatives", "spline", choices=("spline", "finite_difference"))
        smoothing = section.number("smoothing", 0.0, min_value=0.0)
        rate = section.number("rate_hz", 100.0, positive=True)
        yaw = read_yaw(section)
        try:
            ref = table_reference_from_csv(base_dir / name, method=method, smoothing=smoothing, rate_hz=rate,
                                           yaw=yaw)
        except TableError as exc:
            raise section.error("file", str(exc)) from None
    ref.allow_saturation = section.boolean("allow_saturation", False)
    section.close()
    return ref


def check_tilt(reference: ReferenceBase, max_tilt_rad: float, gravity_m_s2: float, source: str, key: str,
               limit_source: str) -> None:
    """Refuse a reference whose acceleration needs more tilt than ``max_tilt_rad``.

    The thrust that gives an acceleration ``a`` (paper frame, up positive) tilts by ``atan2(|a_h|, g + a_up)``;
    with ``a_up = 0`` the limit reads ``|a_h| <= g tan(max_tilt)``. Checked on 4001 times over the reference
    (and every 10 ms for a longer one). Raises ``ConfigError`` naming ``source`` and ``key``; a reference whose
    ``allow_saturation`` is true (the section's key of that name) is not checked.
    """
    if reference.allow_saturation:
        return
    n = int(min(200_001, max(4001, math.ceil(reference.duration_s / 0.01) + 1)))
    t = np.linspace(reference.t0_s, reference.tf_s, n) if reference.duration_s > 0.0 else np.array([reference.t0_s])
    rows = reference.sample_many(t)
    a_h = np.hypot(rows[:, 6], rows[:, 7])
    up = gravity_m_s2 + rows[:, 8]
    if np.any(up <= 0.0):
        i = int(np.argmax(up <= 0.0))
        raise ConfigError(source, key, f"accelerates downwards at {-rows[i, 8]:.3g} m/s² >= g at t = {t[i]:.2f} s: "
                                       "no thrust can give that")
    tilt = np.arctan2(a_h, up)
    i = int(np.argmax(tilt))
    if tilt[i] > max_tilt_rad:
        raise ConfigError(source, key, f"needs a horizontal acceleration of {a_h[i]:.3g} m/s² at t = {t[i]:.2f} s, "
                                       f"a tilt of {tilt[i]:.3g} rad > the {limit_source} {max_tilt_rad:.3g} rad "
                                       f"({math.degrees(max_tilt_rad):.3g}°: at most g tan(max tilt) = "
                                       f"{gravity_m_s2 * math.tan(max_tilt_rad):.3g} m/s² when level): slow it down")


def load_mission(path: str | Path) -> tuple[ReferenceBase, str]:
    """The reference of a mission file (a ``reference:`` section only) and the file's name for messages."""
    p = Path(path)
    source = str(p)
    root = Section(load_yaml(p), source)
    root.expect(("reference",))
    ref = read_reference(root.section("reference", required=True), p.resolve().parent)
    root.close()
    return ref, source


def mission_files(path: str | Path) -> list[Path]:
    """Every file a mission reads: the mission file, and the table a ``csv`` reference names (what a result
    flown on the mission depends on; ``offboard.evaluation.campaign`` hashes them into its run ids)."""
    p = Path(path)
    data = load_yaml(p)
    section = data.get("reference") if isinstance(data, dict) else None
    out = [p]
    if isinstance(section, dict) and section.get("type") == "csv" and isinstance(section.get("file"), str):
        out.append(p.resolve().parent / section["file"])
    return out


def describe(reference: Any) -> str:
    """One line: the kind of reference, its duration and where it starts and ends (for the CLI's messages)."""
    start, end = reference.start_m, reference.end_m
    return (f"{type(reference).__name__} of {reference.tf_s - reference.t0_s:g} s from N,E,Up = "
            f"({start[0]:.2f}, {start[1]:.2f}, {start[2]:.2f}) to ({end[0]:.2f}, {end[1]:.2f}, {end[2]:.2f}) m")
