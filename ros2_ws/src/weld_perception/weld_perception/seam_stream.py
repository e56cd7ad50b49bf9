"""One streaming policy for a fixed camera: search, track, re-detect, filter (pure, no rclpy).

The seam_detector node, ``weld-seam detect`` on a video or an image sequence and
bench/perception.py all feed their frames through ``SeamStream``, so the benchmark measures
what the node does. Per frame (with its stamp [s]):

- the camera is fitted to the image (``camera_model.fit_camera_to_image``: the calibrated size
  or an exact n x n binning, intrinsics scaled about pixel centres); a camera that does not
  fit the image gives no detection (``refused``), and the stream starts again;
- with no seam from the last frame, or after ``reset()``, a full search (``searched``);
- with one, the detector only re-measures along it (``tracked``, at most
  ``redetect_period - 1`` frames in a row); then a full search again (``redetected``), so a
  seam found by tracking is confirmed by a search now and then;
- the detection goes through the temporal filter (median of the last frames, single-frame
  outliers ``rejected``, short misses ``held``).

Stamps are carried into each step, not used to restart: a bag that loops with its recorded
stamps, or a camera that pauses, still shows the same still plates, and the filter keeps them.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from weld_perception.camera_model import CameraModel, fit_camera_to_image
from weld_perception.seam_result import SeamResult, no_seam
from weld_perception.temporal_filter import FilteredSeam, TemporalFilter

SEARCHED = 'searched'
TRACKED = 'tracked'
REDETECTED = 'redetected'
REFUSED = 'refused'
REDETECT_PERIOD = 300           # [frames] default between full searches while tracking


@dataclasses.dataclass
class StreamStep:
    """What the stream did with one frame, and the seam to publish."""

    filtered: FilteredSeam       # the filter's output; .result is what the node publishes
    raw: SeamResult              # this frame's own detection (before the filter)
    action: str                  # SEARCHED, TRACKED, REDETECTED or REFUSED
    camera: CameraModel | None   # the camera fitted to this image (None: none given/refused)
    stamp_s: float | None        # [s] the frame's stamp
    note: str = ''               # the camera's binning, or why the frame was refused

    @property
    def result(self) -> SeamResult:
        return self.filtered.result

    @property
    def rejected(self) -> bool:
        """This frame's detection disagreed with the last ones and was not used."""
        return self.filtered.rejected

    @property
    def outcome(self) -> str:
        """The action, or 'rejected' when the filter refused the frame's detection."""
        return 'rejected' if self.rejected else self.action


class SeamStream:
    """The detect / track / re-detect policy and the temporal filter over a frame stream."""

    def __init__(self, detector, redetect_period: int = REDETECT_PERIOD, **filter_args):
        """
        :param detector: a SeamDetector (``detect(image)``, ``track(image, prior)``) or any
            object with ``detect`` (then every frame is a search)
        :param redetect_period: frames between full searches while a seam is tracked
            [frames]; 1 = search every frame
        :param filter_args: TemporalFilter arguments (window, outlier_px, hold_frames, ...)
        """
        if int(redetect_period) != redetect_period or redetect_period < 1:
            raise ValueError(f'redetect_period {redetect_period!r}: must be a whole number of '
                             'frames >= 1')
        self.detector = detector
        self.redetect_period = int(redetect_period)
        self._camera: CameraModel | None = None
        self._fitted = None      # (camera, (width, height), its CameraFit) of the last frame
        self.filter = TemporalFilter(metres_per_px=self._px_to_base, **filter_args)
        self.counts = {SEARCHED: 0, TRACKED: 0, REDETECTED: 0, REFUSED: 0, 'rejected': 0,
                       'held': 0}
        self.reset()

    def reset(self) -> None:
        """Forget the scene: the next frame is searched, the filter starts empty."""
        self.filter.reset()
        self._prior: SeamResult | None = None
        self._prior_shape: tuple[int, int] | None = None
        self._since_search = 0

    def _px_to_base(self, px: np.ndarray) -> np.ndarray:
        if self._camera is None:          # no camera: no metric stability (NaN, not 0)
            return np.full((len(px), 3), np.nan)
        return self._camera.pixel_to_plate(px)

    def feed(self, image: np.ndarray, stamp_s: float | None = None,
             camera: CameraModel | None = None) -> StreamStep:
        """Process one frame.

        :param image: mono8 or bgr8 image (any size the detector takes)
        :param stamp_s: the frame's stamp [s], carried into the step
        :param camera: the calibrated camera; fitted to the image size here. None: pixels
            only (no metric stability)
        """
        fitted, note = None, ''
        if camera is not None:
            h, w = np.asarray(image).shape[:2]
            fit = self._fit(camera, w, h)
            if not fit.ok:
                return self._refuse(fit.reason, stamp_s)
            fitted, note = fit.camera, fit.note
        self._camera = fitted
        raw, action = self._detect(image)
        filtered = self.filter.update(raw)
        self.counts[action] += 1
        self.counts['rejected'] += int(filtered.rejected)
        self.counts['held'] += int(filtered.held)
        return StreamStep(filtered=filtered, raw=raw, action=action, camera=fitted,
                          stamp_s=stamp_s, note=note)

    def _fit(self, camera: CameraModel, width: int, height: int):
        """fit_camera_to_image, made again only for another camera object or image size."""
        if self._fitted is None or self._fitted[0] is not camera or \
                self._fitted[1] != (width, height):
            self._fitted = (camera, (width, height), fit_camera_to_image(camera, width, height))
        return self._fitted[2]

    def _detect(self, image: np.ndarray) -> tuple[SeamResult, str]:
        shape = tuple(np.asarray(image).shape[:2])
        prior = self._prior
        can_track = hasattr(self.detector, 'track') and prior is not None and prior.found \
            and self._prior_shape == shape
        if can_track and self._since_search < self.redetect_period:
            raw = self.detector.track(image, prior)
            self._since_search += 1
            action = TRACKED
        else:
            raw = self.detector.detect(image)
            action = REDETECTED if can_track else SEARCHED
            self._since_search = 1
        self._prior, self._prior_shape = raw, shape
        return raw, action

    def _refuse(self, reason: str, stamp_s: float | None) -> StreamStep:
        """No detection on this frame: found=false with the reason; no stale seam is held."""
        self.reset()
        self.counts[REFUSED] += 1
        result = no_seam(f'no detection: {reason}', getattr(self.detector, 'name', ''))
        return StreamStep(filtered=FilteredSeam(result, 0.0, 0, False, False), raw=result,
                          action=REFUSED, camera=None, stamp_s=stamp_s, note=reason)
