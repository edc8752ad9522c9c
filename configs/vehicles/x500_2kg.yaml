# The 2 kg X500-like quadrotor as the service needs to know it (configs/sim/x500_2kg.yaml's vehicle).
name: x500-2kg
mass_kg: 2.0
thrust_model: hover
hover_thrust: 0.5          # MPC_THR_HOVER (read from the vehicle when it publishes it)
max_thrust_n: 40.0         # four motors at full command (N)
max_torque_nm: [1.5, 1.5, 0.4]   # body FRD torque at normalized +-1 (N m): the emulator's
