"""Neuro-adaptive backstepping offboard controller for PX4/MAVLink.

The pure law is in ``offboard.control`` (see ``NeuroAdaptiveBackstepping``), the plants in
``offboard.dynamics``, every frame conversion in ``offboard.frames``.
"""

__version__ = "0.1.0"
