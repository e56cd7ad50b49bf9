"""seam_metrics' line criterion: the same verdict as ../shared/real_seams/score.py."""

import importlib.util
import pathlib

import numpy as np
import pytest

from weld_perception.seam_metrics import (detection_correct, line_error, line_match,
                                          precision_at, reliability_table)
from weld_perception.seam_result import SeamResult

SCORE_PY = pathlib.Path(__file__).resolve().parents[4] / '..' / 'shared' / 'real_seams' \
    / 'score.py'


def test_distance_and_angle_of_a_known_case():
    # a horizontal detection; truth points 3 px and 4 px below it, truth tilted by 0.57 deg
    dist, ang = line_error([0, 0, 100, 0], [10, 3, 110, 4])
    assert dist == pytest.approx(4.0)
    assert ang == pytest.approx(np.degrees(np.arctan2(1, 100)))
    # direction does not matter (a line has no sense), nor which end is first
    assert line_error([100, 0, 0, 0], [110, 4, 10, 3]) == pytest.approx((dist, ang))


def test_tolerance_scales_with_the_long_side():
    det, lab = [0, 0, 1000, 0], [100, 6, 900, 6]
    assert not line_match(det, lab, (1280, 1024)).ok          # 6 px > 5 px
    m = line_match(det, lab, (2560, 1440))                     # 10 px allowed at 2560
    assert m.ok and m.tol_px == pytest.approx(10.0)
    assert not line_match([0, 0, 1000, 100], [0, 0, 1000, 0], (4000, 3000)).ok   # 5.7 deg
    with pytest.raises(ValueError, match='4 numbers'):
        line_match([1, 2, 3], lab, (640, 480))


@pytest.mark.skipif(not SCORE_PY.is_file(), reason='../shared/real_seams/score.py not here')
def test_agrees_with_score_py_on_random_cases():
    spec = importlib.util.spec_from_file_location('real_score', SCORE_PY.resolve())
    score = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(score)
    rng = np.random.default_rng(4)
    for _ in range(500):
        det = rng.uniform(0, 1280, 4)
        lab = det + rng.normal(0, 6, 4)
        size = (int(rng.integers(640, 4000)), int(rng.integers(480, 3000)))
        ours = line_match(det, lab, size)
        dist, ang = score.line_error(det.tolist(), lab.tolist())
        assert ours.dist_px == pytest.approx(dist) and ours.angle_deg == pytest.approx(ang)
        tol = 5.0 * max(size) / 1280.0
        assert ours.ok == (dist <= tol and ang <= 5)


def test_detection_correct_for_seams_and_negatives():
    found = SeamResult(found=True, polyline_px=np.array([[0.0, 0.0], [500.0, 0.0]]))
    none = SeamResult(found=False, reason='nothing')
    assert detection_correct(found, np.array([50.0, 1.0, 450.0, -1.0]), (1280, 1024))
    assert not detection_correct(found, np.array([50.0, 30.0, 450.0, 30.0]), (1280, 1024))
    assert not detection_correct(none, np.array([50.0, 1.0, 450.0, -1.0]), (1280, 1024))
    assert detection_correct(none, None, (640, 480))
    assert not detection_correct(found, np.zeros(0), (640, 480))


def test_reliability_table_counts_every_answer_once():
    conf = np.array([0.1, 0.45, 0.5, 0.55, 0.95, 1.0])
    ok = np.array([False, False, True, True, True, False])
    rows = reliability_table(conf, ok)
    assert sum(r['count'] for r in rows) == len(conf)
    last = rows[-1]
    assert last['count'] == 2 and last['fraction_correct'] == 0.5     # 1.0 is in the last bin
    assert precision_at(conf, ok, 0.5) == 0.75
    assert precision_at(conf, ok, 1.1) is None
