# A campaign whose factor cannot act: noise_scale on the X500-like vehicle, whose file has no sensor noise.
campaign:
  vehicle: ../../../configs/vehicles/x500_2kg.yaml
  controller_config: ../../../configs/airframe.yaml
  controllers: [nab]
  missions: [short_move.yaml]
  seeds: 1
  hold_s: 1.0
  factors:
    noise_scale: [1.0, 2.0]
