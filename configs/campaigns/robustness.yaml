# The robustness campaign of docs/evaluation.md: every controller, every mission of configs/missions, on the
# emulator's default vehicle (configs/vehicles/default.yaml: sensor noise, a 10 ms late estimator at 100 Hz, gusts of
# 0.8 m/s, THR_MDL_FAC off the motors' curve), with the vehicle's mass and inertia 30 % below, equal to or 30 %
# above what the controllers are told and a steady wind of 0, 2.5 or 5 m/s from a direction drawn per seed.
# Every controller flies the gains the one tuning procedure gave it (configs/baselines/gains.yaml); px4-position is
# the vehicle's own PX4-like position controller, sent the same reference as position targets, with its MPC_* gains
# tuned by the same procedure and set as the vehicle's parameters. 5 controllers x 4 missions x 9 scenarios x 20
# seeds: 3600 flights.
#   offboard campaign configs/campaigns/robustness.yaml --out out/robustness        (resumes when rerun)
campaign:
  vehicle: ../vehicles/default.yaml
  controller_config: ../airframe.yaml
  gains: ../baselines/gains.yaml
  controllers: [nab, nab-frozen, se3, se3-integral, px4-position]
  missions: [../missions/paper_segment.yaml, ../missions/square.yaml, ../missions/circle.yaml,
             ../missions/figure8.yaml]
  seeds: 20                 # seed k: the same wind direction, gusts and noise for every controller (common numbers)
  rate_hz: 100              # control steps per second (one per estimator sample)
  hold_s: 3.0               # flown at the end point after the reference ends
  max_error_m: 5.0          # a position error beyond this fails the run
  factors:
    mass_error: [-0.3, 0.0, 0.3]
    wind_m_s: [0.0, 2.5, 5.0]
