# A harder day: steady wind with seeded gusts, sensor noise, and a controller told the wrong mass and inertia.
name: quad-1.5kg-gusty
plant:
  model: rigid_body
  told:
    mass_kg: 1.35                 # 10 % light
    inertia_kg_m2: [0.025, 0.025, 0.05]
  wind:
    constant_ned_m_s: [3.0, -1.0, 0.0]
    gust_std_m_s: 1.5
    gust_time_constant_s: 2.0
    seed: 42
sensors:
  seed: 7
  position_m: 0.02
  velocity_m_s: 0.02
  attitude_rad: 0.002
  gyro_rad_s: 0.005
  accel_m_s2: 0.05
faults:
  seed: 1
  uplink: {drop_probability: 0.02, delay_s: 0.005, jitter_s: 0.005}
  downlink: {drop_probability: 0.02, jitter_s: 0.005}
