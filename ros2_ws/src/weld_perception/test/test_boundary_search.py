"""boundary_search: touching plates and fillet corners as a straight boundary between surfaces."""

import math

import cv2
import numpy as np
import pytest

from weld_perception import boundary_search
from weld_perception.confidence import (BOUNDARY_KEY, BOUNDARY_MODEL_FEATURES, ConfidenceMap,
                                        EvidenceModel, load_evidence_model,
                                        save_confidence_map)
from weld_perception.seam_detector import DetectorConfig, SeamDetector
from weld_perception.seam_metrics import line_match

NO_NET = DetectorConfig(net_search=False)


def _touching(size=(1280, 1024), angle_deg=20.0, levels=(150.0, 95.0), seed=1, noise=4.0,
              lamp=0.0, crease=0.0):
    """Two plates that touch along a straight line through the image centre (no gap): grey
    levels either side, seeded sensor noise, a lamp fall-off, optionally a dark crease [log]
    at the joint. Returns the bgr8 image and the true line (u1, v1, u2, v2) [px]."""
    w, h = size
    rng = np.random.default_rng(seed)
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    a = math.radians(angle_deg)
    d = np.array([math.cos(a), math.sin(a)])
    n = np.array([-d[1], d[0]])
    c = np.array([w / 2.0, h / 2.0])
    across = (uu - c[0]) * n[0] + (vv - c[1]) * n[1]
    side = np.clip(0.5 + across, 0.0, 1.0)                  # antialiased boundary
    img = levels[0] * (1 - side) + levels[1] * side
    img *= np.exp(-crease * np.exp(-np.abs(across) / (0.004 * min(w, h))))
    r2 = ((uu - 0.3 * w) ** 2 + (vv - 0.3 * h) ** 2) / float(w * w + h * h)
    img *= 1.0 - lamp * r2
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0)
    img += rng.normal(0.0, noise, img.shape).astype(np.float32)
    gray = np.clip(img, 0, 255).astype(np.uint8)
    t = 0.45 * min(w, h)
    line = np.concatenate([c - t * d, c + t * d])
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR), line


def _model(bias: float) -> EvidenceModel:
    """A boundary model that gives every boundary the same P(right) = 1 / (1 + exp(-bias))."""
    k = len(BOUNDARY_MODEL_FEATURES)
    return EvidenceModel(BOUNDARY_MODEL_FEATURES, (0.0,) * k, (1.0,) * k, (0.0,) * k, bias,
                         'test')


@pytest.mark.parametrize('size', [(1280, 1024), (640, 480), (2592, 1944)])
def test_a_boundary_between_touching_plates_is_found_at_any_size(size):
    image, line = _touching(size)
    found, _ = boundary_search.find_boundaries(image, DetectorConfig())
    assert found, 'no boundary found'
    best = found[0].result
    match = line_match(best.endpoints_px, line, size)
    assert match.ok, f'{match.dist_px:.2f} px / {match.angle_deg:.2f} deg off'
    assert best.detector == boundary_search.NAME
    assert found[0].features['b_step'] == pytest.approx(math.log(150 / 95), abs=0.1)


def test_a_crease_at_the_joint_is_measured_as_a_dip():
    clean, _ = _touching(seed=2)
    creased, _ = _touching(seed=2, crease=0.5)
    dips = [boundary_search.find_boundaries(img, DetectorConfig())[0][0].features['b_dip']
            for img in (clean, creased)]
    assert abs(dips[0]) < 0.02 and dips[1] > 0.05


def test_no_boundary_on_one_plate_or_in_lamp_fall_off():
    cfg = DetectorConfig()
    plain, _ = _touching(levels=(120.0, 120.0), seed=3)
    assert boundary_search.find_boundaries(plain, cfg)[0] == []
    lamp, _ = _touching(levels=(160.0, 160.0), seed=4, lamp=1.5)
    assert boundary_search.find_boundaries(lamp, cfg)[0] == []


def test_parallel_sides_counts_the_plates_outer_edges():
    def b(off, ang=0.0):
        d = np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
        n = np.array([-d[1], d[0]])
        return boundary_search.Boundary(p0=n * off, p1=n * off + 300 * d, frac=1.0, step=0.3,
                                        tex_step=0.0, sharpness=1.0, dip=0.0, rms=0.2,
                                        channel='level')
    joint, left, right, skew = b(0.0), b(-60.0), b(80.0), b(-60.0, 20.0)
    assert boundary_search.parallel_sides(joint, [joint, left, right], 480.0) == 2
    assert boundary_search.parallel_sides(joint, [joint, left, skew], 480.0) == 1
    assert boundary_search.parallel_sides(joint, [joint, skew, b(5.0)], 480.0) == 0


def test_the_detector_reports_a_boundary_only_with_evidence_that_it_is_a_joint():
    image, line = _touching()
    # the boundary search alone (the net search, tried before it, also finds this joint)
    sure = SeamDetector(NO_NET, boundary_evidence=_model(3.0)).detect(image)
    assert sure.found and sure.detector == boundary_search.NAME
    assert sure.confidence == pytest.approx(1 / (1 + math.exp(-3.0)))
    assert line_match(sure.endpoints_px, line, (1280, 1024)).ok
    unsure = SeamDetector(NO_NET, boundary_evidence=_model(-3.0)).detect(image)
    assert not unsure.found and 'min_boundary_evidence' in unsure.reason
    off = SeamDetector(DetectorConfig(boundary_search=False, net_search=False),
                       boundary_evidence=_model(3.0)).detect(image)
    assert not off.found and off.detector != boundary_search.NAME


def test_two_boundaries_that_both_look_like_a_joint_are_refused():
    # three surfaces: more than one straight boundary, each as convincing as the other
    bright, _ = _touching(levels=(170.0, 110.0), seed=7)
    dark, _ = _touching(levels=(110.0, 65.0), seed=8)
    shift = 300
    image = np.concatenate([bright[:512 + shift // 2], dark[512 - shift // 2:]], axis=0)
    image = image[shift // 2:shift // 2 + 1024]
    found, _ = boundary_search.find_boundaries(image, DetectorConfig())
    assert len(found) >= 2
    result = SeamDetector(NO_NET, boundary_evidence=_model(3.0)).detect(image)
    assert not result.found and 'which one is the joint is not known' in result.reason


def test_a_tracked_boundary_keeps_its_confidence_and_follows_a_small_move():
    detector = SeamDetector(NO_NET, boundary_evidence=_model(3.0))
    image, _ = _touching(seed=5)
    prior = detector.detect(image)
    assert prior.found
    moved, line = _touching(seed=6)
    moved = np.roll(moved, 2, axis=0)                       # the plates moved 2 px down
    line = line + np.array([0, 2, 0, 2])
    tracked = detector.track(moved, prior)
    assert tracked.found and tracked.confidence == pytest.approx(prior.confidence)
    assert line_match(tracked.endpoints_px, line, (1280, 1024)).ok


def test_the_boundary_model_round_trips_beside_the_evidence_model(tmp_path):
    model = _model(1.5)
    path = save_confidence_map(ConfidenceMap((0.2, 0.8), (0.1, 0.9)), tmp_path / 'map.yaml',
                               boundary=model)
    assert load_evidence_model(path, key=BOUNDARY_KEY) == model
    assert load_evidence_model(path) is None
