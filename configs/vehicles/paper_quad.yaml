# The paper's vehicle (Section V: m = 1 kg), as the service needs to know it to normalize its outputs.
# Keep max_thrust_n and max_torque_nm equal to the emulator's limits in configs/sim/ for torque mode.
name: paper-quad
mass_kg: 1.0
thrust_model: hover        # hover: thrust = hover_thrust * F / (m g); max: thrust = F / max_thrust_n
hover_thrust: 0.5          # normalized thrust that holds mass_kg in hover (PX4's MPC_THR_HOVER)
max_thrust_n: 19.62        # collective thrust at normalized thrust 1 (N)
max_torque_nm: [5.0, 5.0, 5.0]   # body FRD torque at normalized +-1 (N m)
