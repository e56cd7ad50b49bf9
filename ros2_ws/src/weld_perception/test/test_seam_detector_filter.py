"""temporal_filter: median over frames, single-frame outliers rejected, stability, hold."""

import numpy as np
import pytest

from weld_perception.seam_result import SeamResult, no_seam
from weld_geometry.polyline import resample_by_count

from weld_perception.temporal_filter import TemporalFilter


def seam(offset=0.0, rng=None):
    noise = rng.normal(0, 0.2, 2) if rng is not None else np.zeros(2)
    poly = np.array([[100.0, 300.0 + offset + noise[0]], [900.0, 320.0 + offset + noise[1]]])
    return SeamResult(found=True, polyline_px=poly, gap_px=5.0, orientation=1, joint_type=1,
                      confidence=0.9)


def test_median_and_stability_over_still_frames():
    rng = np.random.default_rng(0)
    filt = TemporalFilter(window=9, metres_per_px=0.0002)
    outs = [filt.update(seam(rng=rng)) for _ in range(20)]
    last = outs[-1]
    assert last.frames_used == 9
    assert np.max(np.abs(last.result.polyline_px[[0, -1], 1] - [300, 320])) < 0.3
    assert 0 < last.stability_m < 0.2 * 0.0002          # median beats single-frame noise
    assert outs[0].stability_m == 0.0 and outs[0].frames_used == 1


def test_single_frame_outlier_is_rejected_then_a_real_change_is_followed():
    filt = TemporalFilter(window=5, outlier_px=4.0, reset_after=3)
    for _ in range(5):
        filt.update(seam())
    out = filt.update(seam(offset=40.0))                 # a flash frame's wrong seam
    assert out.rejected and abs(out.result.polyline_px[0, 1] - 300) < 0.5
    assert 'outlier' in out.result.reason
    out = filt.update(seam())
    assert not out.rejected
    for _ in range(3):                                    # the plates really moved
        out = filt.update(seam(offset=40.0))
    assert not out.rejected and abs(out.result.polyline_px[0, 1] - 340) < 0.5


def test_missing_frames_hold_the_estimate_then_report_no_seam():
    filt = TemporalFilter(hold_frames=2)
    filt.update(seam())
    miss = no_seam('flash', 'test')
    assert filt.update(miss).held and filt.update(miss).result.found
    out = filt.update(miss)
    assert not out.result.found and out.result.reason == 'flash' and out.frames_used == 0


def test_reversed_detection_is_aligned():
    filt = TemporalFilter()
    filt.update(seam())
    rev = seam()
    rev.polyline_px = rev.polyline_px[::-1].copy()
    out = filt.update(rev)
    assert not out.rejected
    assert out.result.polyline_px[0, 0] == pytest.approx(100.0)


def test_resample_and_bad_settings():
    pts = resample_by_count(np.array([[0.0, 0.0], [10.0, 0.0]]), 11)
    assert np.allclose(pts[:, 0], np.arange(11))
    with pytest.raises(ValueError, match='window 0'):
        TemporalFilter(window=0)
