"""Dynamixel servo bus (Protocol 2.0) and MIG torch with safety interlocks; a software servo
bus and a simulated welder."""
