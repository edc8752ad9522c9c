"""The paper's Lagrangian quadrotor, eqs. (1)-(5), with the Section V uncertainty terms.

State ``x`` (12,) in the paper frame (see ``offboard.frames``)::

    x = (x, y, z, ẋ, ẏ, ż, ψ, θ, φ, ψ̇, θ̇, φ̇)     metres (north, east, up), m/s, rad, rad/s

Inputs: total thrust ``u`` (N) along the body thrust axis, and the *generalized* torque ``τ`` (N·m) on
``η = (ψ, θ, φ)``. This module reproduces the paper and its listing as printed, including two of the seed
defects documented in ``docs/seed-notes.md``:

* ``T_η`` uses sin/cos of ψ in its rate columns where a Z-Y-X map has φ (``t_eta_listing``);
* eq. (5) ignores yaw: the thrust direction depends on θ and φ only;

and ``C(η, η̇)`` is eq. (4) computed exactly as the listing computes it (``coriolis_listing``). The
alternative ``coriolis_christoffel`` is the textbook Coriolis matrix of the same ``J(η)``, for which
``J̇ - 2C`` is skew-symmetric (tested); the listing's is not.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from offboard._jit import njit
from offboard.mat3 import mm, mv, solve3

STATE_SIZE = 12
STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "psi", "theta", "phi", "psidot", "thetadot", "phidot")


class PaperPlantParams(NamedTuple):
    """Parameters of the Lagrangian plant (all SI).

    Attributes
    ----------
    mass_kg : float
        ``m``.
    gravity_m_s2 : float
        ``g``, acting along ``-z`` (paper frame is z-up).
    sigma_kg_m2 : ndarray (3, 3)
        ``Σ``, the body inertia matrix.
    uncertainty_xyz_gain, uncertainty_eta_gain : float
        Scale of the Section V terms ``A_xyz`` and ``A_η`` (1.0 = the paper; 0.0 = none).
    coriolis : int
        0 = eq. (4) as the listing computes it, 1 = Christoffel-symbol Coriolis matrix of ``J(η)``.
    """

    mass_kg: float
    gravity_m_s2: float
    sigma_kg_m2: np.ndarray
    uncertainty_xyz_gain: float
    uncertainty_eta_gain: float
    coriolis: int


CORIOLIS_LISTING = 0
CORIOLIS_CHRISTOFFEL = 1


@njit(cache=True)
def t_eta_listing(eta: np.ndarray) -> np.ndarray:
    """The paper's ``T_η`` (3, 3) exactly as printed (rate columns use ψ)."""
    psi, th = eta[0], eta[1]
    return np.array(
        [
            [-math.sin(th), 0.0, 1.0],
            [math.cos(th) * math.sin(psi), math.cos(psi), 0.0],
            [math.cos(th) * math.cos(psi), -math.sin(psi), 0.0],
        ]
    )


@njit(cache=True)
def t_eta_dot_listing(eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """Time derivative of ``t_eta_listing`` (3, 3), as the listing writes it."""
    psi, th = eta[0], eta[1]
    dpsi, dth = eta_dot[0], eta_dot[1]
    return np.array(
        [
            [-math.cos(th) * dth, 0.0, 0.0],
            [-math.sin(th) * dth * math.sin(psi) + math.cos(psi) * dpsi * math.cos(th), -math.sin(psi) * dpsi, 0.0],
            [-math.sin(th) * dth * math.cos(psi) - math.sin(psi) * dpsi * math.cos(th), -math.cos(psi) * dpsi, 0.0],
        ]
    )


@njit(cache=True)
def inertia_matrix(eta: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``J(η) = T_ηᵀ Σ T_η`` (3, 3), eq. (3)."""
    T = t_eta_listing(eta)
    return mm(T.T.copy(), mm(sigma, T))


@njit(cache=True)
def coriolis_listing(eta: np.ndarray, eta_dot: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``C(η, η̇)`` (3, 3) of eq. (4), ``2 T_ηᵀ Σ Ṫ_η - c/2``, with ``c`` exactly as in the listing.

    The listing's ``c`` is its hand-written form of ``∂/∂η (η̇ᵀ J η̇)``; it uses only Σ's diagonal.
    """
    psi, th = eta[0], eta[1]
    d1, d2, d3 = eta_dot[0], eta_dot[1], eta_dot[2]
    s11, s22, s33 = sigma[0, 0], sigma[1, 1], sigma[2, 2]
    sth, cth, sps, cps = math.sin(th), math.cos(th), math.sin(psi), math.cos(psi)
    c = np.zeros((3, 3))
    c[0, 0] = (2.0 * s22 * cth**2 * sps * cps - 2.0 * s33 * cth**2 * cps * sps) * d1 + (
        (s22 - s33) * cth * (cps**2 - sps**2)
    ) * d2
    c[0, 1] = (
        (2.0 * s11 * sth * cth - 2.0 * s22 * sps**2 * sth * cth - 2.0 * s33 * sth * cth * cps**2) * d1
        - ((s22 - s33) * sps * cps * sth) * d2
        - s11 * cth * d3
    )
    c[1, 0] = ((s22 - s33) * cth * (cps**2 - sps**2)) * d1 + (
        -2.0 * s22 * cps * sps + 2.0 * s33 * sps * cps
    ) * d2
    c[1, 1] = (-(s22 - s33) * sth * sps * cps) * d1
    c[2, 1] = -s11 * cth * d1
    T = t_eta_listing(eta)
    Td = t_eta_dot_listing(eta, eta_dot)
    return 2.0 * mm(T.T.copy(), mm(sigma, Td)) - 0.5 * c


@njit(cache=True)
def inertia_matrix_partials(eta: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``∂J/∂η_k`` (3, 3, 3), index ``[k, i, j]``, by central differences of the analytic ``J`` (h = 1e-6 rad)."""
    out = np.zeros((3, 3, 3))
    h = 1e-6
    for k in range(3):
        ep = eta.copy()
        em = eta.copy()
        ep[k] += h
        em[k] -= h
        out[k] = (inertia_matrix(ep, sigma) - inertia_matrix(em, sigma)) / (2.0 * h)
    return out


@njit(cache=True)
def coriolis_christoffel(eta: np.ndarray, eta_dot: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Coriolis matrix of ``J(η)`` from Christoffel symbols; ``J̇ - 2C`` is skew-symmetric for this one."""
    dJ = inertia_matrix_partials(eta, sigma)
    C = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += 0.5 * (dJ[k, i, j] + dJ[j, i, k] - dJ[i, j, k]) * eta_dot[k]
            C[i, j] = s
    return C


@njit(cache=True)
def uncertainty_xyz(x: np.ndarray) -> np.ndarray:
    """Section V's ``A_xyz = (ẋ² φ̇, ẏ² θ̇, ż² ψ̇)`` (N)."""
    return np.array([x[3] ** 2 * x[11], x[4] ** 2 * x[10], x[5] ** 2 * x[9]])


@njit(cache=True)
def uncertainty_eta(x: np.ndarray) -> np.ndarray:
    """Section V's ``A_η = (ẋ φ̇², ẏ θ̇², ż ψ̇²)`` (N·m)."""
    return np.array([x[3] * x[11] ** 2, x[4] * x[10] ** 2, x[5] * x[9] ** 2])


@njit(cache=True)
def thrust_force(u_n: float, eta: np.ndarray) -> np.ndarray:
    """Eq. (5): ``F_d = u (-sin θ, cos θ sin φ, cos θ cos φ)`` (N, paper frame); ignores ψ as printed."""
    th, phi = eta[1], eta[2]
    return u_n * np.array([-math.sin(th), math.cos(th) * math.sin(phi), math.cos(th) * math.cos(phi)])


@njit(cache=True)
def plant_derivative(x: np.ndarray, u_n: float, tau: np.ndarray, p: PaperPlantParams) -> np.ndarray:
    """``ẋ`` (12,) of eqs. (1)-(2) for thrust ``u_n`` (N) and generalized torque ``tau`` (3,) (N·m).

    Operations follow the listing's order so that the faithful replication matches Octave to rounding.
    """
    m, g = p.mass_kg, p.gravity_m_s2
    eta = x[6:9]
    eta_dot = x[9:12]
    axyz = p.uncertainty_xyz_gain * uncertainty_xyz(x)
    aeta = p.uncertainty_eta_gain * uncertainty_eta(x)
    th, phi = eta[1], eta[2]
    xd = np.empty(12)
    xd[0] = x[3]
    xd[1] = x[4]
    xd[2] = x[5]
    xd[3] = (-u_n / m) * math.sin(th) + (1.0 / m) * axyz[0]
    xd[4] = (u_n / m) * math.cos(th) * math.sin(phi) + (1.0 / m) * axyz[1]
    xd[5] = (u_n / m) * math.cos(th) * math.cos(phi) - g + (1.0 / m) * axyz[2]
    J = inertia_matrix(eta, p.sigma_kg_m2)
    if p.coriolis == CORIOLIS_LISTING:
        C = coriolis_listing(eta, eta_dot, p.sigma_kg_m2)
    else:
        C = coriolis_christoffel(eta, eta_dot, p.sigma_kg_m2)
    eta_dd = solve3(J, tau - mv(C, eta_dot) + aeta)
    xd[6] = eta_dot[0]
    xd[7] = eta_dot[1]
    xd[8] = eta_dot[2]
    xd[9] = eta_dd[0]
    xd[10] = eta_dd[1]
    xd[11] = eta_dd[2]
    return xd


@njit(cache=True)
def plant_derivative_held_input(t: float, x: np.ndarray, params: tuple) -> np.ndarray:
    """``f(t, x, (p, u_n, tau))`` for ``rk4_step``: the plant under an input held over the step."""
    p, u_n, tau = params
    return plant_derivative(x, u_n, tau, p)


def default_params() -> PaperPlantParams:
    """Section V's plant: Σ = diag(5, 5, 5) kg·m², m = 1 kg, g = 9.81 m/s², the paper's uncertainty terms."""
    return PaperPlantParams(1.0, 9.81, np.diag([5.0, 5.0, 5.0]), 1.0, 1.0, CORIOLIS_LISTING)
