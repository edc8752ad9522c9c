"""PX4's position-loop gains (``mc_pos_control``'s MPC_* parameters) as a gains value of ``px4-position``.

``px4-position`` has no controller of its own here: the vehicle's position controller flies the reference
(``offboard.service.position_target``). Its gains are the vehicle's parameters, set with PARAM_SET before the
flight (``offboard run --controller px4-position --gains FILE``) or, offline, as the vehicle file's ``params``.
A gains file lists them under their PX4 names::

    controllers:
      px4-position:
        gains: {MPC_XY_P: 0.95, MPC_Z_P: 1.0, MPC_XY_VEL_P_ACC: 1.8, MPC_XY_VEL_I_ACC: 0.4,
                MPC_Z_VEL_P_ACC: 4.0, MPC_Z_VEL_I_ACC: 2.0}

The emulator's position controller (``sim_bridge.control.PositionController``, as PX4's) is P on position, PI on
velocity, and the acceleration it asks for plus the reference's feed-forward; it has no velocity D term.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from offboard.control.names import PX4_POSITION
from offboard.px4.params import ParamSpec, px4_specs

__all__ = ["PARAM_NAMES", "PX4_POSITION", "Px4PositionGains", "param_specs", "position_loop_characteristic",
           "px4_position_poles"]

# Field of Px4PositionGains -> the PX4 parameter it is.
PARAM_NAMES = {
    "xy_p_1_s": "MPC_XY_P",
    "z_p_1_s": "MPC_Z_P",
    "xy_vel_p_1_s": "MPC_XY_VEL_P_ACC",
    "xy_vel_i_1_s2": "MPC_XY_VEL_I_ACC",
    "z_vel_p_1_s": "MPC_Z_VEL_P_ACC",
    "z_vel_i_1_s2": "MPC_Z_VEL_I_ACC",
}


def param_specs() -> dict[str, ParamSpec]:
    """PX4's specification (default, allowed range) of each gain, by MPC_* name (``offboard.px4.params``)."""
    specs = {s.name: s for s in px4_specs()}
    return {name: specs[name] for name in PARAM_NAMES.values()}


@dataclass(frozen=True)
class Px4PositionGains:
    """PX4's position-loop gains: ``a = K_v (K_p (p_ref − p) + v_ref − v) + K_i ∫(...) + a_ref`` per axis.

    Attributes
    ----------
    xy_p_1_s, z_p_1_s : float
        MPC_XY_P, MPC_Z_P: position → velocity gain, 1/s.
    xy_vel_p_1_s, z_vel_p_1_s : float
        MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC: velocity error → acceleration, (m/s²)/(m/s) = 1/s.
    xy_vel_i_1_s2, z_vel_i_1_s2 : float
        MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC: integral of the velocity error → acceleration, 1/s².
    """

    xy_p_1_s: float
    z_p_1_s: float
    xy_vel_p_1_s: float
    xy_vel_i_1_s2: float
    z_vel_p_1_s: float
    z_vel_i_1_s2: float

    @classmethod
    def defaults(cls) -> Px4PositionGains:
        """PX4's default values (``offboard.px4.params.px4_specs``)."""
        specs = param_specs()
        return cls(**{f: float(specs[p].value) for f, p in PARAM_NAMES.items()})

    @classmethod
    def from_params(cls, params: dict[str, float]) -> Px4PositionGains:
        """From ``{MPC_* name: value}`` (every one of ``PARAM_NAMES``' values present)."""
        return cls(**{f: float(params[p]) for f, p in PARAM_NAMES.items()})

    def as_dict(self) -> dict[str, float]:
        """``{MPC_* name: value}``: the parameters to set on the vehicle (and the gains file's keys)."""
        return {PARAM_NAMES[f.name]: float(getattr(self, f.name)) for f in fields(self)}

    def check(self) -> None:
        """ValueError naming the first gain that is not finite or outside PX4's allowed range."""
        specs = param_specs()
        for name, value in self.as_dict().items():
            s = specs[name]
            if not (math.isfinite(value) and s.min_value <= value <= s.max_value):
                raise ValueError(f"{name} = {value:g} is outside PX4's range [{s.min_value:g}, {s.max_value:g}]")

    def axis_gains(self) -> np.ndarray:
        """``[[K_p, K_v, K_i]]`` per axis (north, east, down): 1/s, 1/s, 1/s²."""
        xy = [self.xy_p_1_s, self.xy_vel_p_1_s, self.xy_vel_i_1_s2]
        return np.array([xy, xy, [self.z_p_1_s, self.z_vel_p_1_s, self.z_vel_i_1_s2]], dtype=float)


def position_loop_characteristic(k_p_1_s: float, k_v_1_s: float, k_i_1_s2: float) -> np.ndarray:
    """Coefficients (highest power first) of one axis of PX4's cascade linearized about hover.

    With ``a = K_v (K_p e + ė) + K_i ∫(K_p e + ė)`` acting on a double integrator (the attitude loop taken as
    ideal, the hover thrust as known), the error ``e = p_ref − p`` obeys
    ``e‴ + K_v ë + (K_v K_p + K_i) ė + K_i K_p e = 0``.
    """
    return np.array([1.0, k_v_1_s, k_v_1_s * k_p_1_s + k_i_1_s2, k_i_1_s2 * k_p_1_s], dtype=float)


def px4_position_poles(gains: Px4PositionGains) -> np.ndarray:
    """Poles (rad/s) of the three axes' linearized position loops, all together (:func:`position_loop_characteristic`;
    a zero gain drops the roots it makes vanish)."""
    poles = []
    for k_p, k_v, k_i in gains.axis_gains():
        poles.append(np.roots(np.trim_zeros(position_loop_characteristic(k_p, k_v, k_i), "b")))
    return np.concatenate(poles)
