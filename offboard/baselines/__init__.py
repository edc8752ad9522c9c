"""What users fly instead of the neuro-adaptive law, with its interface: geometric SE(3) tracking (with and
without a bounded position integral) and the law with its networks frozen at zero. Controllers by name:
:func:`make_controller` (``nab``, ``nab-frozen``, ``se3``, ``se3-integral``). PX4's own position controller
(``px4-position``) has its gains as the vehicle's MPC_* parameters: :class:`Px4PositionGains`."""

from offboard.baselines.factory import (
    NabGains,
    TrackingController,
    default_gains,
    load_gains,
    make_controller,
)
from offboard.baselines.frozen import FrozenNetworks
from offboard.baselines.px4_position import Px4PositionGains
from offboard.baselines.se3 import Se3Controller, Se3Gains, Se3Params

__all__ = [
    "FrozenNetworks",
    "NabGains",
    "Px4PositionGains",
    "Se3Controller",
    "Se3Gains",
    "Se3Params",
    "TrackingController",
    "default_gains",
    "load_gains",
    "make_controller",
]
