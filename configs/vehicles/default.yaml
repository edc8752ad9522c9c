# The emulator's default vehicle: a 1.5 kg-class quadrotor (x500-like) flown as PX4 SITL's offboard link, on a
# day that is not ideal: the vehicle is 10 % heavier and its inertia 10 % larger than the controller is told
# (plant.told), its motors' thrust curve is not the one PX4 compensates (THR_MDL_FAC), a steady wind with
# gusts, sensor noise and an estimator 10 ms late at 100 Hz. configs/vehicles/ideal.yaml is the ideal vehicle.
# Every key is optional; docs/emulator.md lists them all with units.
name: quad-1.5kg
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
    mass_kg: 1.65                 # +10 % on what the controller is told
    inertia_kg_m2: [0.0319, 0.0319, 0.0605]
    drag_linear_n_s_m: [0.10, 0.10, 0.20]
    drag_quadratic_n_s2_m2: [0.05, 0.05, 0.10]
    drag_angular_nm_s: [0.003, 0.003, 0.003]
    motor_time_constant_s: 0.02
    arm_m: 0.25
    moment_ratio_m: 0.05
    thrust_curve_factor: 0.3      # the motors' true curve; PX4 compensates THR_MDL_FAC (below)
  told:                           # what the vehicle's controllers are told (MPC_THR_HOVER follows told mass)
    mass_kg: 1.5
    inertia_kg_m2: [0.029, 0.029, 0.055]
  wind:
    constant_ned_m_s: [1.5, -0.5, 0.0]
    gust_std_m_s: 0.8
    gust_time_constant_s: 2.0
    seed: 42
sensors:                          # white noise on the estimate (position, velocity, attitude) and the IMU
  seed: 7
  position_m: 0.01
  velocity_m_s: 0.02
  attitude_rad: 0.002
  gyro_rad_s: 0.005
  accel_m_s2: 0.05
estimator:
  rate_hz: 100.0                  # PX4's EKF2 output rate
  delay_s: 0.01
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
    THR_MDL_FAC: 0.25             # close to, not equal to, the motors' 0.3
clock:
  mode: realtime
  speed: 1.0
