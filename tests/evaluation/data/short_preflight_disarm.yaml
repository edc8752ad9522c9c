# A campaign of one run that the vehicle ends on the ground: the paper's segment flown by the law on a vehicle
# whose PX4 preflight auto-disarm (COM_DISARM_PRFLT) is shorter than its spool-up and the start of its thrust ramp
# (COM_SPOOLUP_TIME 1 s, at zero thrust: no takeoff can be detected before it ends).
campaign:
  vehicle: short_preflight_vehicle.yaml
  controller_config: ../../../configs/airframe.yaml
  controllers: [nab]
  missions: [../../../configs/missions/paper_segment.yaml]
  seeds: 1
  rate_hz: 100
  hold_s: 3.0
  max_error_m: 5.0
  factors:
    wind_m_s: [0.0]
