# A 1.5 kg quadrotor of its own (none of the shipped vehicles), described in one file: a light wind with gusts,
# sensor noise, an estimator 10 ms late, the motors' thrust curve, PX4's rate gains scaled by MC_*RATE_K to its
# torque per inertia (arm·thrust/I 282 and 261 1/s² against the default vehicle's 259; yaw 36 against 27).
name: my-quad-1.5kg
plant:
  max_thrust_n: 32.0
  max_torque_nm: [0.9, 0.9, 0.25]
  rigid_body:
    mass_kg: 1.5
    inertia_kg_m2: [0.025, 0.027, 0.045]
    motor_time_constant_s: 0.025
    arm_m: 0.22
    thrust_curve_factor: 0.3
  wind:
    constant_ned_m_s: [1.0, 0.5, 0.0]
    gust_std_m_s: 0.5
    seed: 3
sensors:
  seed: 5
  position_m: 0.01
  velocity_m_s: 0.02
  attitude_rad: 0.002
  gyro_rad_s: 0.005
  accel_m_s2: 0.05
estimator:
  rate_hz: 100.0
  delay_s: 0.01
vehicle:
  params:
    THR_MDL_FAC: 0.3
    MC_ROLLRATE_K: 0.92
    MC_PITCHRATE_K: 1.0
    MC_YAWRATE_K: 0.77
