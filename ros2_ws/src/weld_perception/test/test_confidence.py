"""confidence: isotonic map from raw confidence to the probability of being right."""

import numpy as np
import pytest

from weld_perception.confidence import (ConfidenceMap, ConfidenceMapError, fit_isotonic,
                                        load_confidence_map, save_confidence_map)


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
    assert 'training half' in cmap.fitted_on
    grid = np.linspace(0, 1, 11)
    p = cmap.apply(grid)
    assert np.all(np.diff(p) >= 0) and p.min() >= 0 and p.max() <= 1
