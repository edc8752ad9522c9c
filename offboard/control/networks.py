"""The two one-hidden-layer networks of Section III: fixed input weights V, tuned output weights Ŵ.

``ν̂ = Ŵᵀ μ(X)``, ``μ(X) = σ(Vᵀ X)`` with the logistic sigmoid σ and ``L`` hidden units. Ŵ is tuned online by
laws (35)/(36)::

    dŴ/dt = F μ rᵀ − κ ‖r‖ F Ŵ

with ``r = (r1, r2)`` the stacked sliding errors. Ŵ (L, n_out) is stored column-major in the controller's
packed state (as the listing's ``reshape(x(...), L, out)``), so ``W[i, j]`` is ``w[j*L + i]``.
"""

from __future__ import annotations

import math

import numpy as np

from offboard._jit import njit
from offboard.mat3 import mtv


@njit(cache=True)
def hidden_layer(V: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``μ = σ(Vᵀ X)`` (L,) for input weights V (n_in, L) and input X (n_in,)."""
    a = mtv(V, X)
    mu = np.empty(a.shape[0])
    for j in range(a.shape[0]):
        mu[j] = 1.0 / (1.0 + math.exp(-a[j]))
    return mu


@njit(cache=True)
def network_output(w: np.ndarray, offset: int, L: int, n_out: int, mu: np.ndarray) -> np.ndarray:
    """``Ŵᵀ μ`` (n_out,) with Ŵ (L, n_out) read column-major from ``w[offset:]``."""
    y = np.empty(n_out)
    for j in range(n_out):
        s = 0.0
        base = offset + j * L
        for i in range(L):
            s += w[base + i] * mu[i]
        y[j] = s
    return y


@njit(cache=True)
def tuning_law(
    gain: np.ndarray, mu: np.ndarray, r_own: np.ndarray, w: np.ndarray, offset: int, kappa: float,
    r_norm: float, out: np.ndarray, out_offset: int,
) -> None:
    """Write ``dŴ/dt = F μ r_ownᵀ − κ ‖r‖ F Ŵ`` (laws 35/36), column-major, into ``out[out_offset:]``.

    ``gain`` is F (L, L), ``r_own`` the network's own sliding error (r1 for network 1, r2 for network 2) and
    ``r_norm`` the norm of the stacked ``r = (r1, r2)``.
    """
    L = mu.shape[0]
    n_out = r_own.shape[0]
    Fmu = np.empty(L)
    for i in range(L):
        s = 0.0
        for k in range(L):
            s += gain[i, k] * mu[k]
        Fmu[i] = s
    kr = kappa * r_norm
    for j in range(n_out):
        base = offset + j * L
        for i in range(L):
            s = 0.0
            for k in range(L):
                s += gain[i, k] * w[base + k]
            out[out_offset + j * L + i] = Fmu[i] * r_own[j] - kr * s
