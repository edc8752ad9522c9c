controllers:
  se3:
    gains: {k_x_1_s2: [4.0, 4.0, 6.0], k_v_1_s: [3.0, 3.0, 4.0]}
