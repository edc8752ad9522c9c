# The shipped robustness campaign's failing cell as one run: the paper's segment (a climb from the ground at a few
# cm/s in its first seconds) flown by the law on a vehicle 30 % heavier than it is told, no wind, seed 0. The
# vehicle never leaves the ground and PX4's preflight auto-disarm (COM_DISARM_PRFLT) ends the flight.
campaign:
  vehicle: ../../../configs/sim/default.yaml
  controller_config: ../../../configs/airframe.yaml
  controllers: [nab]
  missions: [../../../configs/missions/paper_segment.yaml]
  seeds: 1
  rate_hz: 100
  hold_s: 3.0
  max_error_m: 5.0
  factors:
    mass_error: [0.3]
    wind_m_s: [0.0]
