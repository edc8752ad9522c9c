# The 30 g micro quadrotor as the service needs to know it (configs/sim/micro_30g.yaml's vehicle).
name: micro-30g
mass_kg: 0.03
thrust_model: hover
hover_thrust: 0.5          # MPC_THR_HOVER (read from the vehicle when it publishes it)
max_thrust_n: 0.6          # four motors at full command (N)
max_torque_nm: [0.01, 0.01, 0.002]   # body FRD torque at normalized +-1 (N m): the emulator's
