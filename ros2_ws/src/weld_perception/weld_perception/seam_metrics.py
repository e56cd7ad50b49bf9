"""Accuracy of a detected seam against ground truth, on the plate in base_link [m].

Pure module, used by the tests and bench/perception.py. The centreline error is measured across
the joint: for points sampled every ``step_px`` along the detected polyline, mapped onto the
plate, the distance to the true centreline, counting only points whose nearest true point lies
inside the true seam (an end that runs past the true end is the end-point error, reported
separately, not a centreline error).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class SeamError:
    """Errors of one detection [m]."""

    rms_m: float          # centreline RMS across the joint
    max_m: float          # centreline maximum across the joint
    end_m: float          # the larger of the two end-point distances
    coverage: float       # [0..1] share of the true seam the detection spans


def _resample(poly: np.ndarray, step: float) -> np.ndarray:
    seg = np.hypot(*np.diff(poly[:, :2], axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1] + 1e-9, step) if s[-1] > 0 else np.zeros(1)
    return np.column_stack([np.interp(t, s, poly[:, k]) for k in range(poly.shape[1])])


def _nearest_on_polyline(points: np.ndarray, poly: np.ndarray):
    """Distance of each point to a polyline and the arc-length fraction [0..1] of its foot."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    length2 = np.maximum(np.sum(d * d, axis=1), 1e-30)
    t = np.clip(np.einsum('pkd,kd->pk', points[:, None, :] - a[None], d) / length2, 0, 1)
    foot = a[None] + t[..., None] * d[None]
    dist = np.linalg.norm(points[:, None, :] - foot, axis=2)
    k = np.argmin(dist, axis=1)
    seg_len = np.sqrt(length2)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    s = (cum[k] + t[np.arange(len(points)), k] * seg_len[k]) / cum[-1]
    return dist[np.arange(len(points)), k], s


def seam_error(polyline_px: np.ndarray, truth_base: np.ndarray, camera,
               step_px: float = 2.0) -> SeamError:
    """Errors [m] of a detected polyline (N, 2) [px] against the true seam (M, 3) [m]."""
    det = camera.pixel_to_plate(_resample(np.asarray(polyline_px, float), step_px))[:, :2]
    truth = np.asarray(truth_base, float)[:, :2]
    dist, s = _nearest_on_polyline(det, truth)
    interior = (s > 1e-6) & (s < 1 - 1e-6)
    across = dist[interior] if interior.any() else dist
    ends = det[[0, -1]]
    e1 = np.linalg.norm(ends - truth[[0, -1]], axis=1).max()
    e2 = np.linalg.norm(ends - truth[[-1, 0]], axis=1).max()
    _, s_ends = _nearest_on_polyline(ends, truth)
    return SeamError(rms_m=float(np.sqrt(np.mean(across ** 2))), max_m=float(across.max()),
                     end_m=float(min(e1, e2)), coverage=float(abs(s_ends[1] - s_ends[0])))
