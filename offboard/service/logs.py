"""Loop timing statistics and the CSV log of the controller's internals (flushed as it goes)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

# One row per control step. Paper frame (north, east, up; ψ, θ, φ) unless the name says frd / ned.
CSV_COLUMNS: tuple[str, ...] = (
    "t_s", "phase", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
    "psi_rad", "theta_rad", "phi_rad", "psi_dot_rad_s", "theta_dot_rad_s", "phi_dot_rad_s",
    "x_ref_m", "y_ref_m", "z_ref_m", "e_x_m", "e_y_m", "e_z_m",
    "r1_x", "r1_y", "r1_z", "r2_psi", "r2_theta", "r2_phi", "w1_norm", "w2_norm",
    "u_n", "tau_psi_nm", "tau_theta_nm", "tau_phi_nm", "tau_x_frd_nm", "tau_y_frd_nm", "tau_z_frd_nm",
    "psi_d_rad", "theta_d_rad", "phi_d_rad", "f_x_n", "f_y_n", "f_z_n",
    "sp_qw", "sp_qx", "sp_qy", "sp_qz", "sp_thrust", "sp_torque_x", "sp_torque_y", "sp_torque_z",
    "state_age_ms", "latency_us", "jitter_us", "overrun", "stale", "learning_frozen", "saturated",
)


class StreamingQuantiles:
    """Quantiles of a stream of non-negative values in constant memory: a histogram with log-spaced bins.

    Bin 0 holds values below ``low``; bin k ≥ 1 holds ``[low·g^(k−1), low·g^k)`` with ``g = 1 + resolution``,
    up to ``high`` (larger values go in the last bin). A quantile is its bin's geometric middle, clamped to the
    exact minimum and maximum seen: within ``resolution / 2`` (relative) of the exact order statistic for values
    in ``[low, high]``; the minimum for values below ``low``, the maximum above ``high``. Memory: one list of
    ``ln(high/low) / ln(g) + 2`` counts (1 854 for the defaults), whatever the number of samples.
    """

    __slots__ = ("_counts", "_g", "_inv_log_g", "_log_low", "count", "low", "max", "min")

    def __init__(self, low: float = 1.0, high: float = 1e8, resolution: float = 0.01) -> None:
        self.low = low
        self._g = 1.0 + resolution
        self._log_low = math.log(low)
        self._inv_log_g = 1.0 / math.log(self._g)
        self._counts = [0] * (int(math.ceil(math.log(high / low) * self._inv_log_g)) + 2)
        self.count = 0
        self.min = math.inf
        self.max = -math.inf

    def add(self, value: float) -> None:
        """Count one value (NaN ignored)."""
        if not value >= 0.0:
            return
        self.count += 1
        if value < self.min:
            self.min = value
        if value > self.max:
            self.max = value
        if value < self.low:
            self._counts[0] += 1
            return
        k = 1 + int((math.log(value) - self._log_low) * self._inv_log_g)
        self._counts[min(k, len(self._counts) - 1)] += 1

    def quantile(self, q: float) -> float:
        """The ``q``-quantile (0..1) of the values counted; NaN when none."""
        if self.count == 0:
            return math.nan
        rank = q * (self.count - 1) + 1.0  # 1-based rank of the order statistic
        seen = 0
        for k, n in enumerate(self._counts):
            seen += n
            if seen >= rank:
                if k == 0:
                    return self.min
                if k == len(self._counts) - 1:  # above ``high``: only the maximum is known
                    return self.max
                middle = self.low * self._g ** (k - 0.5)
                return min(self.max, max(self.min, middle))
        return self.max


@dataclass
class LoopStats:
    """Timing of the control loop (wall clock) and its event counters."""

    period_s: float
    steps: int = 0
    skipped_rate: int = 0        # samples above max_rate_hz (not stepped)
    out_of_order: int = 0        # samples older than the last step
    repeated_samples: int = 0    # samples of the instant last stepped (a duplicated datagram, or the same instant
                                 # in another message kind): not stepped twice, not a rejection
    invalid_samples: int = 0     # NaN/Inf or degenerate state
    invalid_commands: int = 0    # non-finite controller output (replaced by the failsafe setpoint)
    overruns: int = 0            # steps whose latency exceeded the period
    stale_events: int = 0
    time_gaps: int = 0           # vehicle-time jumps over max_state_age_s between steps (the law restarted)
    failsafe_setpoints: int = 0
    saturated_steps: int = 0
    # Streaming histograms (µs): constant memory however long the flight (1 % resolution).
    latency_us: StreamingQuantiles = field(default_factory=StreamingQuantiles)
    jitter_us: StreamingQuantiles = field(default_factory=StreamingQuantiles)

    def record(self, latency_us: float, jitter_us: float | None) -> bool:
        """Record one step; return True when it overran its period."""
        self.steps += 1
        self.latency_us.add(latency_us)
        if jitter_us is not None:
            self.jitter_us.add(jitter_us)
        overrun = latency_us > self.period_s * 1e6
        if overrun:
            self.overruns += 1
        return overrun

    def summary(self) -> dict[str, float | int]:
        """Counters and p50/p99/max of latency and jitter (µs; quantiles within 0.5 %, max exact)."""
        out: dict[str, float | int] = {k: v for k, v in self.__dict__.items()
                                       if isinstance(v, int) and not k.startswith("_")}
        for name, hist in (("latency_us", self.latency_us), ("jitter_us", self.jitter_us)):
            if hist.count:
                out[f"{name}_p50"] = hist.quantile(0.50)
                out[f"{name}_p99"] = hist.quantile(0.99)
                out[f"{name}_max"] = hist.max
        return out


class CsvLog:
    """CSV writer (default columns :data:`CSV_COLUMNS`), flushed to the OS at least every ``flush_period_s``.

    Numbers are written with 10 significant digits (``nan`` for missing values, 1/0 for flags); the columns
    named in ``text_columns`` as they are. One C-level ``%`` formatting per row keeps it cheap at 250 Hz.
    """

    def __init__(self, path: str | Path, flush_period_s: float = 0.5, columns: tuple[str, ...] = CSV_COLUMNS,
                 text_columns: tuple[str, ...] = ("phase",)) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = columns
        self._row_format = ",".join("%s" if c in text_columns else "%.10g" for c in columns) + "\n"
        self._file = open(self.path, "w", encoding="utf-8", buffering=1 << 16)  # closed in close()
        self._file.write(",".join(columns) + "\n")
        self._file.flush()
        self._period_s = flush_period_s
        self._last_flush = time.monotonic()
        self.rows = 0

    def write(self, values: list[float | int | str]) -> None:
        """Append one row (same order as the columns)."""
        if self._file.closed:
            return
        self._file.write(self._row_format % tuple(values))
        self.rows += 1
        if time.monotonic() - self._last_flush > self._period_s:
            self.flush()

    def flush(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()
