"""The controllers the project flies, by name (no imports: the command line's choices load nothing heavy).

``nab`` is the neuro-adaptive law, ``nab-frozen`` the law with its networks frozen, ``se3`` and ``se3-integral``
geometric SE(3) tracking (``offboard.baselines``); ``px4-position`` is no law: the reference streamed to the
vehicle's own position controller (``offboard.service.position_target``). ``offboard.baselines.make_controller``
builds each by this name.
"""

PX4_POSITION = "px4-position"
TRACKING_CONTROLLERS = ("nab", "nab-frozen", "se3", "se3-integral")  # the laws that compute a command
CONTROLLERS = (*TRACKING_CONTROLLERS, PX4_POSITION)
