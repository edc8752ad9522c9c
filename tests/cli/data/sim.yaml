# The emulator for the CLI tests: the default vehicle, its estimator ready at once.
vehicle:
  estimator_init_s: 0.0
