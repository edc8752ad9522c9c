"""A reference from a table of positions (a planner's output, a logged flight): ``t, north, east, up[, yaw]``.

Derivatives come from one of two methods:

``spline`` (default)
    A quintic smoothing spline per axis (``scipy.interpolate.UnivariateSpline``, k = 5; ``smoothing`` is its
    ``s``, 0 interpolates the points), differentiated analytically: position, velocity, acceleration and jerk are
    continuous. Needs at least six rows.
``finite_difference``
    The table resampled at ``rate_hz`` by linear interpolation, then central differences (``numpy.gradient``)
    for velocity, acceleration and jerk; every column interpolated linearly between the resampled rows. Needs
    at least two rows.

A yaw column (rad) is unwrapped and its rate taken the same way (a cubic spline for ``spline``); without one,
``yaw`` (a profile) gives ψ_d. Outside the table's times the reference holds its end points. ``read_table_csv``
reads the file with one-line errors naming the file and the line.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from offboard.references.base import SAMPLE_SIZE, SAMPLE_YAW, SAMPLE_YAW_RATE
from offboard.references.core import ReferenceBase, as_times, hold_outside
from offboard.references.yaw import ConstantYaw, YawProfile, wrap_rad

METHODS = ("spline", "finite_difference")


class TableError(ValueError):
    """A bad table file; ``str()`` is one line naming the file (and the line)."""


def read_table_csv(path: str | Path) -> np.ndarray:
    """Read ``t, north, east, up[, yaw]`` rows (s, m, m, m, rad); an optional first line of column names.

    Returns (N, 4) or (N, 5). Raises ``TableError`` naming the file and the line for a missing or unreadable
    file, a line that is not 4 or 5 numbers, a non-finite value, fewer than two rows, times not strictly
    increasing, or lines of different lengths.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TableError(f"{p}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TableError(f"{p}: cannot read ({exc})") from None
    rows: list[list[float]] = []
    width = None
    for lineno, fields in enumerate(csv.reader(text.splitlines()), start=1):
        if not fields or all(not f.strip() for f in fields) or fields[0].lstrip().startswith("#"):
            continue
        try:
            values = [float(f) for f in fields]
        except ValueError:
            if not rows and lineno == 1 and not any(_is_number(f) for f in fields):
                continue  # a header line
            raise TableError(f"{p}: line {lineno}: not numbers: {','.join(fields)[:60]!r}") from None
        if len(values) not in (4, 5):
            raise TableError(f"{p}: line {lineno}: expected 4 or 5 columns (t, north, east, up[, yaw]), "
                             f"got {len(values)}")
        if width is not None and len(values) != width:
            raise TableError(f"{p}: line {lineno}: {len(values)} columns after lines of {width}")
        width = len(values)
        if not all(math.isfinite(v) for v in values):
            raise TableError(f"{p}: line {lineno}: not finite")
        if rows and values[0] <= rows[-1][0]:
            raise TableError(f"{p}: line {lineno}: time {values[0]:g} s does not increase (after {rows[-1][0]:g} s)")
        rows.append(values)
    if len(rows) < 2:
        raise TableError(f"{p}: needs at least two rows (t, north, east, up[, yaw]), got {len(rows)}")
    return np.array(rows)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class TableReference(ReferenceBase):
    """A reference through the rows of ``table`` (N, 4 or 5): ``t_s, north_m, east_m, up_m[, yaw_rad]``.

    Parameters
    ----------
    table : ndarray (N, 4) or (N, 5)
        Strictly increasing times (s), positions (m, paper frame), optionally ψ (rad).
    method : str
        ``spline`` or ``finite_difference`` (module docstring).
    smoothing : float
        The spline's smoothing factor ``s`` (m² summed over the rows; 0 interpolates).
    rate_hz : float
        Resampling rate of ``finite_difference``, Hz.
    yaw : YawProfile, optional
        ψ_d when the table has no yaw column (default constant 0).
    """

    def __init__(self, table: np.ndarray, method: str = "spline", smoothing: float = 0.0, rate_hz: float = 100.0,
                 yaw: YawProfile | None = None) -> None:
        tab = np.asarray(table, dtype=float)
        if tab.ndim != 2 or tab.shape[1] not in (4, 5):
            raise ValueError(f"a table needs 4 or 5 columns, got shape {tab.shape}")
        if tab.shape[0] < 2 or not np.all(np.isfinite(tab)) or np.any(np.diff(tab[:, 0]) <= 0.0):
            raise ValueError("a table needs at least two finite rows with strictly increasing times")
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        if not (math.isfinite(smoothing) and smoothing >= 0.0):
            raise ValueError(f"smoothing must be >= 0, got {smoothing}")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if method == "spline" and tab.shape[0] < 6:
            raise ValueError(f"the spline method needs at least six rows, got {tab.shape[0]} "
                             "(use finite_difference)")
        self.method = method
        self.t0_s, self.tf_s = float(tab[0, 0]), float(tab[-1, 0])
        self._has_yaw = tab.shape[1] == 5
        t = tab[:, 0]
        yaw_col = np.unwrap(tab[:, 4]) if self._has_yaw else None
        if method == "spline":
            from scipy.interpolate import UnivariateSpline

            self._splines = [UnivariateSpline(t, tab[:, 1 + i], k=5, s=smoothing) for i in range(3)]
            self._yaw_spline = (UnivariateSpline(t, yaw_col, k=3, s=0.0) if yaw_col is not None else None)
        else:
            n = max(2, int(math.ceil((self.tf_s - self.t0_s) * rate_hz)) + 1)
            grid = np.linspace(self.t0_s, self.tf_s, n)
            pos = np.column_stack([np.interp(grid, t, tab[:, 1 + i]) for i in range(3)])
            vel = np.gradient(pos, grid, axis=0)
            acc = np.gradient(vel, grid, axis=0)
            jerk = np.gradient(acc, grid, axis=0)
            cols = [pos, vel, acc, jerk]
            if yaw_col is not None:
                y = np.interp(grid, t, yaw_col)
                cols += [y[:, None], np.gradient(y, grid)[:, None]]
            self._grid, self._table = grid, np.hstack(cols)
        self.yaw = (yaw or ConstantYaw()).bind(self.t0_s, self.tf_s, self._path_many)

    def _columns(self, tc: np.ndarray) -> np.ndarray:
        """(N, 12 or 14): the position columns (and yaw, yaw rate) at times within the table."""
        if self.method == "spline":
            cols = [np.column_stack([s.derivative(d)(tc) if d else s(tc) for s in self._splines]) for d in range(4)]
            if self._yaw_spline is not None:
                cols += [self._yaw_spline(tc)[:, None], self._yaw_spline.derivative(1)(tc)[:, None]]
            return np.hstack(cols)
        return np.column_stack([np.interp(tc, self._grid, self._table[:, i]) for i in range(self._table.shape[1])])

    def _path_many(self, t: np.ndarray) -> np.ndarray:
        out = np.zeros((t.size, SAMPLE_SIZE))
        out[:, 0:12] = self._columns(np.clip(t, self.t0_s, self.tf_s))[:, 0:12]
        hold_outside(out, t, self.t0_s, self.tf_s)
        return out

    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        t = as_times(t_s)
        if not self._has_yaw:
            out = self._path_many(t)
            out[:, SAMPLE_YAW], out[:, SAMPLE_YAW_RATE] = self.yaw.yaw_many(t, out)
            return out
        cols = self._columns(np.clip(t, self.t0_s, self.tf_s))
        out = np.zeros((t.size, SAMPLE_SIZE))
        out[:, 0:12] = cols[:, 0:12]
        out[:, SAMPLE_YAW] = wrap_rad(cols[:, 12])
        out[:, SAMPLE_YAW_RATE] = cols[:, 13]
        hold_outside(out, t, self.t0_s, self.tf_s)
        return out


def table_reference_from_csv(path: str | Path, **kwargs: object) -> TableReference:
    """``TableReference(read_table_csv(path), **kwargs)``; errors name the file (``TableError``)."""
    table = read_table_csv(path)
    try:
        return TableReference(table, **kwargs)  # type: ignore[arg-type]
    except ValueError as exc:
        raise TableError(f"{path}: {exc}") from None
