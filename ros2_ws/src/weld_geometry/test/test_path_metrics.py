"""path_metrics: distances to a polyline, tick rounding, the quantization floor."""

import numpy as np
import pytest

from weld_kinematics.arm_model import load_arm
from weld_kinematics.kinematics import inverse_position
from weld_kinematics.path_metrics import (distance_to_polyline, from_ticks, path_length,
                                          quantization_floor_rms, to_ticks)


def test_distance_to_polyline_by_hand():
    line = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    pts = np.array([[0.5, 0.2, 0.0], [2.0, 0.5, 0.0], [-1.0, 0.0, 0.0], [1.0, 1.0, 0.3]])
    assert distance_to_polyline(pts, line) == pytest.approx([0.2, 1.0, 1.0, 0.3])
    assert path_length(line) == pytest.approx(2.0)


def test_ticks_round_trip_within_half_a_tick():
    arm = load_arm()
    q = np.random.default_rng(0).uniform(arm.lower_limits, arm.upper_limits, (100, 3))
    back = from_ticks(arm, to_ticks(arm, q))
    assert np.max(np.abs(back - q)) <= arm.rad_per_tick / 2 + 1e-12
    assert np.array_equal(to_ticks(arm, np.zeros(3)), [j.zero_offset_ticks for j in arm.joints])


def test_quantization_floor_is_a_fraction_of_a_millimetre():
    arm = load_arm()
    seam = np.column_stack([np.linspace(0.2, 0.3, 101), np.full(101, 0.03),
                            np.full(101, arm.torch_z)])
    q = inverse_position(arm, seam).q
    floor = quantization_floor_rms(arm, q, seam)
    assert 1e-5 < floor < arm.rad_per_tick * (arm.a2 + arm.a3)
