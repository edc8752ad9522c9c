# What the law's networks buy: the law (nab) against the same law with its networks held at zero (nab-frozen), both
# with the gains `offboard tune` writes for the default vehicle (configs/controllers/default.yaml: learning rates
# normalized by mass and inertia, f1 = f2 = 1, the weight bound on, the error to the reference and the wrapped
# heading in the networks' inputs). The figure-eight on the default vehicle (noise, gusts, thrust curve), its mass
# 30 % below, equal to or 30 % above what the controller is told, a steady wind of 0, 2.5 or 5 m/s, the state 10 ms
# (the file's) or 40 ms late; 10 seeds, the same wind, gusts and noise for both controllers: 360 flights.
#   offboard campaign configs/campaigns/networks.yaml --out out/networks --jobs 2     (resumes when rerun)
campaign:
  vehicle: ../vehicles/default.yaml
  controller_config: ../controllers/default.yaml
  controllers: [nab, nab-frozen]
  missions: [../missions/figure8.yaml]
  seeds: 10
  rate_hz: 100
  hold_s: 3.0
  max_error_m: 5.0
  factors:
    mass_error: [-0.3, 0.0, 0.3]
    wind_m_s: [0.0, 2.5, 5.0]
    estimator_delay_s: [0.01, 0.04]
