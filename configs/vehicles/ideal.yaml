# The ideal vehicle: the controller is told the true mass and inertia, no wind, no sensor noise, no estimator
# delay, the motors' thrust curve exactly compensated; the estimator publishes the true state every vehicle step.
# For flights whose figures must not depend on the vehicle's imperfections. Every key is optional;
# docs/emulator.md lists them all with units.
name: quad-1.5kg-ideal
plant:
  model: rigid_body
  dt_s: 0.004                     # 250 Hz inner loops (PX4 SITL's rate loop)
  physics_dt_s: 0.001             # 1 kHz rigid-body physics
  ground_contact: true
  initial_position_ned_m: [0.0, 0.0, 0.0]
  initial_yaw_rad: 0.0
  max_thrust_n: 30.0              # four motors at full command
  max_torque_nm: [1.0, 1.0, 0.3]  # SET_ACTUATOR_CONTROL_TARGET controls[0..2] = body torque (FRD) / max_torque_nm
  mixer: quad_x
  rigid_body:
    mass_kg: 1.5
    inertia_kg_m2: [0.029, 0.029, 0.055]
    drag_linear_n_s_m: [0.10, 0.10, 0.20]
    drag_quadratic_n_s2_m2: [0.05, 0.05, 0.10]
    drag_angular_nm_s: [0.003, 0.003, 0.003]
    motor_time_constant_s: 0.02
    arm_m: 0.25
    moment_ratio_m: 0.05
    thrust_curve_factor: 0.0
  wind:
    constant_ned_m_s: [0.0, 0.0, 0.0]
    gust_std_m_s: 0.0
estimator:
  rate_hz: 250.0                  # every vehicle step
  delay_s: 0.0
vehicle:
  system_id: 1
  component_id: 1
  home: {latitude_deg: 47.397742, longitude_deg: 8.545594, altitude_m: 488.0}
  estimator_init_s: 1.0
  link_mode: onboard              # PX4 SITL's offboard link: PX4's onboard-mode default stream rates
  start: ground                   # airborne: armed and hovering start_altitude_m up (offboard sim --airborne)
  params:
    COM_OF_LOSS_T: 1.0
    COM_OBL_RC_ACT: 0             # PX4 default: Position (without manual control: Hold)
    THR_MDL_FAC: 0.0
clock:
  mode: realtime
  speed: 1.0
