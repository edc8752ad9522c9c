# The paper's vehicle (Section V) as `offboard tune` reads it: m = 1 kg, Sigma = diag(5, 5, 5) kg m^2, flown on the
# paper's plant (configs/sim/paper.yaml, its rate loop tuned for that inertia) with attitude output, or with torque
# output (`--output torque`), as the paper flies it.
# `offboard tune configs/vehicles/paper_1kg_tune.yaml --out paper_1kg.yaml`
# (Not a service vehicle file: those are configs/vehicles/paper_quad.yaml and the like, for `offboard run`.)
name: paper-1kg
mass_kg: 1.0
gravity_m_s2: 9.81
inertia_kg_m2: [5.0, 5.0, 5.0]   # body (Ixx, Iyy, Izz), FRD, kg m^2
motor_time_constant_s: 0.01      # torque output: the paper's plant has no motors, but it steps every 10 ms
                                 # (configs/sim/paper.yaml's dt_s): a lag of about that
attitude_bandwidth_rad_s: 6.5    # attitude output: PX4's MC_ROLL_P (if flown through an attitude loop)
control_rate_hz: 100.0           # the law's update rate (Hz)
