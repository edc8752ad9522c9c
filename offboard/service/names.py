"""The service's choices of who flies the ground phases (no imports: the command line's choices load nothing heavy).

Who takes off a vehicle standing on the ground (mission.takeoff): the service's ground phases with the controller
(offboard.service.ground), PX4's AUTO.TAKEOFF, or the reference itself, flown by the law from the ground as written
after the spool-up (the paper's Section V). Who lands it (mission.landing): the service's ground phases, or PX4's
AUTO.LAND.
"""

TAKEOFF_BY = ("law", "px4", "reference")
LANDING_BY = ("law", "px4")
