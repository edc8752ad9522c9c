"""Plants, pure: the paper's Lagrangian model and a 6-DoF rigid body; one fixed-step RK4."""
