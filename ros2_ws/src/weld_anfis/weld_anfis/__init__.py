"""ANFIS inverse kinematics: training from the forward kinematics, model files, and the anfis_ik node."""
