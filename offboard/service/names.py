"""The controllers the service can fly, by name (no imports: the command line's choices load nothing heavy).

``nab`` is the neuro-adaptive law, ``nab-frozen`` the law with its networks frozen, ``se3`` and ``se3-integral``
geometric SE(3) tracking (``offboard.baselines``); ``px4-position`` is no law: the reference streamed to the
vehicle's own position controller (``offboard.service.position_target``).
"""

PX4_POSITION = "px4-position"
CONTROLLERS = ("nab", "nab-frozen", "se3", "se3-integral", PX4_POSITION)
# Who takes off a vehicle standing on the ground (mission.takeoff): the service's ground phases with the
# controller (offboard.service.ground), PX4's AUTO.TAKEOFF, or the reference itself, flown by the law from the
# ground as written after the spool-up (the paper's Section V). Who lands it (mission.landing): the service's
# ground phases, or PX4's AUTO.LAND.
TAKEOFF_BY = ("law", "px4", "reference")
LANDING_BY = ("law", "px4")
