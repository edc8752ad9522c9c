# The robustness campaign's hardest ground start (robustness.yaml's paper segment on a vehicle 30 % heavier than
# its controllers are told): the paper's segment, (20, 5, 10) m in 60 s from rest on the ground, taken off and
# landed by the service's ground phases (docs/service.md), every controller, wind 0 / 2.5 / 5 m/s, 20 seeds:
# 300 flights.
#   offboard campaign configs/campaigns/ground_start_heavy.yaml --out out/ground_start_heavy   (resumes when rerun)
campaign:
  vehicle: ../sim/default.yaml
  controller_config: ../airframe.yaml
  gains: ../baselines/gains.yaml
  controllers: [nab, nab-frozen, se3, se3-integral, px4-position]
  missions: [../missions/paper_segment.yaml]
  seeds: 20
  rate_hz: 100
  hold_s: 3.0
  max_error_m: 5.0
  factors:
    mass_error: [0.3]
    wind_m_s: [0.0, 2.5, 5.0]
