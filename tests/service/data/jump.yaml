# A reference that jumps 30 m north in 0.5 s at constant altitude: the law's horizontal demand saturates the
# tilt for seconds. configs/airframe.yaml's gains (a vehicle's own attitude loop), the CLI tests' vehicle.
plant:
  model: paper
  mass_kg: 1.0
  gravity_m_s2: 9.81
  sigma_kg_m2: [5.0, 5.0, 5.0]
controller:
  mode: paper
  mass_kg: 1.0
  gravity_m_s2: 9.81
  sigma_kg_m2: [5.0, 5.0, 5.0]
  hidden_units: 10
  Lambda1: 1.0
  Lambda2: 1.0
  K_r1: 3.0
  K_r2: 15.0
  K_i1: 0.5
  K_i2: 5.0
  F1: 0.02
  F2: 0.02
  kappa: 0.01
  input_weights:
    v1_csv: ../../../configs/weights/v1.csv
    v2_csv: ../../../configs/weights/v2.csv
trajectory:
  type: minimum_jerk
  start_m: [0.0, 0.0, 0.0]
  end_m: [30.0, 0.0, 0.0]
  t0_s: 0.0
  tf_s: 0.5
  allow_saturation: true    # far beyond the tilt limit on purpose: the test is about saturation
simulation:
  duration_s: 0.5
  dt_s: 0.01
