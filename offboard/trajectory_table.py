"""The columns of ``trajectory.csv``, the table that the offline replication and a flight both write and
``offboard plot`` reads (paper frame: north, east, up; angles ψ, θ, φ; SI units).

``t`` s; ``x, y, z`` m; ``vx, vy, vz`` m/s; ``psi, theta, phi`` rad; ``xd, yd, zd`` the desired position (m);
``u`` the law's thrust (N); ``tau1..3`` the law's generalized torques (N·m, in ψ, θ, φ order).
"""

TRAJECTORY_COLUMNS: tuple[str, ...] = ("t", "x", "y", "z", "vx", "vy", "vz", "psi", "theta", "phi", "xd", "yd", "zd",
                                       "u", "tau1", "tau2", "tau3")
