# offboard run: the service's settings (every key is described in docs/service.md).
controller_config: airframe.yaml         # the law's gains and the trajectory (relative to this file); airframe.yaml:
                                         # gains for a vehicle's own attitude loop (PX4 defaults); paper.yaml: Section V

link:
  system_id: 1            # our ids: an onboard computer of vehicle 1
  component_id: 191       # MAV_COMP_ID_ONBOARD_COMPUTER
  target_system: 1        # the vehicle we fly; every other system is ignored (and counted)
  target_component: 1     # its autopilot; 0 = whichever component heartbeats as an autopilot
  heartbeat_rate_hz: 1.0

loop:
  max_rate_hz: 100        # control steps per second at most (one per new state sample)
  stream_rate_hz: 0       # state stream requested with SET_MESSAGE_INTERVAL; 0 = max_rate_hz
  state_source: auto      # auto (ODOMETRY, else LOCAL_POSITION_NED + ATTITUDE_QUATERNION) | odometry | local_position
  output: attitude        # attitude (SET_ATTITUDE_TARGET) | torque (SET_ACTUATOR_CONTROL_TARGET)
  controller: nab         # what flies (--controller): nab | nab-frozen | se3 | se3-integral | px4-position (the
                          # reference as SET_POSITION_TARGET_LOCAL_NED to the vehicle's own position controller)
  gains: null             # the controller's gains from a file (--gains; e.g. baselines/gains.yaml); null: its defaults
  feedforward_rates: false
  thrust_at_current_tilt: true  # attitude output: the thrust that gives the demanded vertical force at the vehicle's
                          # current tilt (the attitude loop lags; PX4 puts the vertical force first); false: |F|
  quiet_streams: true     # turn off, on this link, the telemetry streams the service does not read
  read_vehicle_params: true   # normalize with MPC_THR_HOVER (attitude) / SIM_THR_MAX_N, SIM_TAU_MAX_* (torque) when published

mission:
  arm: false              # --arm sets it: arm from here (otherwise wait for the pilot to arm)
  takeover: false         # --takeover sets it: fly a vehicle that was already armed (e.g. hovering in Position)
                          # when the service started; without it (or --arm) the service waits for it to disarm
  prestream_s: 1.0        # seconds of setpoints streamed before asking for OFFBOARD
  offboard_retries: 5
  command_timeout_s: 1.5   # one try of a command waits this long for its COMMAND_ACK
  command_retries: 3      # tries of a stream or parameter command
  command_deadline_s: 15.0  # mode and arm commands: retried until acknowledged or the heartbeat shows them, this long at most
  trajectory_start: current   # current: the trajectory's displacement from where the vehicle is; config: as written
  takeoff: law            # a vehicle on the ground: law (spool-up, thrust ramp, lift-off, the law climbs to the
                          # takeoff altitude) | px4 (AUTO.TAKEOFF, then OFFBOARD in the air) | reference (after the
                          # spool-up the law flies the reference from the ground as written: the paper's climb)
  landing: law            # end_action land: law (descent at MPC_LAND_SPEED, touchdown, thrust cut, disarm) | px4
                          # (AUTO.LAND)
  takeoff_altitude_m: null  # above the ground it starts from; null: the vehicle's MIS_TAKEOFF_ALT (PX4: 2.5 m)
  settle_s: 1.0           # hover at the takeoff altitude (or where the law engaged in the air) before the trajectory
  end_action: land        # hold | land, after hold_s at the end point
  hold_s: 5.0
  end_tolerance_m: 1.0    # farther than this from the end point after the hold: the flight is reported failed
  resume_after_loss: true # after an offboard loss, re-engage from where the vehicle is when state returns
  max_resumes: 2          # ... at most this many times per flight
  discovery_timeout_s: 30.0

safety:
  max_state_age_s: 0.2    # older state (or NaN), or no usable command from the law, holds a level hover setpoint
  failsafe_after_s: 1.0   # ... and after this long commands failsafe_action (learning frozen meanwhile)
  failsafe_action: hold
  exit_action: hold       # Ctrl-C / SIGTERM leaves the vehicle in this mode (acknowledged)
  max_tilt_deg: 35.0
  min_vertical_force_frac: 0.25  # a force beyond the tilt limit keeps its upward part, at least this share of m·g
  thrust_min: 0.0
  thrust_max: 0.95
  weight_norm_max: 100.0  # a network weight norm above this freezes learning

log:
  tlog: true
  csv: true
  status_period_s: 10.0   # a status line (log) and a STATUSTEXT (to the vehicle / GCS) with the rejection counters; 0 = off
