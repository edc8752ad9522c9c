# offboard run settings for the CLI tests: a short mission against the lockstep emulator.
controller_config: scenario.yaml
loop:
  max_rate_hz: 250          # the emulator's physics rate: one step per sample in lockstep
mission:
  prestream_s: 0.3
  hold_s: 0.5
  end_action: hold
  command_timeout_s: 1.0
  discovery_timeout_s: 8.0
safety:
  max_state_age_s: 1.0      # lockstep on a busy machine: judge staleness loosely (as offboard demo does)
  failsafe_after_s: 1.0
log:
  status_period_s: 0
