# offboard run for the saturation flight: tests/service/data/jump.yaml, a long hold to fly the 30 m.
controller_config: jump.yaml
loop:
  max_rate_hz: 250          # the emulator's physics rate: one step per sample in lockstep
mission:
  prestream_s: 0.3
  hold_s: 12.0
  end_action: hold
  command_timeout_s: 1.0
  discovery_timeout_s: 8.0
safety:
  max_state_age_s: 1.0      # lockstep on a busy machine: judge staleness loosely
  failsafe_after_s: 1.0
  max_tilt_deg: 35.0
log:
  status_period_s: 0
