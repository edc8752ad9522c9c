"""The end-of-flight summary lines ``offboard run`` and ``offboard demo`` print.

``offboard run`` knows only what the vehicle's estimate saw (the service's metrics); ``offboard demo`` also has
the emulator's true state (``true`` in its report). Both print one line per window of the flight: take-off
climb, trajectory and hold, landing descent.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["estimate_summary_lines", "format_length"]


def format_length(length_m: float) -> str:
    """A length with the unit that shows it (``1.2 cm``, ``4.5 µm``): three significant digits."""
    a = abs(length_m)
    for scale, unit in ((1.0, "m"), (1e-2, "cm"), (1e-3, "mm"), (1e-6, "µm")):
        if a >= scale:
            return f"{length_m / scale:.3g} {unit}"
    return f"{length_m / 1e-9:.3g} nm"


def estimate_summary_lines(metrics: Mapping[str, Any]) -> list[str]:
    """The service's own tracking figures (its state estimate against the reference it flew, m): RMS of the
    error's norm and its largest value per window; empty when no window was flown."""
    lines = []
    for what, rms_key, max_key in (("take-off climb", "takeoff_rms_m", "takeoff_max_error_m"),
                                   ("trajectory and hold", "rms_norm_m", "max_error_m"),
                                   ("landing descent", "landing_rms_m", "landing_max_error_m")):
        rms, worst = metrics.get(rms_key), metrics.get(max_key)
        if isinstance(rms, (int, float)) and isinstance(worst, (int, float)) and rms == rms:
            lines.append(f"{what} (the vehicle's estimate): RMS {format_length(rms)}, max {format_length(worst)}")
    return lines
