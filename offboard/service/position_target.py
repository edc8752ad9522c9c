"""``px4-position``: no law; the reference itself, streamed to the vehicle's own position controller.

What a PX4 user does instead of writing a controller: send the reference as SET_POSITION_TARGET_LOCAL_NED
(``MAV_FRAME_LOCAL_NED``) with the position, the velocity and the acceleration feed-forward, the yaw and the yaw
rate, and let PX4's ``mc_pos_control`` (P position, PI velocity, tilt and thrust limits) and its attitude loop fly
it. :class:`PositionTargetStreamer` has the law's interface, so that the service's step and the offline flight
run it where they run a law: at each state sample it samples the reference at the sample's time and returns the
target (:attr:`PositionTargetStreamer.target`) and a ``Command`` holding the position error (the rest NaN: the
thrust and the attitude are the vehicle's, not known here).

The ``type_mask`` is PX4's (``mavlink_receiver``: a set bit ignores that field; ``0x200`` would read the
acceleration as a force, which PX4 refuses): :data:`TRACK_MASK` uses every field; :data:`HOLD_MASK` (the
prestream, the hover setpoints) gives a position, zero velocity and a yaw, and ignores the acceleration.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

from offboard.control.types import Command, VehicleState
from offboard.frames import euler_zyx_from_quat, paper_to_ned, wrap_pi
from offboard.references.base import Reference

TRACK_MASK = 0  # position, velocity, acceleration, yaw and yaw rate all used
HOLD_MASK = (mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
             | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE)


@dataclass(frozen=True, slots=True)
class PositionTargetSetpoint:
    """The fields of one SET_POSITION_TARGET_LOCAL_NED (local NED frame, SI units).

    Attributes
    ----------
    position_ned_m, velocity_ned_m_s, acceleration_ned_m_s2 : ndarray (3,)
        Target position (m), velocity (m/s) and acceleration feed-forward (m/s²), north-east-down.
    yaw_rad : float
        Heading, rad from north towards east.
    yaw_rate_rad_s : float
        Heading rate, rad/s.
    type_mask : int
        PX4's ignore bits (:data:`TRACK_MASK`, :data:`HOLD_MASK`).
    """

    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    acceleration_ned_m_s2: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float
    type_mask: int = TRACK_MASK


def hold_target(position_ned_m: np.ndarray, yaw_rad: float) -> PositionTargetSetpoint:
    """Hold ``position_ned_m`` at heading ``yaw_rad``: zero velocity, zero yaw rate, no acceleration."""
    return PositionTargetSetpoint(np.asarray(position_ned_m, dtype=float).copy(), np.zeros(3), np.zeros(3),
                                  float(yaw_rad), 0.0, HOLD_MASK)


DESCEND_MASK = HOLD_MASK | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE  # a horizontal position, a vertical speed


def descend_here(position_ned_m: np.ndarray, q_ned_frd: np.ndarray, speed_m_s: float) -> PositionTargetSetpoint:
    """Hold the horizontal position of ``position_ned_m`` at the vehicle's heading and descend at ``speed_m_s``
    (the vertical position ignored): what a vehicle on the ground after touchdown is sent, so that PX4's land
    detector sees the descent it asks for and lands it."""
    p = np.asarray(position_ned_m, dtype=float).copy()
    p[2] = 0.0
    return PositionTargetSetpoint(p, np.array([0.0, 0.0, float(speed_m_s)]), np.zeros(3),
                                  float(euler_zyx_from_quat(q_ned_frd)[2]), 0.0, DESCEND_MASK)


def hold_here(position_ned_m: np.ndarray, q_ned_frd: np.ndarray) -> PositionTargetSetpoint:
    """:func:`hold_target` where the vehicle is, at its heading (the prestream and hover setpoint)."""
    return hold_target(position_ned_m, float(euler_zyx_from_quat(q_ned_frd)[2]))


class PositionTargetStreamer:
    """The reference as position targets, with the law's interface (``update(t_s, state) -> Command``).

    Parameters
    ----------
    reference : Reference, optional
        What to follow (``offboard.references.base`` protocol, paper frame); ``set_reference`` replaces it.
    vehicle_params : Mapping[str, float], optional
        Parameters the vehicle's position controller is to fly with (PX4 names, e.g. the MPC_* gains of
        ``offboard.baselines.px4_position.Px4PositionGains.as_dict``); None: the vehicle's own. The offline
        flight makes them the vehicle's parameters; the service sets them with PARAM_SET.

    Attributes
    ----------
    freeze_learning : bool
        Accepted for the service's interface (nothing learns here).
    target : PositionTargetSetpoint or None
        The target of the last update (None before the first).
    """

    name = "px4-position"

    def __init__(self, reference: Reference | None = None,
                 vehicle_params: Mapping[str, float] | None = None) -> None:
        self.freeze_learning = False
        self._reference = reference
        self.vehicle_params: dict[str, float] = {k: float(v) for k, v in (vehicle_params or {}).items()}
        self.target: PositionTargetSetpoint | None = None

    @property
    def reference(self) -> Reference | None:
        return self._reference

    def set_reference(self, reference: Reference) -> None:
        """Follow ``reference`` from the next update on."""
        self._reference = reference

    def restart(self) -> None:
        """Nothing to forget: every target is the reference's sample at its time."""

    def reset(self) -> None:
        """As :meth:`restart`."""

    def set_integral_force(self, force_paper_n: np.ndarray) -> None:
        """Nothing: the vehicle's own position controller holds its integrators (and its hover thrust)."""

    def set_output_saturation(self, force_axes: Sequence[bool] | None = None,
                              torque_axes: Sequence[bool] | None = None) -> None:
        """Accepted and ignored: the vehicle's own controller saturates (and winds down) on its side."""

    def update(self, t_s: float, state: VehicleState | np.ndarray) -> Command:
        """The target for time ``t_s`` (s, the reference's clock) into :attr:`target`; the command holds the
        position error ``ζ_d − ζ`` (paper frame, m) of ``state`` and NaN where the vehicle's controller decides.

        Raises
        ------
        ValueError
            No reference yet, a non-finite time or state, or a non-finite reference sample.
        """
        if self._reference is None:
            raise ValueError("px4-position: no reference to stream")
        x = state.as_array() if isinstance(state, VehicleState) else np.asarray(state, dtype=float)
        t = float(t_s)
        if x.shape != (12,) or not math.isfinite(t) or not math.isfinite(float(np.sum(x))):
            raise ValueError(f"px4-position: non-finite time or state at t={t_s}")
        row = np.asarray(self._reference.sample_many(np.array([t]))[0], dtype=float)
        if not math.isfinite(float(np.sum(row))):
            raise ValueError(f"px4-position: non-finite reference at t={t:.3f} s")
        self.target = PositionTargetSetpoint(paper_to_ned(row[0:3].copy()), paper_to_ned(row[3:6].copy()),
                                             paper_to_ned(row[6:9].copy()), float(wrap_pi(float(row[12]))),
                                             float(row[13]), TRACK_MASK)
        nan3 = np.full(3, math.nan)
        zeros = np.zeros(3)
        return Command(t_s=t, thrust_n=math.nan, tau_generalized_nm=nan3, tau_body_frd_nm=nan3.copy(),
                       q_ned_frd=np.full(4, math.nan), eta_desired_rad=nan3.copy(), force_desired_n=nan3.copy(),
                       position_error_m=row[0:3] - x[0:3], r1=zeros, r2=zeros.copy(), attitude_error_rad=nan3.copy(),
                       w1_norm=0.0, w2_norm=0.0, eta_rate_desired_rad_s=nan3.copy(),
                       body_rates_desired_frd_rad_s=nan3.copy())
