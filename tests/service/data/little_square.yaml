# A 1.5 m square at 1.5 m for the controller flights: climb, three sides and back, 0.5 s at each corner.
reference:
  type: waypoints
  points_m:                 # north, east, up (m)
    - [0.0, 0.0, 0.0]
    - [0.0, 0.0, 1.5]
    - [1.5, 0.0, 1.5]
    - [1.5, 1.5, 1.5]
    - [0.0, 1.5, 1.5]
    - [0.0, 0.0, 1.5]
  max_speed_m_s: 1.0
  stop_s: 0.5
  yaw: 0.0
