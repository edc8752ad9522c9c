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
  - name: -20 % mass, 60 ms state delay
    factors:
      mass_error: -0.2
      estimator_delay_s: 0.06
    seed: 1
  - name: +20 % mass, 60 ms state delay
    factors:
      mass_error: 0.2
      estimator_delay_s: 0.06
    seed: 2
  constraints: every flight ok (no crash, divergence, error over 5 m); setpoint saturated (tilt over the service's
    max_tilt_deg or thrust limits) at most 2% of each flight; every linearized position-loop pole stable and at
    most 6.5 rad/s (PX4's default attitude gain)
  tuned: 'position loop only (attitude output: the vehicle''s attitude loop flies the attitude)'
  px4-position: PX4's MPC_* position-loop gains within PX4's allowed ranges (a range from 0 searched from 0.05);
    bandwidth of PX4's cascade linearized about hover (s^3 + K_v s^2 + (K_v K_p + K_i) s + K_i K_p per axis); its
    saturation is the vehicle's, not reported, so not counted
  command: python -m offboard.baselines.tuning --budget 60 --seed 1 --workers 2 --out /tmp/w/gains_new.yaml
controllers:
  nab:
    gains:
      Lambda1: 0.7403573879493638
      K_r1: 5.186155836662617
      K_i1: 7.192503970349569
    score: 0.03173841981600376
    fastest_pole_rad_s: 2.682
    per_scenario_rms_m:
      default vehicle: 0.023917824158136886
      -20 % mass, 60 ms state delay: 0.033030850655072705
      +20 % mass, 60 ms state delay: 0.03826658463480169
    start_gains:
      Lambda1: 1.0
      K_r1: 3.0
      K_i1: 0.5
    start_score: 0.2399350449851224
    moved_from_start: true
    evaluations: 60
    feasible_evaluations: 43
    wall_s: 257.8
  nab-frozen:
    gains:
      Lambda1: 0.7403573879493638
      K_r1: 5.186155836662617
      K_i1: 7.192503970349569
    score: 0.03176442982172495
    fastest_pole_rad_s: 2.682
    per_scenario_rms_m:
      default vehicle: 0.02406952833267318
      -20 % mass, 60 ms state delay: 0.032622536271950706
      +20 % mass, 60 ms state delay: 0.03860122486055096
    start_gains:
      Lambda1: 1.0
      K_r1: 3.0
      K_i1: 0.5
    start_score: 0.26742276490318856
    moved_from_start: true
    evaluations: 60
    feasible_evaluations: 42
    wall_s: 265.1
  se3:
    gains:
      k_x_1_s2:
      - 9.37835593538373
      - 9.37835593538373
      - 30.0
      k_v_1_s:
      - 4.454328094546958
      - 4.454328094546958
      - 6.008372026930121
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
    score: 0.06701457477126804
    fastest_pole_rad_s: 5.477
    per_scenario_rms_m:
      default vehicle: 0.047971186406921495
      -20 % mass, 60 ms state delay: 0.06762130081720436
      +20 % mass, 60 ms state delay: 0.08545123708967826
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
    start_score: 0.2926999815987244
    moved_from_start: true
    evaluations: 60
    feasible_evaluations: 38
    wall_s: 242.5
  se3-integral:
    gains:
      k_x_1_s2:
      - 5.868998328676943
      - 5.868998328676943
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
    score: 0.03761803932758621
    fastest_pole_rad_s: 5.299
    per_scenario_rms_m:
      default vehicle: 0.03673067170978898
      -20 % mass, 60 ms state delay: 0.02867366728571495
      +20 % mass, 60 ms state delay: 0.047449778987254686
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
    start_score: 0.11844043466030019
    moved_from_start: true
    evaluations: 60
    feasible_evaluations: 45
    wall_s: 233.7
  px4-position:
    gains:
      MPC_XY_P: 2.0
      MPC_Z_P: 2.0
      MPC_XY_VEL_P_ACC: 4.999999999999999
      MPC_XY_VEL_I_ACC: 1.0071941636657364
      MPC_Z_VEL_P_ACC: 2.7644602232814535
      MPC_Z_VEL_I_ACC: 3.0
    score: 0.03097273748262107
    fastest_pole_rad_s: 3.169
    per_scenario_rms_m:
      default vehicle: 0.02497514447564919
      -20 % mass, 60 ms state delay: 0.03367919899723987
      +20 % mass, 60 ms state delay: 0.034263868974974146
    start_gains:
      MPC_XY_P: 0.95
      MPC_Z_P: 1.0
      MPC_XY_VEL_P_ACC: 1.8
      MPC_XY_VEL_I_ACC: 0.4
      MPC_Z_VEL_P_ACC: 4.0
      MPC_Z_VEL_I_ACC: 2.0
    start_score: 0.11375715943670416
    moved_from_start: true
    evaluations: 60
    feasible_evaluations: 60
    wall_s: 328.8
