"""The end-of-flight summary lines ``offboard run`` and ``offboard demo`` print.

``offboard run`` knows only what the vehicle's estimate saw (the service's metrics); ``offboard demo`` also has
the emulator's true state (``true`` in its report). Both print one line per window of the flight: take-off
climb, trajectory and hold, landing descent.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["estimate_summary_lines", "format_length", "summary_lines", "window_line"]


def format_length(length_m: float) -> str:
    """A length with the unit that shows it (``1.2 cm``, ``4.5 µm``): three significant digits."""
    a = abs(length_m)
    for scale, unit in ((1.0, "m"), (1e-2, "cm"), (1e-3, "mm"), (1e-6, "µm")):
        if a >= scale:
            return f"{length_m / scale:.3g} {unit}"
    return f"{length_m / 1e-9:.3g} nm"


def window_line(what: str, rms_m: float, max_m: float) -> str:
    """One window of a flight: ``what: RMS …, max …``."""
    return f"{what}: RMS {format_length(rms_m)}, max {format_length(max_m)}"


def summary_lines(report: Mapping[str, Any]) -> list[str]:
    """``offboard demo``'s figures as a user reads them: the true tracking error over each window (RMS of the
    error's norm and its largest value, ``report["true"]``), and on the ground the attitude setpoint's largest
    tilt."""
    true = report.get("true") or {}
    lines = []
    for name, what in (("flight", "ground to ground (lift-off to touchdown)"), ("takeoff", "take-off climb"),
                       ("mission", "trajectory and hold"), ("landing", "landing descent")):
        w = true.get(name) or {}
        if w:
            lines.append(window_line(what, w["rms_m"], w["max_error_m"]))
    if "ground_setpoint_tilt_max_deg" in true:
        lines.append(f"on the ground before lift-off: attitude setpoint tilt at most "
                     f"{true['ground_setpoint_tilt_max_deg']:.2f}°, body {true['ground_tilt_max_deg']:.2f}°; at "
                     f"touchdown {true['touchdown_setpoint_tilt_max_deg']:.1f}° and "
                     f"{true['touchdown_tilt_max_deg']:.1f}°")
    if report.get("crashed"):
        lines.append(f"crashed: {report['crashed']}")
    return lines or ["no tracking error: the flight ended before the vehicle flew a reference"]


def estimate_summary_lines(metrics: Mapping[str, Any]) -> list[str]:
    """``offboard run``'s figures: the service's own tracking (its state estimate against the reference it flew,
    m), RMS of the error's norm and its largest value per window; empty when no window was flown."""
    lines = []
    for what, rms_key, max_key in (("take-off climb", "takeoff_rms_m", "takeoff_max_error_m"),
                                   ("trajectory and hold", "rms_norm_m", "max_error_m"),
                                   ("landing descent", "landing_rms_m", "landing_max_error_m")):
        rms, worst = metrics.get(rms_key), metrics.get(max_key)
        if isinstance(rms, (int, float)) and isinstance(worst, (int, float)) and rms == rms:
            lines.append(window_line(f"{what} (the vehicle's estimate)", rms, worst))
    return lines
