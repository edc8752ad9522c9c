# A campaign through the link for the tests: the law and PX4's position controller, without and with 20 % packet
# loss each way (one seed: 4 flights of 4 s; the loss-free runs fly offline, the lossy ones over MAVLink).
campaign:
  vehicle: ../../../configs/vehicles/default.yaml
  controller_config: ../../../configs/airframe.yaml
  controllers: [nab, px4-position]
  missions: [short_move.yaml]
  seeds: 1
  hold_s: 1.0
  factors:
    link_loss: [0.0, 0.2]
