"""The emulator's parameter table: PX4's (``offboard.px4.params``) and the emulator's own SIM_* (the vehicle as
the controllers are told it, and the actuator controls' full scale)."""

from __future__ import annotations

from offboard.px4.params import ParamSpec, px4_specs


def default_specs() -> list[ParamSpec]:
    """PX4's defaults for the parameters the emulator uses, plus its own SIM_* (vehicle as told)."""
    f = False
    return [
        *px4_specs(),
        ParamSpec("SIM_MASS_KG", f, 1.5, 0.01, 1000.0, "vehicle mass the controller is told (kg)"),
        ParamSpec("SIM_THR_MAX_N", f, 30.0, 0.01, 1e5, "max thrust = actuator controls[3] of 1 (N)"),
        ParamSpec("SIM_TAU_MAX_R", f, 1.0, 1e-4, 1e4, "max roll torque = controls[0] of 1 (N m)"),
        ParamSpec("SIM_TAU_MAX_P", f, 1.0, 1e-4, 1e4, "max pitch torque = controls[1] of 1 (N m)"),
        ParamSpec("SIM_TAU_MAX_Y", f, 0.3, 1e-4, 1e4, "max yaw torque = controls[2] of 1 (N m)"),
    ]
