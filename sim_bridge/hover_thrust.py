"""PX4's hover thrust estimator (``mc_hover_thrust_estimator``: a one-state Kalman filter), written from its equations.

State: the hover thrust ``Th`` (normalized collective thrust that holds the vehicle). Measurement: the vertical
acceleration (up positive) against the thrust along the world's vertical, ``a = g T / Th - g``. It predicts
with process noise HTE_HT_NOISE, gates innovations (HTE_ACC_GATE), learns the measurement noise, bumps its variance
when it keeps rejecting, and is *valid* once its variance is below 0.001 for 2 s (PX4's hysteresis). It starts
at MPC_THR_HOVER with standard deviation HTE_HT_ERR_INIT and resets while disarmed. PX4's position controller
uses the estimate while it is valid (MPC_USE_HTE); the parameter MPC_THR_HOVER itself does not change.
"""

from __future__ import annotations

import math

GRAVITY_M_S2 = 9.80665  # PX4's CONSTANTS_ONE_G
VALID_VARIANCE = 0.001
VALID_HYSTERESIS_S = 2.0
LPF_TIME_CONSTANT_S = 1.0
NOISE_LEARNING_TIME_CONSTANT_S = 2.0


class HoverThrustEstimator:
    """One PX4 hover thrust estimator; :meth:`update` once per estimator sample while armed and in the air."""

    def __init__(self, hover_thrust: float, std_init: float = 0.1, process_noise_std: float = 0.0036,
                 gate: float = 3.0, thrust_range: float = 0.2, vz_threshold_m_s: float = 2.0,
                 vxy_threshold_m_s: float = 10.0) -> None:
        self.initial = hover_thrust
        self.std_init = std_init
        self.process_var = process_noise_std ** 2
        self.gate = gate
        self.min_hover = min(max(hover_thrust - thrust_range, 0.0), 0.8)
        self.max_hover = min(max(hover_thrust + thrust_range, 0.2), 0.9)
        self.vz_threshold_m_s = vz_threshold_m_s
        self.vxy_threshold_m_s = vxy_threshold_m_s
        self.reset()

    def reset(self) -> None:
        self.hover_thrust = self.initial
        self.variance = self.std_init ** 2
        self.acc_var = 5.0
        self._residual_lpf = 0.0
        self._ratio_lpf = 0.0
        self._valid_since_s: float | None = None
        self.valid = False
        self.test_ratio = 0.0

    def update(self, time_s: float, dt_s: float, acc_up_m_s2: float, thrust_up: float, vz_m_s: float,
               vxy_m_s: float) -> None:
        """Fuse one sample: vertical acceleration (up, m/s²) and the thrust along the world's up axis (normalized)."""
        if not (0.001 < dt_s < 1.0 and math.isfinite(acc_up_m_s2) and math.isfinite(thrust_up)):
            return
        self.variance += self.process_var * dt_s * dt_s
        scale = max(max(abs(vz_m_s) - self.vz_threshold_m_s + 1.0, 1.0), max(vxy_m_s - self.vxy_threshold_m_s + 1.0,
                                                                               1.0))
        r = self.acc_var * scale
        h = -GRAVITY_M_S2 * thrust_up / (self.hover_thrust ** 2)
        innov_var = max(h * self.variance * h + r, r)
        innov = acc_up_m_s2 - (GRAVITY_M_S2 * thrust_up / self.hover_thrust - GRAVITY_M_S2)
        k = self.variance * h / innov_var
        ratio = innov * innov / (self.gate * self.gate * innov_var)
        residual = innov
        if ratio < 1.0:
            self.hover_thrust = min(max(self.hover_thrust + k * innov, self.min_hover), self.max_hover)
            self.variance = min(max((1.0 - k * h) * self.variance, 1e-10), 1.0)
            residual = acc_up_m_s2 - (GRAVITY_M_S2 * thrust_up / self.hover_thrust - GRAVITY_M_S2)
        elif abs(self._ratio_lpf) > 0.2:
            self.variance += 1e3 * self.process_var * dt_s
        alpha = dt_s / (LPF_TIME_CONSTANT_S + dt_s)
        self._residual_lpf = (1.0 - alpha) * self._residual_lpf + alpha * residual
        signed = math.copysign(min(ratio, 1.0), innov)
        self._ratio_lpf = (1.0 - alpha) * self._ratio_lpf + alpha * signed
        beta = dt_s / (NOISE_LEARNING_TIME_CONSTANT_S + dt_s)
        res = residual - self._residual_lpf
        self.acc_var = min(max((1.0 - beta) * self.acc_var + beta * (res * res + h * self.variance * h), 1.0), 400.0)
        self.test_ratio = ratio
        good = self.variance < VALID_VARIANCE and (self.valid or ratio < 1.0)
        if good:
            if self._valid_since_s is None:
                self._valid_since_s = time_s
            self.valid = time_s - self._valid_since_s >= VALID_HYSTERESIS_S - 1e-9
        else:
            self._valid_since_s = None
            self.valid = False

    def invalidate(self) -> None:
        """On the ground or disarmed: not valid (PX4 resets the estimate too while disarmed)."""
        self._valid_since_s = None
        self.valid = False
