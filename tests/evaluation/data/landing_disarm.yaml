# SE(3) flies a descent below the ground and holds its end point for 6 s: PX4's land detector sees the vehicle
# landed (on the ground, still, at low throttle) and COM_DISARM_LAND (2 s) disarms it during the hold.
campaign:
  vehicle: ../../../configs/sim/default.yaml
  controller_config: ../../../configs/airframe.yaml
  controllers: [se3]
  missions: [descent_to_ground.yaml]
  seeds: 1
  rate_hz: 100
  hold_s: 6.0
  max_error_m: 5.0
  factors:
    wind_m_s: [0.0]
