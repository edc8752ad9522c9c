"""The project's one fixed-step integrator: classical Runge-Kutta 4, its formula written once, here.

The formula: stage ``s`` (0..3) evaluates the derivative at time ``t + c_s h`` and state ``x + c_s h k_{s-1}``
with ``c = (0, 1/2, 1/2, 1)`` (:func:`rk4_stage_time`, :func:`rk4_stage_state`); the step is
``x + h/6 (k1 + 2 k2 + 2 k3 + k4)`` (:func:`rk4_combine`). ``rk4_step`` takes any derivative
``f(t, x, params)``, compiled or not, and is called from Python. Compiled integration loops (the replication,
the emulator's plants) cannot take ``f`` as an argument — Numba does not reliably cache a function whose
signature holds another compiled function — so they loop over the four stages calling their ``f`` at
``rk4_stage_state`` and finish with ``rk4_combine``; nothing else of the formula appears anywhere else. The
stages run in order (k1 first), which matters to the faithful replication, whose derivative keeps state
between calls.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from offboard._jit import njit

RK4_STAGES = 4
RK4_NODES = (0.0, 0.5, 0.5, 1.0)  # c_s: where in the step stage s evaluates the derivative


@njit(cache=True)
def rk4_stage_state(x: np.ndarray, h: float, k_previous: np.ndarray, stage: int) -> np.ndarray:
    """The state at which stage ``stage`` (0..3) evaluates the derivative: ``x + c_s h k_{s-1}`` (``x`` for 0)."""
    if stage == 0:
        return x
    c = 0.5 if stage < 3 else 1.0
    return x + c * h * k_previous


@njit(cache=True)
def rk4_stage_time(t: float, h: float, stage: int) -> float:
    """The time at which stage ``stage`` (0..3) evaluates the derivative: ``t + c_s h``."""
    if stage == 0:
        return t
    c = 0.5 if stage < 3 else 1.0
    return t + c * h


@njit(cache=True)
def rk4_combine(x: np.ndarray, h: float, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray, k4: np.ndarray) -> np.ndarray:
    """``x + h/6 (k1 + 2 k2 + 2 k3 + k4)``: the RK4 update from its four stage derivatives."""
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step(f: Callable[..., np.ndarray], t: float, x: np.ndarray, h: float, params: Any) -> np.ndarray:
    """One classical RK4 step of ``ẋ = f(t, x, params)`` from ``t`` to ``t + h``; returns the new state."""
    k: list[np.ndarray] = []
    for s in range(RK4_STAGES):
        k.append(f(rk4_stage_time(t, h, s), rk4_stage_state(x, h, k[-1] if k else x, s), params))
    return rk4_combine(x, h, k[0], k[1], k[2], k[3])
