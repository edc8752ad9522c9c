# The robustness campaign (robustness.yaml) on the paper's segment alone: the one mission that starts on the ground
# (a climb at a few cm/s in its first seconds), where PX4's land detector and auto-disarm take part. Same vehicle,
# factors, controllers, gains and seeds as robustness.yaml; its runs are robustness.yaml's paper-segment runs.
#   offboard campaign configs/campaigns/robustness_paper_segment.yaml --out out/robustness_paper_segment
campaign:
  vehicle: ../sim/default.yaml
  controller_config: ../airframe.yaml
  gains: ../baselines/gains.yaml
  controllers: [nab, nab-frozen, se3, se3-integral, px4-position]
  missions: [../missions/paper_segment.yaml]
  seeds: 20                 # seed k: the same wind direction, gusts and noise for every controller (common numbers)
  rate_hz: 100              # control steps per second (one per estimator sample)
  hold_s: 3.0               # flown at the end point after the reference ends
  max_error_m: 5.0          # a position error beyond this fails the run
  factors:
    mass_error: [-0.3, 0.0, 0.3]
    wind_m_s: [0.0, 2.5, 5.0]
