"""The project's one fixed-step integrator: classical Runge-Kutta 4.

``rk4_step`` takes any derivative ``f(t, x, params)``, compiled or not, and is called from Python. Compiled
integration loops (the replication, the emulator's plants) cannot take ``f`` as an argument — Numba does not
reliably cache a function whose signature holds another compiled function — so they call ``f`` directly for
the four stages and combine them with ``rk4_combine``, keeping the same stage order:
``k1 = f(t, x)``, ``k2 = f(t + h/2, x + h/2 k1)``, ``k3 = f(t + h/2, x + h/2 k2)``, ``k4 = f(t + h, x + h k3)``.
The order matters to the faithful replication, whose derivative keeps state between calls.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from offboard._jit import njit


@njit(cache=True)
def rk4_combine(x: np.ndarray, h: float, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray, k4: np.ndarray) -> np.ndarray:
    """``x + h/6 (k1 + 2 k2 + 2 k3 + k4)``: the RK4 update from its four stage derivatives."""
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step(f: Callable[..., np.ndarray], t: float, x: np.ndarray, h: float, params: Any) -> np.ndarray:
    """One classical RK4 step of ``ẋ = f(t, x, params)`` from ``t`` to ``t + h``; returns the new state."""
    k1 = f(t, x, params)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1, params)
    k3 = f(t + 0.5 * h, x + 0.5 * h * k2, params)
    k4 = f(t + h, x + h * k3, params)
    return rk4_combine(x, h, k1, k2, k3, k4)
