# Section V's reference as a mission: the minimum-jerk segment from the origin to (20, 5, 10) m in 60 s.
# A mission file holds only a reference: section (schema: offboard/missions.py, docs/missions.md); --mission FILE
# on offboard run | replicate | demo replaces the scenario's reference with it.
reference:
  type: minimum_jerk        # quintic, at rest at both ends, held after tf_s
  start_m: [0.0, 0.0, 0.0]  # north, east, up (m)
  end_m: [20.0, 5.0, 10.0]
  t0_s: 0.0
  tf_s: 60.0
  yaw: 0.0                  # psi_d (rad), constant
