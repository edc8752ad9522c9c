# A figure-eight (lemniscate of Gerono) 6 m long and 3 m wide at 2.5 m, 20 s a lap, heading north throughout.
# It starts and ends at its centre, above the origin. Fly it from the ground with trajectory_start: config (a join
# climbs to its start; offboard demo --mission does that), or take over a vehicle in the air with current.
reference:
  type: lemniscate
  center_m: [0.0, 0.0]      # north, east (m)
  height_m: 2.5             # up (m)
  radius_m: 3.0             # half-length along north (m); the loops are 1.5 m either side of the centre line
  period_s: 20.0            # peak 1.3 m/s and 0.63 m/s²
  laps: 1
  ramp_s: 5.0
  yaw: 0.0                  # psi_d (rad). To face the direction of travel: yaw: {type: travel, min_speed_m_s: 0.3}
                            # (the heading turns 4.7 rad, at up to 0.6 rad/s: the emulator's vehicle follows it;
                            # offline, the paper's plant cannot: its eq. (5) ignores psi, see docs/missions.md)
