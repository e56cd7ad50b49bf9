"""Resampling of a seam polyline at a fixed spacing: the points between detections.

Pure numpy (no rclpy).
"""

from __future__ import annotations

import math

import numpy as np

from weld_anfis.errors import AnfisError


def resample_polyline(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points at equal arc length along a polyline, from its first point to its last.

    :param points: (N, 3) polyline vertices [m], ordered start to end; repeated vertices are
        ignored
    :param spacing: arc length between output points [m], > 0; the last interval is shorter
        when the length is not a multiple of it, so that both ends are kept exactly
    :return: (M, 3) points [m], M = ceil(length / spacing) + 1 (1 for a single point)
    :raises AnfisError: for a bad spacing, no points, or non-finite coordinates
    """
    if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing > 0):
        raise AnfisError(f'point spacing = {spacing!r} m: must be a finite number > 0')
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if p.shape[0] == 0:
        raise AnfisError('the seam has no points')
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        raise AnfisError(f'seam point {bad} {p[bad].tolist()} is not finite')
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 0])
    p, seg = p[keep], seg[seg > 0]
    if p.shape[0] == 1:
        return p.copy()
    s = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(s[-1])
    n = int(math.ceil(length / spacing - 1e-9))
    s_new = np.minimum(np.arange(n + 1) * spacing, length)
    s_new[-1] = length
    return np.stack([np.interp(s_new, s, p[:, k]) for k in range(3)], axis=-1)
