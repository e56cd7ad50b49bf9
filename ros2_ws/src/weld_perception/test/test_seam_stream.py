"""seam_stream: the one detect / track / re-detect / filter policy of node, CLI and bench."""

import dataclasses

import numpy as np
import pytest

from weld_perception.camera_model import load_camera_model
from weld_perception.seam_detector import SeamDetector
from weld_perception.seam_result import SeamResult, no_seam
from weld_perception.seam_stream import (REDETECTED, REFUSED, SEARCHED, TRACKED, SeamStream)


class ScriptedDetector:
    """Answers from a script; records what it was asked to do."""

    name = 'scripted'

    def __init__(self, offsets):
        self.offsets = list(offsets)        # per call: v offset [px], or None for no seam
        self.calls = []

    def _answer(self):
        off = self.offsets.pop(0)
        if off is None:
            return no_seam('nothing here', self.name)
        poly = np.array([[100.0, 300.0 + off], [500.0, 300.0 + off], [900.0, 300.0 + off]])
        return SeamResult(found=True, polyline_px=poly, gap_px=3.0, confidence=0.9,
                          detector=self.name)

    def detect(self, image):
        self.calls.append('detect')
        return self._answer()

    def track(self, image, prior):
        assert prior.found
        self.calls.append('track')
        return self._answer()


IMAGE = np.zeros((1024, 1280), np.uint8)


def test_search_then_track_then_redetect_at_the_period():
    det = ScriptedDetector([0.0] * 7)
    stream = SeamStream(det, redetect_period=3)
    actions = [stream.feed(IMAGE, 0.2 * i).action for i in range(7)]
    assert actions == [SEARCHED, TRACKED, TRACKED, REDETECTED, TRACKED, TRACKED, REDETECTED]
    assert det.calls == ['detect', 'track', 'track', 'detect', 'track', 'track', 'detect']
    assert stream.counts[TRACKED] == 4 and stream.counts[REDETECTED] == 2


def test_period_one_searches_every_frame():
    det = ScriptedDetector([0.0] * 3)
    stream = SeamStream(det, redetect_period=1)
    assert [stream.feed(IMAGE).action for _ in range(3)] == [SEARCHED, REDETECTED, REDETECTED]
    assert det.calls == ['detect'] * 3


def test_a_lost_seam_is_searched_for_and_the_filter_holds_meanwhile():
    det = ScriptedDetector([0.0, None, 0.0, 0.0])
    stream = SeamStream(det, hold_frames=2)
    steps = [stream.feed(IMAGE, float(i)) for i in range(4)]
    assert [s.action for s in steps] == [SEARCHED, TRACKED, SEARCHED, TRACKED]
    assert not steps[1].raw.found and steps[1].result.found and steps[1].filtered.held


def test_an_outlier_is_rejected_and_reported():
    det = ScriptedDetector([0.0, 0.0, 40.0, 0.0])
    stream = SeamStream(det, outlier_px=4.0)
    steps = [stream.feed(IMAGE, float(i)) for i in range(4)]
    assert [s.outcome for s in steps] == [SEARCHED, TRACKED, 'rejected', TRACKED]
    np.testing.assert_allclose(steps[2].result.polyline_px[:, 1], 300.0)
    assert stream.counts['rejected'] == 1


def test_stamps_are_carried_and_a_looping_bag_keeps_its_filter():
    det = ScriptedDetector([0.0] * 4)
    stream = SeamStream(det)
    stream.feed(IMAGE, 10.0)
    assert stream.feed(IMAGE, 10.2).stamp_s == 10.2
    back = stream.feed(IMAGE, 1.0)                      # a bag looping with its own stamps
    assert back.action == TRACKED and back.filtered.frames_used == 3


def test_a_new_image_size_is_searched_not_tracked():
    det = ScriptedDetector([0.0, 0.0])
    stream = SeamStream(det)
    stream.feed(IMAGE)
    assert stream.feed(np.zeros((512, 640), np.uint8)).action == SEARCHED


def test_the_camera_is_fitted_to_the_image_or_the_frame_is_refused():
    cam = load_camera_model()                           # 1280 x 1024
    det = ScriptedDetector([0.0, 0.0, 0.0, 0.0])
    stream = SeamStream(det)
    full = stream.feed(np.zeros((cam.height, cam.width), np.uint8), 0.0, cam)
    assert full.camera is cam and full.result.found
    binned = stream.feed(np.zeros((cam.height // 2, cam.width // 2), np.uint8), 0.2, cam)
    assert binned.camera.width == cam.width // 2 and 'binned' in binned.note
    assert binned.camera.fx == pytest.approx(cam.fx / 2)
    odd = stream.feed(np.zeros((700, 900), np.uint8), 0.4, cam)
    assert odd.action == REFUSED and not odd.result.found
    assert '900x700' in odd.result.reason and odd.camera is None
    assert det.calls == ['detect', 'detect']            # nothing detected on the refused frame
    again = stream.feed(np.zeros((cam.height, cam.width), np.uint8), 0.6, cam)
    assert again.action == SEARCHED and again.filtered.frames_used == 1
    # another calibration of the same size (camera_info changed): fitted anew, not the last's
    other = dataclasses.replace(cam, camera_name='recalibrated')
    assert stream.feed(np.zeros((cam.height, cam.width), np.uint8), 0.8, other).camera is other


def test_stability_is_metric_with_a_camera_and_nan_without():
    cam = load_camera_model()
    det = ScriptedDetector([0.0, 1.0, 0.0, 1.0])
    with_cam = SeamStream(det)
    img = np.zeros((cam.height, cam.width), np.uint8)
    steps = [with_cam.feed(img, float(i), cam) for i in range(2)]
    # the median of two frames moved 0.5 px: about 0.1 mm at 0.2 mm/px
    assert steps[1].filtered.stability_m == pytest.approx(0.5 * cam.metres_per_pixel(),
                                                          rel=0.05)
    without = SeamStream(det)
    steps = [without.feed(img, float(i)) for i in range(2)]
    assert np.isnan(steps[1].filtered.stability_m)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match='redetect_period 0'):
        SeamStream(ScriptedDetector([]), redetect_period=0)


def test_the_real_detector_searches_once_then_tracks_a_rendered_scene():
    from weld_sim import scene_renderer as sr
    spec = dataclasses.replace(sr.scene_by_name('oblique'), n_frames=4)
    cam = load_camera_model()
    stream = SeamStream(SeamDetector(), window=3)
    steps = [stream.feed(sr.render_frame(spec, i).image, i / spec.fps, cam) for i in range(4)]
    assert [s.action for s in steps] == [SEARCHED, TRACKED, TRACKED, TRACKED]
    assert all(s.result.found for s in steps)
    assert steps[-1].filtered.frames_used == 3
    assert steps[-1].filtered.stability_m < 0.05e-3
