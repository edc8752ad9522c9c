# A 30 g micro quadrotor (Crazyflie-like: 0.03 kg, I = diag(1.43e-5, 1.43e-5, 2.89e-5) kg m^2, 46 mm arms, thrust
# to weight 2), ideal otherwise: told its true mass and inertia, no wind, no noise, no estimator delay, the motors'
# curve compensated. PX4's rate gains scaled by MC_*RATE_K to its torque per inertia (the default vehicle's
# arm*thrust/I is 259 1/s^2 per unit command, this one's 1930: K = 0.134; yaw 27 vs 125: K = 0.22), so its
# attitude loop responds as PX4's default.
# Every tool reads this file: offboard tune, check --vehicle, sim, demo --vehicle, run --vehicle, campaign.
name: micro-30g
plant:
  model: rigid_body
  dt_s: 0.004
  physics_dt_s: 0.001
  ground_contact: true
  initial_position_ned_m: [0.0, 0.0, 0.0]
  initial_yaw_rad: 0.0
  max_thrust_n: 0.6
  max_torque_nm: [0.01, 0.01, 0.002]
  mixer: quad_x
  rigid_body:
    mass_kg: 0.03
    inertia_kg_m2: [1.43e-5, 1.43e-5, 2.89e-5]
    drag_linear_n_s_m: [0.002, 0.002, 0.004]
    drag_quadratic_n_s2_m2: [0.001, 0.001, 0.002]
    drag_angular_nm_s: [1.5e-6, 1.5e-6, 1.5e-6]
    motor_time_constant_s: 0.015
    arm_m: 0.046
    moment_ratio_m: 0.006
    thrust_curve_factor: 0.0
  wind:
    constant_ned_m_s: [0.0, 0.0, 0.0]
    gust_std_m_s: 0.0
estimator:
  rate_hz: 250.0
  delay_s: 0.0
vehicle:
  system_id: 1
  component_id: 1
  home: {latitude_deg: 47.397742, longitude_deg: 8.545594, altitude_m: 488.0}
  estimator_init_s: 1.0
  link_mode: onboard
  start: ground
  params:
    COM_OF_LOSS_T: 1.0
    COM_OBL_RC_ACT: 0
    THR_MDL_FAC: 0.0
    MC_ROLLRATE_K: 0.134
    MC_PITCHRATE_K: 0.134
    MC_YAWRATE_K: 0.22
clock:
  mode: realtime
  speed: 1.0
