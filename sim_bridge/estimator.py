"""The state estimate the vehicle publishes and flies on: an EKF2-like output at its own rate, late and noisy.

:class:`Estimator` keeps the true states of the last ``delay_s`` and, every ``1 / rate_hz`` of simulated time,
makes a *sample*: the true state ``delay_s`` ago plus seeded white noise (``sensors.*``), stamped with the time
it describes. ODOMETRY, LOCAL_POSITION_NED, ATTITUDE_QUATERNION and the other state messages carry the latest
sample, and the position controller flies on it. The attitude and rate loops use the IMU (:meth:`Estimator.imu`):
the current attitude and body rates with their own noise, as PX4's fast attitude and gyro topics.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass

from sim_bridge.plants import NoisySensors, SensorNoise, TrueState


@dataclass(frozen=True)
class EstimatorConfig:
    """``rate_hz``: samples per second (PX4's EKF2 output: 100 Hz; 0 = one per vehicle step); ``delay_s``: how
    old the true state in a sample is."""

    rate_hz: float = 100.0
    delay_s: float = 0.0


class Estimator:
    """Samples of the vehicle's state estimate; see the module docstring."""

    def __init__(self, cfg: EstimatorConfig, noise: SensorNoise, dt_s: float, first: TrueState) -> None:
        self.cfg = cfg
        self.interval_s = 1.0 / cfg.rate_hz if cfg.rate_hz > 0.0 else 0.0
        self._delay_steps = max(0, round(cfg.delay_s / dt_s))
        self._history: deque[tuple[float, TrueState]] = deque([(0.0, first)], maxlen=self._delay_steps + 1)
        self._sensors = NoisySensors(noise)
        self._imu_sensors = NoisySensors(dataclasses.replace(noise, position_m=0.0, velocity_m_s=0.0,
                                                             seed=noise.seed + 1))
        self.sample = self._sensors.measure(first)
        self.sample_time_s = 0.0  # the (vehicle) time the sample describes
        self.sample_count = 1
        self._next_s = self.interval_s

    @property
    def delay_s(self) -> float:
        return self.cfg.delay_s

    @property
    def history(self) -> list[tuple[float, TrueState]]:
        """The true states kept for the delay, oldest first, as ``(vehicle time s, state)``."""
        return list(self._history)

    @property
    def history_capacity(self) -> int:
        """How many true states the delay keeps (one more than the delay in vehicle steps)."""
        return self._history.maxlen or 1

    @property
    def sensors(self) -> NoisySensors:
        """The noise the samples carry (the IMU's is apart)."""
        return self._sensors

    @property
    def next_sample_s(self) -> float:
        """The vehicle time at or after which the next sample is made."""
        return self._next_s

    def update(self, time_s: float, truth: TrueState) -> bool:
        """Record the true state at ``time_s``; True if a new sample was made (then in :attr:`sample`)."""
        self._history.append((time_s, truth))
        if self.interval_s > 0.0 and time_s < self._next_s - 1e-9:
            return False
        if self.interval_s > 0.0:
            self._next_s += self.interval_s
            if self._next_s <= time_s:
                self._next_s = time_s + self.interval_s
        self.sample_time_s, state = self._history[0]
        self.sample = self._sensors.measure(state)
        self.sample_count += 1
        return True

    def imu(self, truth: TrueState) -> TrueState:
        """The current attitude and body rates as the inner loops see them (attitude and gyro noise)."""
        return self._imu_sensors.measure(truth)
