# Controller gains for real airframes flown through their own attitude loop (PX4, ArduPilot, the emulator's
# rigid body with PX4's default MC_ROLL_P = MC_PITCH_P = 6.5/s): the default of `offboard run` (see
# configs/service.yaml and docs/service.md, "Gains"). Everything but the position-loop gains is the paper's
# Section V (configs/paper.yaml, which stays exactly as the paper for the paper plant and the replication).
#
# Why: the law gives m r1_dot = -(K_r1 - m Lambda1) r1 - K_i1 int(r1) with r1 = e1_dot + Lambda1 e1, so the
# position loop's poles are -Lambda1 and the roots of m s^2 + (K_r1 - m Lambda1) s + K_i1. With the paper's
# K_r1 = 15, Lambda1 = 1, K_i1 = 5 (m = 1 kg): -1, -0.37 and -13.6 rad/s, faster than PX4's default attitude
# loop (~6.5 rad/s), and the cascade diverges. Here s^2 + 2 s + 0.5: -1.71 and -0.29 rad/s, and -1: all below a
# third of the attitude bandwidth (6.5 / 3 = 2.2 rad/s). Theorem 1: K_r1 - m Lambda1 = 2 > 0.
# The attitude-loop gains (Lambda2, K_r2, K_i2) only shape tau, which attitude setpoints do not carry.
# Matrices accept a scalar (times identity), a list of diagonal entries, or a full matrix.

plant:
  model: paper                # the Lagrangian model, eqs. (1)-(5)
  mass_kg: 1.0                # m
  gravity_m_s2: 9.81          # g
  sigma_kg_m2: [5.0, 5.0, 5.0]  # Sigma = diag(5, 5, 5)
  uncertainty_xyz_gain: 1.0   # A_xyz = (xdot^2 phidot, ydot^2 thetadot, zdot^2 psidot), scaled
  uncertainty_eta_gain: 1.0   # A_eta = (xdot phidot^2, ydot thetadot^2, zdot psidot^2), scaled
  coriolis: listing           # listing: eq. (4) as the listing computes it | christoffel: textbook C of J(eta)

controller:                   # alone enough for the law in your own simulation (offboard.config.load_controller_config)
  # Axis orders. Position loop (Lambda1, K_r1, K_i1): the paper frame's (north, east, up). Attitude loop (Lambda2,
  # K_r2, K_i2): the angle order (psi, theta, phi) = yaw, pitch, roll, i.e. body z, y, x at hover. sigma_kg_m2:
  # body order (Ixx, Iyy, Izz) on the FRD axes; the law's inertia on the angles is J = T^T Sigma T, diag(Izz, Iyy,
  # Ixx) at hover. Matrices: a scalar (times I), a diagonal list in that order, or a full matrix.
  mode: paper                 # paper: the equations as printed | faithful: the listing as it ran
  mass_kg: 1.0                # m as the controller knows it, kg
  gravity_m_s2: 9.81          # g, m/s^2
  sigma_kg_m2: [5.0, 5.0, 5.0]  # nominal body inertia (Ixx, Iyy, Izz), kg m^2: Theorem 1 (K_r2 - J Lambda2 > 0)
  hidden_units: 10            # L, neurons of each network
  Lambda1: 1.0                # 1/s, (north, east, up): position error weight in r1 = e1_dot + Lambda1 e1
  Lambda2: 1.0                # 1/s, (psi, theta, phi): r2 = e2_dot + Lambda2 e2
  K_r1: 3.0                   # N/(m/s), (north, east, up); paper: 15 (a 13.6 rad/s pole); here K_r1 - m Lambda1 = 2:
                              # roots -1.71, -0.29 rad/s
  K_r2: 15.0                  # N m/(rad/s), (psi, theta, phi)
  K_i1: 0.5                   # N/m, (north, east, up); paper: 5; integral on r1 (removes the drag and hover-thrust
                              # errors); 0 = off
  K_i2: 5.0                   # N m/rad, (psi, theta, phi); 0 = off: no integral of r2
  F1: 0.02                    # learning rate of network 1, L x L; 0 = off: W1 stays 0 (no estimate of A_xyz)
  F2: 0.02                    # learning rate of network 2, L x L; 0 = off: W2 stays 0 (no estimate of nu_NN2)
  kappa: 0.01                 # e-modification of laws (35)/(36), dimensionless
  input_weights:              # fixed hidden-layer weights V, uniform in [-1, 1]
    v1_csv: weights/v1.csv    # 12*L values, column-major (the listing's reshape); relative to this file
    v2_csv: weights/v2.csv    # 9*L values; these two are the Octave reference's (shared/reference)
    seed: null                # instead of the files: V = 2*rand - 1 from numpy's generator with this seed
  rate_source: analytic       # paper mode's e2dot: analytic | command_filter | backward_difference (the listing's)
  command_filter:
    bandwidth_rad_s: 200.0    # rad/s, only with rate_source: command_filter (below ~150 rad/s it destabilizes this law)
    damping: 1.0
  min_vertical_force_n: 1.0e-6  # N: below this upward force the inverse kinematics is degenerate (an error)
  weight_norm_max: 2.0        # bound on ||W||_F (projection; N, N m); null = unbounded, as in the paper. Never
                              # reached in Section V (||W1|| < 3e-6, ||W2|| < 1e-5): on, so that noise and delay cannot
                              # grow the weights without bound
  # output_gains:             # optional: position gains (Lambda1, K_r1, K_i1) for one output, chosen by the output
  #   torque: {K_r1: 15.0, K_i1: 5.0}   # flown (offboard run --output, load_controller_config(output=...))
  attitude_envelope:
    max_tilt_rad: 1.2         # rad: Theorem 1's K_r2 - J Lambda2 > 0 is checked for |theta|, |phi| <= this

# The reference (also readable as reference:, the same schema: minimum_jerk, hover, waypoints, circle, lemniscate,
# csv, with a yaw profile; see offboard/missions.py and docs/missions.md). --mission FILE replaces it.
trajectory:
  type: minimum_jerk          # Section V's quintic, held after tf
  start_m: [0.0, 0.0, 0.0]
  end_m: [20.0, 5.0, 10.0]
  t0_s: 0.0
  tf_s: 60.0
  yaw_rad: 0.0                # psi_d

simulation:
  duration_s: 60.0
  dt_s: 0.01
  initial_position_m: [0.0, 0.0, 0.0]   # zeta_0
  initial_velocity_m_s: [0.0, 0.0, 0.0]
  initial_eta_rad: [0.0, 0.0, 0.0]      # eta_0
  initial_eta_rate_rad_s: [0.0, 0.0, 0.0]
