"""SeamDetector on real photographs of weld joints (../shared/real_seams beside the repository,
not part of it: the photos have no licence for redistribution). Skipped where it is absent.

Scored as ../shared/real_seams/score.py does: a positive passes when both labelled points lie
within 5 px (scaled to a 1280 px long side) of the detected line and its direction is within
5 deg; a negative passes when nothing is found. The assertions leave a little slack below the
level reached when this was written (17 of 17, 3 of 3)."""

import json
import math
import pathlib

import cv2
import numpy as np
import pytest

from weld_perception.paper_pipeline import PaperPipeline
from weld_perception.seam_detector import SeamDetector

REAL = pathlib.Path(__file__).resolve().parents[4] / '..' / 'shared' / 'real_seams'
pytestmark = pytest.mark.skipif(not (REAL / 'labels.json').is_file(),
                                reason=f'no real photographs at {REAL}')


def labels() -> list[dict]:
    return json.loads((REAL / 'labels.json').read_text())['images']


def verdict(result, label: dict, shape) -> bool:
    """True when the result is right for the label (score.py's rule)."""
    if not label['seam_present']:
        return not result.found
    if not result.found:
        return False
    x1, y1, x2, y2 = result.endpoints_px
    lab = label['line_px']
    n = math.hypot(x2 - x1, y2 - y1)
    dist = max(abs((x2 - x1) * (y1 - py) - (x1 - px) * (y2 - y1)) / n
               for px, py in ((lab[0], lab[1]), (lab[2], lab[3])))
    ang = math.degrees(math.atan2(y2 - y1, x2 - x1)) - math.degrees(
        math.atan2(lab[3] - lab[1], lab[2] - lab[0]))
    return dist <= 5.0 * max(shape[:2]) / 1280.0 and abs((ang + 90) % 180 - 90) <= 5.0


@pytest.fixture(scope='module')
def photos():
    return [(lab, cv2.imread(str(REAL / lab['file']), cv2.IMREAD_COLOR)) for lab in labels()]


def score(detector, photos, transform=None):
    """(positives right, positives, negatives right, negatives, [(confidence, right)])."""
    pos = pos_ok = neg = neg_ok = 0
    found = []
    for lab, image in photos:
        lab = dict(lab)
        if transform is not None:
            image, lab = transform(image, lab)
        result = detector.detect(image)
        right = verdict(result, lab, image.shape)
        if lab['seam_present']:
            pos, pos_ok = pos + 1, pos_ok + right
        else:
            neg, neg_ok = neg + 1, neg_ok + right
        if result.found:
            found.append((result.confidence, right))
    return pos_ok, pos, neg_ok, neg, found


def test_real_photographs(photos):
    pos_ok, pos, neg_ok, neg, found = score(SeamDetector(), photos)
    assert pos == 17 and neg == 3
    assert pos_ok >= 15, f'{pos_ok} of {pos} real seams within tolerance'
    assert neg_ok == neg, 'a seam found on a real photograph without one'
    # confidence means something: a confident answer is a right one. The confidence is the
    # evidence model's P(right), fitted on rendered scenes only: on these photos it is
    # under-confident (9 of the 17 right answers reach 0.5), the safe direction.
    confident = [right for conf, right in found if conf >= 0.5]
    assert len(confident) >= 8
    assert np.mean(confident) >= 0.95


def test_real_photographs_in_mono_and_at_4k(photos):
    def mono(image, lab):
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), lab

    def upscaled(image, lab):
        s = 3840.0 / image.shape[1]
        if lab['seam_present']:
            lab['line_px'] = [(v + 0.5) * s - 0.5 for v in lab['line_px']]
        return cv2.resize(image, None, fx=s, fy=s, interpolation=cv2.INTER_CUBIC), lab

    for transform in (mono, upscaled):
        pos_ok, pos, neg_ok, neg, _ = score(SeamDetector(), photos, transform)
        assert pos_ok >= 15, (transform.__name__, pos_ok)
        assert neg_ok == neg, transform.__name__


def test_the_paper_pipeline_is_the_weaker_baseline(photos):
    ours = score(SeamDetector(), photos)
    paper = score(PaperPipeline(), photos)
    assert ours[0] > paper[0] and ours[2] >= paper[2]
