"""Input and output of the controller: the vehicle state it reads and the command it returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np


@dataclass(frozen=True)
class VehicleState:
    """Vehicle state in the paper frame (see ``offboard.frames``).

    Attributes
    ----------
    position_m : ndarray (3,)
        ζ = (north, east, up), m.
    velocity_m_s : ndarray (3,)
        ζ̇, m/s.
    eta_rad : ndarray (3,)
        η = (ψ, θ, φ), rad, in the Z-X-Y reading of ``offboard.frames``.
    eta_rate_rad_s : ndarray (3,)
        η̇, rad/s.
    """

    position_m: np.ndarray
    velocity_m_s: np.ndarray
    eta_rad: np.ndarray
    eta_rate_rad_s: np.ndarray

    @staticmethod
    def from_array(x: np.ndarray) -> VehicleState:
        """From the plant's packed (12,) state ``(ζ, ζ̇, η, η̇)``."""
        x = np.asarray(x, dtype=float)
        return VehicleState(x[0:3], x[3:6], x[6:9], x[9:12])

    def as_array(self) -> np.ndarray:
        """The packed (12,) state ``(ζ, ζ̇, η, η̇)``."""
        return np.concatenate([self.position_m, self.velocity_m_s, self.eta_rad, self.eta_rate_rad_s]).astype(float)


class Command(NamedTuple):
    """One output of the law (immutable; a named tuple because one is built per control step).

    Attributes
    ----------
    t_s : float
        Time of the state it answers, s.
    thrust_n : float
        Total thrust ``u_d``, N.
    tau_generalized_nm : ndarray (3,)
        τ of eq. (31), the generalized torque on η = (ψ, θ, φ), N·m (what the paper's plant takes).
    tau_body_frd_nm : ndarray (3,)
        The same torque on the body axes (roll, pitch, yaw = FRD x, y, z), ``T^{-T} τ``, N·m.
    q_ned_frd : ndarray (4,)
        Attitude setpoint (w, x, y, z): thrust axis along ``force_desired_n`` at heading ψ_d.
    eta_desired_rad : ndarray (3,)
        (ψ_d, θ_d, φ_d) from the inverse kinematics, rad.
    force_desired_n : ndarray (3,)
        F̂_d, paper frame, N.
    position_error_m, r1, r2, attitude_error_rad : ndarray (3,)
        e1 = ζ_d − ζ, the sliding errors (7) and (25), e2.
    w1_norm, w2_norm : float
        ‖Ŵ1‖_F, ‖Ŵ2‖_F.
    eta_rate_desired_rad_s : ndarray (3,)
        η̇_d as the attitude loop uses it (analytic in paper mode, the backward difference in faithful mode).
    body_rates_desired_frd_rad_s : ndarray (3,)
        The same as body rates (p, q, r) at the desired attitude, ``T(η_d) η̇_d``: a feed-forward for rate loops.
    """

    t_s: float
    thrust_n: float
    tau_generalized_nm: np.ndarray
    tau_body_frd_nm: np.ndarray
    q_ned_frd: np.ndarray
    eta_desired_rad: np.ndarray
    force_desired_n: np.ndarray
    position_error_m: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    attitude_error_rad: np.ndarray
    w1_norm: float
    w2_norm: float
    eta_rate_desired_rad_s: np.ndarray
    body_rates_desired_frd_rad_s: np.ndarray


class TrackingController(Protocol):
    """What every controller here offers (the law's interface; the baselines have it too): what the service and
    the offline flight call."""

    freeze_learning: bool

    @property
    def mass_kg(self) -> float:
        """The mass the controller is told, kg (what its thrust is computed for; the service normalizes by it)."""
        ...

    def update(self, t_s: float, state: VehicleState | np.ndarray) -> Command: ...

    def set_reference(self, reference: object) -> None: ...

    def restart(self) -> None: ...

    def set_output_saturation(self, force_axes: object = None, torque_axes: object = None) -> None: ...

    def set_integral_force(self, force_paper_n: np.ndarray) -> None: ...


@dataclass(frozen=True)
class KernelState:
    """A controller's state as a compiled loop composes its compiled step (``offboard.evaluation.compiled_flight``).

    Attributes
    ----------
    arrays : tuple of ndarray
        What the step takes, in the step's argument order, shared with the controller: the loop updates them in
        place, so that the controller goes on from where the loop left it.
    written : tuple of ndarray
        Those of ``arrays`` the step writes (a loop that hands the flight back restores them).
    t_prev_s : float or None
        The time of the last update (None: the next update initializes).
    after_failure : bool
        The last update failed: the next one starts over its clock.
    """

    arrays: tuple[np.ndarray, ...]
    written: tuple[np.ndarray, ...]
    t_prev_s: float | None
    after_failure: bool


class CompiledController(TrackingController, Protocol):
    """A controller a compiled loop can fly: its step is a compiled kernel over :class:`KernelState`'s arrays."""

    def kernel_state(self) -> KernelState: ...

    def set_clock(self, t_prev_s: float | None, after_failure: bool) -> None:
        """Take the clock a compiled loop left (see :class:`KernelState`)."""
        ...
