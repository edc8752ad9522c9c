# The robustness campaign (robustness.yaml) on its one mission that starts on the ground: the paper's segment,
# (20, 5, 10) m in 60 s from rest on the ground, taken off and landed by the service's ground phases
# (docs/service.md), every controller, mass 30 % below, equal to or 30 % above what the controllers are told,
# wind 0 / 2.5 / 5 m/s, 20 seeds: 900 flights.
#   offboard campaign configs/campaigns/ground_start.yaml --out out/ground_start        (resumes when rerun)
campaign:
  vehicle: ../vehicles/default.yaml
  controller_config: ../airframe.yaml
  gains: ../baselines/gains.yaml
  controllers: [nab, nab-frozen, se3, se3-integral, px4-position]
  missions: [../missions/paper_segment.yaml]
  seeds: 20
  rate_hz: 100
  hold_s: 3.0
  max_error_m: 5.0
  factors:
    mass_error: [-0.3, 0.0, 0.3]
    wind_m_s: [0.0, 2.5, 5.0]
