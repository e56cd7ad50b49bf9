"""Temporal filtering of seam detections from a still camera over still plates.

Pure module. The camera and the plates do not move while the arm welds, so the seam found in
consecutive frames must agree: the filter keeps the last ``window`` accepted detections
(resampled to the same number of points along the joint by weld_geometry.polyline) and returns
their point-wise median.
A detection far from the current estimate (an arc flash, spatter, a hand in the picture) is
rejected as a single-frame outlier; several in a row mean the scene did change, and the filter
restarts from them. Frames without a seam keep the estimate for ``hold_frames`` frames, then
the filter reports no seam.
"""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Callable

import numpy as np
from weld_geometry.polyline import normals, resample_by_count

from weld_perception.seam_result import SeamResult, classify_orientation


@dataclasses.dataclass
class FilteredSeam:
    """The filter's estimate after one frame."""

    result: SeamResult          # filtered seam (polyline [px]) or the frame's own no-seam result
    stability_m: float          # [m] RMS frame-to-frame motion of the filtered seam; 0 for one
    frames_used: int            # [1] detections combined
    rejected: bool              # this frame's detection was rejected as an outlier
    held: bool                  # no seam in this frame; the estimate was kept from earlier


class TemporalFilter:
    """Median of the last detections, with outlier rejection and a stability figure."""

    def __init__(self, window: int = 9, outlier_px: float = 4.0, reset_after: int = 3,
                 hold_frames: int = 5, n_points: int = 33,
                 metres_per_px: float | Callable[[np.ndarray], np.ndarray] = 1.0):
        """
        :param window: detections combined [frames]
        :param outlier_px: mean distance from the estimate beyond which a detection is an
            outlier [px]
        :param reset_after: consecutive outliers that restart the filter [frames]
        :param hold_frames: frames without a seam during which the estimate is kept [frames]
        :param n_points: points each polyline is resampled to
        :param metres_per_px: scale for the stability figure [m/px], or a function mapping
            (N, 2) px to (N, 3) base_link points [m]
        """
        if window < 1 or n_points < 2 or reset_after < 1 or hold_frames < 0:
            raise ValueError(f'bad filter settings: window {window}, n_points {n_points}, '
                             f'reset_after {reset_after}, hold_frames {hold_frames}')
        self.window = int(window)
        self.outlier_px = float(outlier_px)
        self.reset_after = int(reset_after)
        self.hold_frames = int(hold_frames)
        self.n_points = int(n_points)
        self.metres_per_px = metres_per_px
        self.reset()

    def reset(self) -> None:
        """Forget every earlier frame."""
        self._history: collections.deque = collections.deque(maxlen=self.window)
        self._meta: collections.deque = collections.deque(maxlen=self.window)
        self._outliers: list = []
        self._misses = 0
        self._last_estimate: np.ndarray | None = None
        self._motions: collections.deque = collections.deque(maxlen=self.window)
        self._last_result: SeamResult | None = None

    def update(self, result: SeamResult) -> FilteredSeam:
        """Add one frame's detection; return the filtered seam."""
        if not result.found:
            self._misses += 1
            if self._history and self._misses <= self.hold_frames:
                return self._output(rejected=False, held=True)
            self.reset()
            return FilteredSeam(result=result, stability_m=0.0, frames_used=0,
                                rejected=False, held=False)
        self._misses = 0
        pts = self._align(resample_by_count(result.polyline_px, self.n_points))
        if self._last_estimate is not None:
            dist = float(np.mean(np.hypot(*(pts - self._last_estimate).T)))
            if dist > self.outlier_px:
                self._outliers.append((pts, result))
                if len(self._outliers) < self.reset_after:
                    return self._output(rejected=True, held=False)
                # the scene changed: restart from the recent detections
                outliers = self._outliers
                self.reset()
                for p, r in outliers:
                    self._history.append(p)
                    self._meta.append(r)
                return self._output(rejected=False, held=False)
        self._outliers = []
        self._history.append(pts)
        self._meta.append(result)
        return self._output(rejected=False, held=False)

    def _align(self, pts: np.ndarray) -> np.ndarray:
        """Order the points like the estimate (a detection may run end to start)."""
        if self._last_estimate is None:
            return pts
        fwd = np.mean(np.hypot(*(pts - self._last_estimate).T))
        rev = np.mean(np.hypot(*(pts[::-1] - self._last_estimate).T))
        return pts[::-1].copy() if rev < fwd else pts

    def _to_metres(self, motion_px: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        if callable(self.metres_per_px):
            pa, pb = self.metres_per_px(a), self.metres_per_px(b)
            return float(np.sqrt(np.mean(np.sum((pa - pb) ** 2, axis=1))))
        return float(np.sqrt(np.mean(motion_px ** 2))) * float(self.metres_per_px)

    def _output(self, rejected: bool, held: bool) -> FilteredSeam:
        stack = np.array(self._history)
        estimate = np.median(stack, axis=0)
        if self._last_estimate is not None and not held:
            motion = np.hypot(*(estimate - self._last_estimate).T)
            self._motions.append(self._to_metres(motion, estimate, self._last_estimate))
        self._last_estimate = estimate
        latest = self._meta[-1]
        gap = float(np.median([r.gap_px for r in self._meta]))
        conf = float(np.median([r.confidence for r in self._meta]))
        edges = None
        if latest.edges_px is not None:
            across = normals(estimate)
            edges = (estimate - across * gap / 2, estimate + across * gap / 2)
        orientation = classify_orientation(estimate)
        poly = estimate
        note = latest.reason
        if held:
            note = f'no seam in this frame ({self._misses} in a row); estimate kept'
        elif rejected:
            note = 'this frame disagreed with the last ones (outlier); estimate kept'
        filtered = dataclasses.replace(latest, polyline_px=poly, gap_px=gap, confidence=conf,
                                       orientation=orientation, edges_px=edges, reason=note)
        stability = float(np.sqrt(np.mean(np.square(self._motions)))) if self._motions else 0.0
        return FilteredSeam(result=filtered, stability_m=stability, frames_used=len(stack),
                            rejected=rejected, held=held)
