# Written by offboard.baselines.tuning; read by offboard.baselines.load_gains.
tuning:
  procedure: 'offboard.baselines.tuning: the same search, budget, mission, vehicles and constraints for every controller'
  search: start at the controller's default gains; seeded log-uniform random samples for half the budget; then coordinate
    search from the best (x/÷ 2, halved after a sweep without gain)
  budget_evaluations: 60
  seed: 1
  objective: mean RMS position error (m) over the scenarios, true position vs reference, offline flights at 100
    Hz with attitude output
  mission: waypoints [[0.0, 0.0, 5.0], [3.0, 0.0, 5.0], [3.0, 3.0, 6.5], [0.0, 3.0, 6.5], [0.0, 0.0, 5.0]] m (north,
    east, up), 3 s per leg through the corners, then 2 s hold
  scenarios:
  - name: default vehicle
    factors: {}
    seed: 0
  - name: +20 % mass, 2x noise, 60 ms state delay
    factors:
      mass_error: 0.2
      noise_scale: 2.0
      estimator_delay_s: 0.06
    seed: 1
  constraints: every flight ok (no crash, divergence, error over 5 m); setpoint saturated (tilt over the service's
    max_tilt_deg or thrust limits) at most 2% of each flight; every linearized position-loop pole stable and at
    most 6.5 rad/s (PX4's default attitude gain)
  tuned: 'position loop only (attitude output: the vehicle''s attitude loop flies the attitude)'
  px4-position: PX4's MPC_* position-loop gains within PX4's allowed ranges (a range from 0 searched from 0.05);
    bandwidth of PX4's cascade linearized about hover (s^3 + K_v s^2 + (K_v K_p + K_i) s + K_i K_p per axis); its
    saturation is the vehicle's, not reported, so not counted
  command: python -m offboard.baselines.tuning --budget 60 --seed 1 --workers 2 --out /tmp/fq/gains.yaml
controllers:
  nab:
    gains:
      Lambda1: 2.4820973623262517
      K_r1: 5.847496644578836
      K_i1: 4.229353519672862
    score: 0.02308523036798798
    fastest_pole_rad_s: 2.482
    per_scenario_rms_m:
      default vehicle: 0.01939577624228049
      +20 % mass, 2x noise, 60 ms state delay: 0.026774684493695466
    start_gains:
      Lambda1: 1.0
      K_r1: 3.0
      K_i1: 0.5
    start_score: 0.22425625189194615
    evaluations: 60
    feasible_evaluations: 51
    wall_s: 217.0
  nab-frozen:
    gains:
      Lambda1: 2.4820973623262517
      K_r1: 5.847496644578836
      K_i1: 4.229353519672862
    score: 0.02323659372775416
    fastest_pole_rad_s: 2.482
    per_scenario_rms_m:
      default vehicle: 0.019546332480286328
      +20 % mass, 2x noise, 60 ms state delay: 0.02692685497522199
    start_gains:
      Lambda1: 1.0
      K_r1: 3.0
      K_i1: 0.5
    start_score: 0.25120213549715914
    evaluations: 60
    feasible_evaluations: 51
    wall_s: 216.5
  se3:
    gains:
      k_x_1_s2:
      - 13.262998156581887
      - 13.262998156581887
      - 30.0
      k_v_1_s:
      - 4.454328094546958
      - 4.454328094546958
      - 8.4971212082677
      k_r_1_s2:
      - 40.0
      - 40.0
      - 10.0
      k_omega_1_s:
      - 10.0
      - 10.0
      - 5.0
      k_i_1_s3:
      - 0.0
      - 0.0
      - 0.0
      integral_limit_m_s2: 2.0
    score: 0.06161357642600313
    fastest_pole_rad_s: 5.477
    per_scenario_rms_m:
      default vehicle: 0.04579557489400085
      +20 % mass, 2x noise, 60 ms state delay: 0.07743157795800541
    start_gains:
      k_x_1_s2:
      - 4.0
      - 4.0
      - 6.0
      k_v_1_s:
      - 3.0
      - 3.0
      - 4.0
      k_r_1_s2:
      - 40.0
      - 40.0
      - 10.0
      k_omega_1_s:
      - 10.0
      - 10.0
      - 5.0
      k_i_1_s3:
      - 0.0
      - 0.0
      - 0.0
      integral_limit_m_s2: 2.0
    start_score: 0.28536072758243647
    evaluations: 60
    feasible_evaluations: 41
    wall_s: 157.9
  se3-integral:
    gains:
      k_x_1_s2:
      - 10.68253241260303
      - 10.68253241260303
      - 29.27028259690861
      k_v_1_s:
      - 4.615372833080515
      - 4.615372833080515
      - 8.037832361672724
      k_r_1_s2:
      - 40.0
      - 40.0
      - 10.0
      k_omega_1_s:
      - 10.0
      - 10.0
      - 5.0
      k_i_1_s3:
      - 3.738908988134423
      - 3.738908988134423
      - 10.0
      integral_limit_m_s2: 2.0
    score: 0.02809971180626629
    fastest_pole_rad_s: 5.135
    per_scenario_rms_m:
      default vehicle: 0.023643540182871712
      +20 % mass, 2x noise, 60 ms state delay: 0.03255588342966087
    start_gains:
      k_x_1_s2:
      - 4.0
      - 4.0
      - 6.0
      k_v_1_s:
      - 3.0
      - 3.0
      - 4.0
      k_r_1_s2:
      - 40.0
      - 40.0
      - 10.0
      k_omega_1_s:
      - 10.0
      - 10.0
      - 5.0
      k_i_1_s3:
      - 1.0
      - 1.0
      - 1.5
      integral_limit_m_s2: 2.0
    start_score: 0.11047368189790704
    evaluations: 60
    feasible_evaluations: 44
    wall_s: 167.4
  px4-position:
    gains:
      MPC_XY_P: 2.0
      MPC_Z_P: 2.0
      MPC_XY_VEL_P_ACC: 4.999999999999999
      MPC_XY_VEL_I_ACC: 1.4243876461991112
      MPC_Z_VEL_P_ACC: 2.7644602232814535
      MPC_Z_VEL_I_ACC: 3.0
    score: 0.025536895488575878
    fastest_pole_rad_s: 3.177
    per_scenario_rms_m:
      default vehicle: 0.02472510345772186
      +20 % mass, 2x noise, 60 ms state delay: 0.026348687519429894
    start_gains:
      MPC_XY_P: 0.95
      MPC_Z_P: 1.0
      MPC_XY_VEL_P_ACC: 1.8
      MPC_XY_VEL_I_ACC: 0.4
      MPC_Z_VEL_P_ACC: 4.0
      MPC_Z_VEL_I_ACC: 2.0
    start_score: 0.09712642780585343
    evaluations: 60
    feasible_evaluations: 60
    wall_s: 192.2
