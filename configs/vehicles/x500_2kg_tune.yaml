# A 2 kg X500-like quadrotor as `offboard tune` reads it; its emulator: configs/sim/x500_2kg.yaml.
# `offboard tune configs/vehicles/x500_2kg_tune.yaml --out x500_2kg.yaml`
# (Not a service vehicle file: configs/vehicles/x500_2kg.yaml is, for `offboard run`.)
name: x500-2kg
mass_kg: 2.0
gravity_m_s2: 9.81
inertia_kg_m2: [0.0217, 0.0217, 0.040]   # body (Ixx, Iyy, Izz), FRD, kg m^2
attitude_bandwidth_rad_s: 6.5    # PX4's MC_ROLL_P = MC_PITCH_P, rad/s
motor_time_constant_s: 0.02      # s, torque output
control_rate_hz: 100.0
