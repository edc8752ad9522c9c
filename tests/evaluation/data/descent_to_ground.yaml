# A descent from 1.5 m to 1.5 m below the ground in 3 s: the vehicle lands and the controller, asked to go lower,
# lowers its thrust to idle (an offboard vehicle held at its hover thrust on the ground is not landed for PX4).
reference:
  type: minimum_jerk
  start_m: [0.0, 0.0, 1.5]
  end_m: [0.0, 0.0, -1.5]
  tf_s: 3.0
