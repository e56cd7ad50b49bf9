"""confidence: isotonic map from raw confidence to the probability of being right."""

import cv2
import numpy as np
import pytest

from weld_perception.confidence import (EVIDENCE_FEATURES, ConfidenceMap, ConfidenceMapError,
                                        EvidenceModel, fit_evidence_model, fit_isotonic,
                                        load_confidence_map, load_evidence_model,
                                        save_confidence_map, seam_evidence)
from weld_perception.seam_detector import DetectorConfig, SeamDetector
from weld_perception.seam_result import SeamResult


def test_fit_recovers_a_known_monotone_reliability():
    rng = np.random.default_rng(3)
    raw = rng.uniform(0, 1, 4000)
    p_true = 0.2 + 0.7 * raw ** 2                  # an over-confident detector
    right = rng.random(4000) < p_true
    cmap = fit_isotonic(raw, right, 'synthetic', min_block=50)
    assert np.all(np.diff(cmap.raw) > 0) and np.all(np.diff(cmap.probability) >= 0)
    grid = np.linspace(0.05, 0.95, 19)
    assert np.max(np.abs(cmap.apply(grid) - (0.2 + 0.7 * grid ** 2))) < 0.08
    assert cmap.apply(0.9) < 0.9                   # the raw 0.9 was right less often


def test_apply_clips_and_takes_scalars_and_arrays():
    cmap = ConfidenceMap((0.2, 0.8), (0.1, 0.9))
    assert cmap.apply(-1.0) == pytest.approx(0.1) and cmap.apply(2.0) == pytest.approx(0.9)
    assert cmap.apply(0.5) == pytest.approx(0.5)
    np.testing.assert_allclose(cmap.apply([0.2, 0.8]), [0.1, 0.9])


def test_small_blocks_are_pooled():
    cmap = fit_isotonic([0.1, 0.2, 0.3, 0.9], [False, True, False, True], min_block=5)
    assert len(cmap.raw) == 1 and cmap.probability[0] == pytest.approx(0.5)


def test_round_trip_through_yaml(tmp_path):
    cmap = ConfidenceMap((0.1, 0.5, 0.9), (0.05, 0.4, 0.97), 'test')
    path = save_confidence_map(cmap, tmp_path / 'map.yaml', comment='fitted by a test')
    assert load_confidence_map(path) == cmap


def test_bad_maps_are_refused_with_the_values(tmp_path):
    with pytest.raises(ConfidenceMapError, match='must increase'):
        ConfidenceMap((0.5, 0.4), (0.1, 0.2))
    with pytest.raises(ConfidenceMapError, match=r'\[0, 1\]'):
        ConfidenceMap((0.5,), (1.5,))
    with pytest.raises(ConfidenceMapError, match='2 knots and 1'):
        ConfidenceMap((0.1, 0.2), (0.3,))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('raw: [0.1]\n')
    with pytest.raises(ConfidenceMapError, match='probability'):
        load_confidence_map(bad)
    with pytest.raises(ConfidenceMapError, match='cannot read'):
        load_confidence_map(tmp_path / 'missing.yaml')
    with pytest.raises(ConfidenceMapError, match='0 confidences'):
        fit_isotonic([], [])


def test_the_committed_map_loads_and_is_a_probability():
    cmap = load_confidence_map()
    assert 'not the hard set' in cmap.fitted_on           # the whole hard set is held out
    grid = np.linspace(0, 1, 11)
    p = cmap.apply(grid)
    assert np.all(np.diff(p) >= 0) and p.min() >= 0 and p.max() <= 1


def test_evidence_model_fit_recovers_the_informative_feature(tmp_path):
    rng = np.random.default_rng(5)
    evidence = [{k: float(rng.normal()) for k in EVIDENCE_FEATURES} for _ in range(600)]
    right = [rng.random() < 1 / (1 + np.exp(-2.0 * e['blob_max'])) for e in evidence]
    model = fit_evidence_model(evidence, right, 'synthetic', l2=1.0)
    weights = dict(zip(model.features, model.weights))
    assert weights['blob_max'] > 1.0
    assert max(abs(v) for k, v in weights.items() if k != 'blob_max') < 0.5
    hi, lo = dict(evidence[0], blob_max=2.0), dict(evidence[0], blob_max=-2.0)
    assert model.probability(hi) > 0.8 > 0.2 > model.probability(lo)
    path = save_confidence_map(ConfidenceMap((0.5,), (0.5,)), tmp_path / 'm.yaml',
                               evidence=model)
    assert load_evidence_model(path).probability(hi) == pytest.approx(model.probability(hi),
                                                                      abs=1e-5)
    assert load_confidence_map(path) == ConfidenceMap((0.5,), (0.5,))


def test_evidence_model_refuses_bad_values():
    with pytest.raises(ConfidenceMapError, match='unknown features'):
        EvidenceModel(('colour',), (0.0,), (1.0,), (1.0,), 0.0)
    with pytest.raises(ConfidenceMapError, match='scales > 0'):
        EvidenceModel(('raw',), (0.0,), (0.0,), (1.0,), 0.0)
    with pytest.raises(ConfidenceMapError, match='both outcomes'):
        fit_evidence_model([{k: 0.0 for k in EVIDENCE_FEATURES}] * 5, [True] * 5)


def test_seam_evidence_of_a_line_between_two_plates_and_beside_a_table():
    rng = np.random.default_rng(1)
    image = np.clip(120 + rng.normal(0, 3, (480, 640)), 0, 255).astype(np.uint8)
    image[:, 318:322] = 30                                        # a gap between two plates
    seam = SeamResult(found=True, polyline_px=np.array([[320.0, 476.0], [320.0, 3.0]]),
                      gap_px=4.0, confidence=0.9, detector='seam_detector')
    ev = seam_evidence(image, seam)
    assert set(ev) == set(EVIDENCE_FEATURES)
    assert ev['d_near'] < 0.05 and ev['ends_inside'] == 0 and ev['line_model'] == 0.0
    holes = image.copy()
    for v in range(20, 480, 40):                                  # a perforated table, right
        for u in range(360, 640, 40):
            cv2.circle(holes, (u, v), 8, 20, -1)
    assert seam_evidence(holes, seam)['blob_asym'] > ev['blob_asym'] + 0.5


def test_the_committed_evidence_model_loads_and_the_detector_applies_it():
    model = load_evidence_model()
    assert model is not None and 'not the hard set' in model.fitted_on
    assert SeamDetector().evidence == model
    assert SeamDetector(DetectorConfig(evidence_model=False)).evidence is None
