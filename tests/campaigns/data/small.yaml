# A small campaign for the tests: two controllers, two mass errors, two seeds (8 flights of 4 s).
campaign:
  vehicle: ../../../configs/vehicles/default.yaml
  controller_config: ../../../configs/airframe.yaml
  controllers: [nab, se3-integral]
  missions: [short_move.yaml]
  seeds: 2
  hold_s: 1.0
  factors:
    mass_error: [0.0, 0.3]
