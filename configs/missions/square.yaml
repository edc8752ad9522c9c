# A 4 m square at 2.5 m: climb, then the four sides, stopping 1 s at each corner (minimum-jerk moves, rest to rest).
reference:
  type: waypoints
  points_m:                 # north, east, up (m); the first is where it starts
    - [0.0, 0.0, 0.0]
    - [0.0, 0.0, 2.5]
    - [4.0, 0.0, 2.5]
    - [4.0, 4.0, 2.5]
    - [0.0, 4.0, 2.5]
    - [0.0, 0.0, 2.5]
  max_speed_m_s: 1.0        # each move's duration from its length: peak speed 1 m/s (or give durations_s / times_s)
  stop_s: 1.0               # at rest this long at each inner waypoint (omit to fly through them, rounded)
  yaw: 0.0                  # psi_d (rad), constant
