"""The project's one fixed-step integrator: classical Runge-Kutta 4."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from offboard._jit import njit


@njit(cache=True)
def rk4_step(f: Callable[..., np.ndarray], t: float, x: np.ndarray, h: float, params: Any) -> np.ndarray:
    """One classical RK4 step of ``ẋ = f(t, x, params)`` from ``t`` to ``t + h``; returns the new state.

    ``f`` is called four times, at ``t``, ``t + h/2`` (twice) and ``t + h``, in that order (the order
    matters to the faithful replication, whose derivative keeps state between calls). ``f`` may be a
    Numba-compiled function (then this step is compiled too) or, with JIT disabled, any Python callable.
    """
    k1 = f(t, x, params)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1, params)
    k3 = f(t + 0.5 * h, x + 0.5 * h * k2, params)
    k4 = f(t + h, x + h * k3, params)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
