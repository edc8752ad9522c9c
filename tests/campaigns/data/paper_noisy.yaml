# configs/vehicles/paper.yaml (the paper's Lagrangian plant, stepped at its 0.01 s) with white noise on the estimate.
plant:
  model: paper
  dt_s: 0.01
  ground_contact: true
  initial_position_ned_m: [0.0, 0.0, 0.0]
  max_thrust_n: 40.0
  max_torque_nm: [50.0, 50.0, 50.0]
  paper:
    mass_kg: 1.0
    gravity_m_s2: 9.81
    sigma_kg_m2: [5.0, 5.0, 5.0]
    uncertainty_xyz_gain: 1.0
    uncertainty_eta_gain: 1.0
    coriolis: listing
sensors:
  seed: 3
  position_m: 0.005
  velocity_m_s: 0.01
  attitude_rad: 0.0005
  gyro_rad_s: 0.005
vehicle:
  estimator_init_s: 0.0
  params:
    COM_DISARM_PRFLT: -1.0
    COM_OF_LOSS_T: 1.0
    COM_OBL_RC_ACT: 5
clock:
  mode: lockstep
  lockstep_timeout_s: 0.05
