# 1.5 m north and 0.5 m up in 3 s, from a hover 1.5 m up (the vehicle starts there): a short flight for tests.
reference:
  type: minimum_jerk
  start_m: [0.0, 0.0, 1.5]
  end_m: [1.5, 0.0, 2.0]
  tf_s: 3.0
