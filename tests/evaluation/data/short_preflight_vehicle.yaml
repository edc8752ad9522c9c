# The ideal rigid body with PX4's preflight auto-disarm at 0.5 s, within its 1 s spool-up: armed that long without a detected takeoff, it
# disarms itself.
plant:
  model: rigid_body
vehicle:
  params:
    COM_DISARM_PRFLT: 0.5
