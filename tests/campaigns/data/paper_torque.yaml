# The paper's plant with sensor noise, flown with torque output (the offline flight's compiled loop): 2 controllers
# x 2 seeds of the short move.
campaign:
  vehicle: paper_noisy.yaml
  controller_config: ../../../configs/paper.yaml
  controllers: [nab, se3]
  missions: [short_move.yaml]
  seeds: 2
  hold_s: 1.0
  output: torque
  factors:
    noise_scale: [1.0]
