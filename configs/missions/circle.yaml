# Two laps of a 3 m circle at 2.5 m, 20 s a lap, speed ramped in over 5 s and out over 5 s (45 s in all).
# It starts north of its centre: above the origin. Fly it from the ground with trajectory_start: config (a join
# climbs to its start; offboard demo --mission does that), or take over a vehicle in the air with current.
reference:
  type: circle
  center_m: [-3.0, 0.0]     # north, east (m)
  height_m: 2.5             # up (m)
  radius_m: 3.0
  period_s: 20.0            # one lap at full speed: 0.94 m/s, 0.30 m/s² centripetal
  laps: 2
  ramp_s: 5.0               # the angular rate rises (and falls) with the minimum-jerk shape: starts and ends at rest
  clockwise: false          # seen from above: north -> west
  yaw: 0.0
