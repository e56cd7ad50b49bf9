"""The error floor that the servos' position resolution alone sets on a tool path.

Pure numpy. Lengths and distances of tool paths are ``weld_geometry.polyline`` (``arc_length``,
``distance_to_polyline``); the tick mapping is ``ArmModel.to_ticks`` / ``from_ticks``.
"""

from __future__ import annotations

import numpy as np

from weld_geometry.arm_model import ArmModel
from weld_geometry.forward_kinematics import forward_position
from weld_geometry.polyline import distance_to_polyline


def quantization_floor_rms(arm: ArmModel, q_path: np.ndarray, seam: np.ndarray,
                           samples: int = 2000) -> float:
    """RMS distance [m] from the seam of a tool that can only stand on whole servo ticks.

    The joint path q_path (N, 3) [rad] is densified by linear interpolation to `samples`
    configurations, each rounded to the nearest tick on every joint; the RMS of FK of those,
    measured to the seam polyline (M, 3) [m], is the error the servos' resolution alone causes.
    """
    q_path = np.asarray(q_path, dtype=float).reshape(-1, 3)
    s = np.linspace(0.0, len(q_path) - 1.0, samples)
    dense = np.stack([np.interp(s, np.arange(len(q_path)), q_path[:, k]) for k in range(3)], -1)
    tool = forward_position(arm, arm.from_ticks(arm.to_ticks(dense)))
    return float(np.sqrt(np.mean(distance_to_polyline(tool, seam) ** 2)))
