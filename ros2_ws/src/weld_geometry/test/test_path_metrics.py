"""path_metrics: the quantization floor of a tool path."""

import numpy as np

from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import forward_position
from weld_geometry.path_metrics import quantization_floor_rms


def test_quantization_floor_is_a_fraction_of_a_tick_at_full_reach():
    arm = load_arm()
    q = np.linspace([-0.3, 0.2, -1.9], [0.3, 0.5, -1.5], 101)
    seam = forward_position(arm, q)
    floor = quantization_floor_rms(arm, q, seam)
    assert 1e-6 < floor < arm.rad_per_tick * (arm.a2 + arm.a3)


def test_quantization_floor_is_zero_on_whole_ticks():
    arm = load_arm()
    q = arm.from_ticks(np.array([[2048.0, 1300.0, 2400.0]] * 2))
    assert quantization_floor_rms(arm, q, forward_position(arm, q[:1])) < 1e-12
