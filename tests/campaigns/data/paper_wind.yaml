# Wind on the paper's plant, which has no wind model: refused before anything flies.
campaign:
  vehicle: paper_noisy.yaml
  controller_config: ../../../configs/paper.yaml
  controllers: [nab]
  missions: [short_move.yaml]
  seeds: 1
  output: torque
  factors:
    wind_m_s: [0.0, 2.0]
