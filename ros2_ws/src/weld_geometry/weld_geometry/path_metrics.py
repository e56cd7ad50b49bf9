"""How well a tool path follows a seam: distances to a polyline, lengths, speeds, and the error
floor that the servos' position resolution alone sets. Pure numpy, no rclpy.
"""

from __future__ import annotations

import numpy as np

from weld_kinematics.arm_model import ArmModel
from weld_kinematics.kinematics import forward_position


def path_length(points: np.ndarray) -> float:
    """Length [m] of the polyline through points (N, 3) [m]."""
    points = np.asarray(points, dtype=float)
    if len(points) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Shortest distance [m] from each of points (N, 3) to the polyline (M, 3), shape (N,).

    Vectorised over points and segments: memory is N x (M - 1), fine for a few thousand each.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    line = np.asarray(polyline, dtype=float).reshape(-1, 3)
    if len(line) == 1:
        return np.linalg.norm(p - line[0], axis=1)
    a, b = line[:-1], line[1:]
    ab = b - a
    denom = np.maximum(np.einsum('ij,ij->i', ab, ab), 1e-30)
    t = np.einsum('nij,ij->ni', p[:, None, :] - a[None], ab) / denom
    t = np.clip(t, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(p[:, None, :] - closest, axis=2), axis=1)


def to_ticks(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Servo goal positions [ticks] (..., 3), rounded, for joint angles q (..., 3) [rad]."""
    q = np.asarray(q, dtype=float)
    offset = np.array([j.zero_offset_ticks for j in arm.joints])
    direction = np.array([j.direction for j in arm.joints])
    return np.rint(offset + direction * q / arm.rad_per_tick)


def from_ticks(arm: ArmModel, ticks: np.ndarray) -> np.ndarray:
    """Joint angles [rad] (..., 3) of servo positions [ticks] (..., 3)."""
    offset = np.array([j.zero_offset_ticks for j in arm.joints])
    direction = np.array([j.direction for j in arm.joints])
    return (np.asarray(ticks, dtype=float) - offset) * direction * arm.rad_per_tick


def quantization_floor_rms(arm: ArmModel, q_path: np.ndarray, seam: np.ndarray,
                           samples: int = 2000) -> float:
    """RMS distance [m] from the seam of a tool that can only stand on whole servo ticks.

    The joint path q_path (N, 3) [rad] is densified by linear interpolation to `samples`
    configurations, each rounded to the nearest tick on every joint; the RMS of FK of those,
    measured to the seam polyline (M, 3) [m], is the error the servos' resolution alone causes.
    """
    q_path = np.asarray(q_path, dtype=float)
    s = np.linspace(0.0, len(q_path) - 1.0, samples)
    dense = np.stack([np.interp(s, np.arange(len(q_path)), q_path[:, k]) for k in range(3)], -1)
    tool = forward_position(arm, from_ticks(arm, to_ticks(arm, dense)))
    return float(np.sqrt(np.mean(distance_to_polyline(tool, seam) ** 2)))
