"""The arm: its description file, DH forward and inverse kinematics, Jacobian, and the
constant-speed weld trajectory planner."""
