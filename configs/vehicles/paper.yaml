# The paper's Lagrangian plant (Section V: m = 1 kg, Sigma = diag(5, 5, 5), g = 9.81, uncertainty terms on),
# stepped in lockstep at the paper's dt so that a flight over the link compares with the offline replication.
#
# Torque path (the emulator's and legacy PX4's SET_ACTUATOR_CONTROL_TARGET, group 0):
#   controls[0..2] = tau_body_frd_nm / max_torque_nm      (body torques, FRD; the plant applies
#                                                           tau_generalized = frames.generalized_from_body_torque)
#   controls[3]    = thrust_n / max_thrust_n
name: paper-1kg
plant:
  model: paper
  dt_s: 0.01
  ground_contact: true            # false: free space as in the paper (the plant is frozen while disarmed)
  initial_position_ned_m: [0.0, 0.0, 0.0]
  max_thrust_n: 40.0              # 4 g for the 1 kg vehicle
  max_torque_nm: [50.0, 50.0, 50.0]
  paper:
    mass_kg: 1.0
    gravity_m_s2: 9.81
    sigma_kg_m2: [5.0, 5.0, 5.0]
    uncertainty_xyz_gain: 1.0
    uncertainty_eta_gain: 1.0
    coriolis: listing
vehicle:
  estimator_init_s: 0.0
  params:
    COM_DISARM_PRFLT: -1.0        # the min-jerk climb leaves the ground only after a few seconds
    COM_OF_LOSS_T: 1.0
    COM_OBL_RC_ACT: 5             # Hold
clock:
  mode: lockstep
  lockstep_timeout_s: 0.05
