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
  - name: +20 % mass, 2x noise, 20 ms estimator delay
    factors:
      mass_error: 0.2
      noise_scale: 2.0
      estimator_delay_s: 0.02
    seed: 1
  constraints: every flight ok (no crash, divergence, error over 5 m); setpoint saturated (tilt over the service's
    max_tilt_deg or thrust limits) at most 2% of each flight; every linearized position-loop pole stable and at
    most 6.5 rad/s (PX4's default attitude gain)
  tuned: 'position loop only (attitude output: the vehicle''s attitude loop flies the attitude)'
  px4-position: PX4's MPC_* position-loop gains within PX4's allowed ranges (a range from 0 searched from 0.05);
    bandwidth of PX4's cascade linearized about hover (s^3 + K_v s^2 + (K_v K_p + K_i) s + K_i K_p per axis); its
    saturation is the vehicle's, not reported, so not counted
  command: python -m offboard.baselines.tuning --budget 60 --seed 1 --workers 2 --out configs/baselines/gains.yaml
controllers:
  nab:
    gains:
      Lambda1: 2.975442234367502
      K_r1: 6.650805164156026
      K_i1: 8.699236959028601
    score: 0.02410846426242219
    fastest_pole_rad_s: 2.975
    per_scenario_rms_m:
      default vehicle: 0.018110473591649322
      +20 % mass, 2x noise, 20 ms estimator delay: 0.030106454933195057
    start_gains:
      Lambda1: 1.0
      K_r1: 3.0
      K_i1: 0.5
    start_score: 0.27800197971839347
    evaluations: 60
    feasible_evaluations: 50
    wall_s: 81.1
  nab-frozen:
    gains:
      Lambda1: 4.17437354858169
      K_r1: 7.539772830834275
      K_i1: 4.229353519672862
    score: 0.02602992399441813
    fastest_pole_rad_s: 4.174
    per_scenario_rms_m:
      default vehicle: 0.020237578613515862
      +20 % mass, 2x noise, 20 ms estimator delay: 0.0318222693753204
    start_gains:
      Lambda1: 1.0
      K_r1: 3.0
      K_i1: 0.5
    start_score: 0.30287080347758777
    evaluations: 60
    feasible_evaluations: 46
    wall_s: 83.5
  se3:
    gains:
      k_x_1_s2:
      - 18.75671187076746
      - 18.75671187076746
      - 30.0
      k_v_1_s:
      - 6.299371202567815
      - 6.299371202567815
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
    score: 0.05821644074001105
    fastest_pole_rad_s: 5.477
    per_scenario_rms_m:
      default vehicle: 0.042857216668506094
      +20 % mass, 2x noise, 20 ms estimator delay: 0.073575664811516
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
    start_score: 0.27651004260040585
    evaluations: 60
    feasible_evaluations: 41
    wall_s: 214.1
  se3-integral:
    gains:
      k_x_1_s2:
      - 11.737996657353884
      - 11.737996657353884
      - 30.0
      k_v_1_s:
      - 4.707331591678272
      - 4.707331591678272
      - 5.7573159072061575
      k_r_1_s2:
      - 40.0
      - 40.0
      - 10.0
      k_omega_1_s:
      - 10.0
      - 10.0
      - 5.0
      k_i_1_s3:
      - 10.0
      - 10.0
      - 10.0
      integral_limit_m_s2: 2.0
    score: 0.02696886564830943
    fastest_pole_rad_s: 5.299
    per_scenario_rms_m:
      default vehicle: 0.021610844962297072
      +20 % mass, 2x noise, 20 ms estimator delay: 0.032326886334321785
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
    start_score: 0.12126476252858134
    evaluations: 60
    feasible_evaluations: 51
    wall_s: 218.3
  px4-position:
    gains:
      MPC_XY_P: 0.5279012671577065
      MPC_Z_P: 2.0
      MPC_XY_VEL_P_ACC: 4.999999999999999
      MPC_XY_VEL_I_ACC: 12.07621431465613
      MPC_Z_VEL_P_ACC: 5.809414633239898
      MPC_Z_VEL_I_ACC: 3.0
    score: 0.039323792838011844
    fastest_pole_rad_s: 3.523
    per_scenario_rms_m:
      default vehicle: 0.030159486679036864
      +20 % mass, 2x noise, 20 ms estimator delay: 0.04848809899698682
    start_gains:
      MPC_XY_P: 0.95
      MPC_Z_P: 1.0
      MPC_XY_VEL_P_ACC: 1.8
      MPC_XY_VEL_I_ACC: 0.4
      MPC_Z_VEL_P_ACC: 4.0
      MPC_Z_VEL_I_ACC: 2.0
    start_score: 0.11920337536868177
    evaluations: 60
    feasible_evaluations: 60
    wall_s: 134.8
