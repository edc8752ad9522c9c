# A 30 g micro quadrotor (Crazyflie-like) as `offboard tune` reads it; its emulator: configs/sim/micro_30g.yaml.
# `offboard tune configs/vehicles/micro_30g_tune.yaml --out micro_30g.yaml` (attitude output: the vehicle's own
# attitude loop, PX4's MC_ROLL_P = 6.5/s, with rate gains scaled to its inertia in the emulator config).
# (Not a service vehicle file: configs/vehicles/micro_30g.yaml is, for `offboard run`.)
name: micro-30g
mass_kg: 0.03
gravity_m_s2: 9.81
inertia_kg_m2: [1.43e-5, 1.43e-5, 2.89e-5]   # body (Ixx, Iyy, Izz), FRD, kg m^2
attitude_bandwidth_rad_s: 6.5    # the vehicle's attitude loop, first order (MC_ROLL_P = MC_PITCH_P), rad/s
motor_time_constant_s: 0.015     # s, torque output
control_rate_hz: 100.0
