# A 2 kg X500-like quadrotor (I = diag(0.0217, 0.0217, 0.040) kg m^2, 0.25 m arms, 40 N of thrust), ideal
# otherwise: told its true mass and inertia, no wind, no noise, no estimator delay, the motors' curve compensated.
# PX4's rate gains scaled by MC_*RATE_K to its torque per inertia (461 1/s^2 per unit command against the default
# vehicle's 259: K = 0.56; yaw 50 vs 27: K = 0.54).
# Every tool reads this file: offboard tune, check --vehicle, sim, demo --vehicle, run --vehicle, campaign.
name: x500-2kg
plant:
  model: rigid_body
  dt_s: 0.004
  physics_dt_s: 0.001
  ground_contact: true
  initial_position_ned_m: [0.0, 0.0, 0.0]
  initial_yaw_rad: 0.0
  max_thrust_n: 40.0
  max_torque_nm: [1.5, 1.5, 0.4]
  mixer: quad_x
  rigid_body:
    mass_kg: 2.0
    inertia_kg_m2: [0.0217, 0.0217, 0.040]
    drag_linear_n_s_m: [0.12, 0.12, 0.24]
    drag_quadratic_n_s2_m2: [0.06, 0.06, 0.12]
    drag_angular_nm_s: [0.003, 0.003, 0.003]
    motor_time_constant_s: 0.02
    arm_m: 0.25
    moment_ratio_m: 0.05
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
    MC_ROLLRATE_K: 0.56
    MC_PITCHRATE_K: 0.56
    MC_YAWRATE_K: 0.54
clock:
  mode: realtime
  speed: 1.0
