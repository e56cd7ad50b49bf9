"""Benchmark of weld_geometry: the shared polyline and rotation code against what it replaced.

On real-sized inputs (the detector's 2 px stations of a 1280 px seam, the report's 4500-sample
tool path against a 300 mm seam at 1 mm, 10 000 rotation matrices):

- ``project_to_polyline`` (vectorised, chunked, with foot point and arc length) against a
  per-point loop over the segments (speed ratio, largest difference) and against the unchunked
  distance-only copy path_metrics had;
- ``resample_by_spacing`` against the copy seam_metrics had (``np.arange`` + ``np.interp``);
- ``matrix_to_quaternion`` (Shepperd) against the driver's old trace-and-copysign formula: speed,
  and the worst rotation error of each near half-turns, where the old one loses the signs.

Accuracy is checked in the same run; timings are best of 3 on a shared machine (load average in
the JSON). The last line is one JSON object.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from weld_geometry.polyline import project_to_polyline, resample_by_spacing
from weld_geometry.rotations import (axis_angle_to_quaternion, matrix_to_quaternion,
                                     quaternion_to_matrix)


def best_of(fn, repeats=3) -> float:
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def loop_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Baseline: each point against each segment in Python."""
    out = np.empty(len(points))
    for i, p in enumerate(points):
        best = math.inf
        for a, b in zip(line[:-1], line[1:]):
            ab = b - a
            t = min(1.0, max(0.0, float(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-300))))
            best = min(best, float(np.linalg.norm(p - (a + t * ab))))
        out[i] = best
    return out


def old_vectorised_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Baseline: weld_kinematics.path_metrics' former distance_to_polyline (unchunked)."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    denom = np.maximum(np.einsum('ij,ij->i', ab, ab), 1e-30)
    t = np.clip(np.einsum('nij,ij->ni', points[:, None, :] - a[None], ab) / denom, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=2), axis=1)


def old_resample(poly: np.ndarray, step: float) -> np.ndarray:
    """Baseline: seam_metrics' former _resample."""
    seg = np.hypot(*np.diff(poly[:, :2], axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1] + 1e-9, step) if s[-1] > 0 else np.zeros(1)
    return np.column_stack([np.interp(t, s, poly[:, k]) for k in range(poly.shape[1])])


def old_quaternion(rot: np.ndarray) -> tuple[float, float, float, float]:
    """Baseline: weld_driver's former _quaternion (trace and copysign)."""
    w = math.sqrt(max(0.0, 1.0 + rot[0, 0] + rot[1, 1] + rot[2, 2])) / 2.0
    x = math.copysign(math.sqrt(max(0.0, 1.0 + rot[0, 0] - rot[1, 1] - rot[2, 2])) / 2.0,
                      rot[2, 1] - rot[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - rot[0, 0] + rot[1, 1] - rot[2, 2])) / 2.0,
                      rot[0, 2] - rot[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - rot[0, 0] - rot[1, 1] + rot[2, 2])) / 2.0,
                      rot[1, 0] - rot[0, 1])
    return x, y, z, w


def main() -> None:
    rng = np.random.default_rng(0)
    out: dict = {'load_average_1min': round(os.getloadavg()[0], 2)}

    # the report's case: 4500 tool samples against a 300 mm seam sampled every 1 mm
    s = np.linspace(0.0, 0.3, 301)
    seam = np.column_stack([0.2 + s * 0.5, -0.1 + s * 0.6 + 0.004 * np.sin(40 * s),
                            np.full_like(s, 0.015)])
    tool = np.repeat(seam, 15, axis=0)[:4500] + rng.normal(0, 1e-4, (4500, 3))
    t_vec = best_of(lambda: project_to_polyline(tool, seam))
    few = tool[:150]
    t_loop = best_of(lambda: loop_distance(few, seam), repeats=1) * len(tool) / len(few)
    diff = np.max(np.abs(project_to_polyline(few, seam).distance - loop_distance(few, seam)))
    out['distance_4500_pts_to_300_segments_ms'] = round(t_vec * 1e3, 2)
    out['distance_loop_baseline_ms'] = round(t_loop * 1e3, 1)
    out['distance_speedup'] = round(t_loop / t_vec, 1)
    out['distance_max_difference_m'] = float(diff)
    t_old_vec = best_of(lambda: old_vectorised_distance(tool, seam))
    out['distance_old_vectorised_ms'] = round(t_old_vec * 1e3, 2)
    out['distance_vs_old_vectorised'] = round(t_old_vec / t_vec, 2)

    # the detector's case: a 1280 px seam resampled every 2 px
    poly = np.column_stack([np.linspace(10, 1270, 60), 512 + 30 * np.sin(np.linspace(0, 3, 60))])
    t_new = best_of(lambda: [resample_by_spacing(poly, 2.0) for _ in range(100)], 7) / 100
    t_old = best_of(lambda: [old_resample(poly, 2.0) for _ in range(100)], 7) / 100
    new, old = resample_by_spacing(poly, 2.0), old_resample(poly, 2.0)
    k = min(len(new), len(old)) - 1
    out['resample_1280px_at_2px_us'] = round(t_new * 1e6, 1)
    out['resample_old_copy_us'] = round(t_old * 1e6, 1)
    out['resample_points_new_old'] = [len(new), len(old)]
    out['resample_same_points_max_difference_px'] = float(np.max(np.abs(new[:k] - old[:k])))
    out['resample_end_kept_px'] = float(np.linalg.norm(new[-1] - poly[-1]))
    out['resample_old_end_missed_px'] = round(float(np.linalg.norm(old[-1] - poly[-1])), 3)

    # rotations: 10 000 random ones, and 1000 within 1e-6 rad of a half-turn
    quats = rng.normal(size=(10_000, 4))
    rots = quaternion_to_matrix(quats)
    t_shep = best_of(lambda: matrix_to_quaternion(rots))
    t_oldq = best_of(lambda: [old_quaternion(r) for r in rots], repeats=1)
    axes = rng.normal(size=(1000, 3))
    half = quaternion_to_matrix(axis_angle_to_quaternion(
        axes, np.pi - rng.uniform(0, 1e-6, 1000)))

    def worst(quat_fn):
        back = quaternion_to_matrix(np.array([quat_fn(r) for r in half]))
        return float(np.max(np.abs(back - half)))
    out['quaternion_10000_ms'] = round(t_shep * 1e3, 2)
    out['quaternion_old_loop_ms'] = round(t_oldq * 1e3, 1)
    out['quaternion_speedup'] = round(t_oldq / t_shep, 1)
    out['quaternion_worst_matrix_error_near_half_turn'] = worst(matrix_to_quaternion)
    out['quaternion_old_worst_matrix_error_near_half_turn'] = worst(old_quaternion)
    print(json.dumps(out))


if __name__ == '__main__':
    main()
