# A short flight for the CLI tests: configs/airframe.yaml's gains, a 3 s leg of (1, 0.5, 1) m.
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
  end_m: [1.0, 0.5, 1.0]
  t0_s: 0.0
  tf_s: 3.0
simulation:
  duration_s: 3.0
  dt_s: 0.01
