"""seam_net (the learned map: its input, its model file) and net_search (the seam from a map)."""

import json
import math
import shutil
import threading

import cv2
import numpy as np
import pytest

from weld_perception import net_search, seam_net
from weld_perception.camera_model import config_dir
from weld_perception.confidence import EVIDENCE_FEATURES, NET_MODEL_FEATURES, EvidenceModel
from weld_perception.seam_detector import DetectorConfig, SeamDetector
from weld_perception.seam_metrics import line_match
from weld_perception.seam_result import SeamResult


class MapNet:
    """A SeamNet stand-in that returns a given map (net_search's input) at a given factor."""

    def __init__(self, prob: np.ndarray, factor: float):
        self.prob, self.factor = prob.astype(np.float32), factor

    def probability(self, image):
        return self.prob, self.factor


def _ridge_map(shape=(240, 320), lines=(((20.0, 40.0), (300.0, 200.0), 0.95),), sigma=1.0):
    """A map with Gaussian ridges of height p along each (start, end, p) [map px]."""
    h, w = shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    prob = np.zeros(shape)
    for a, b, p in lines:
        a, b = np.array(a), np.array(b)
        d = (b - a) / np.linalg.norm(b - a)
        t = np.clip((uu - a[0]) * d[0] + (vv - a[1]) * d[1], 0.0, np.linalg.norm(b - a))
        dist = np.hypot(uu - (a[0] + t * d[0]), vv - (a[1] + t * d[1]))
        prob = np.maximum(prob, p * np.exp(-0.5 * (dist / sigma) ** 2))
    return prob


def test_net_input_is_the_same_for_a_dim_and_a_bright_exposure_of_a_scene():
    rng = np.random.default_rng(3)
    ramp = np.linspace(0.2, 1.0, 1280)[None, :] * np.ones((1024, 1))
    scene = ramp * cv2.GaussianBlur(rng.uniform(0.5, 1.0, (1024, 1280)), (0, 0), 2.0)
    dim = np.clip(60.0 * scene, 0, 255).astype(np.uint8)
    bright = np.clip(180.0 * scene, 0, 255).astype(np.uint8)
    x_dim, f_dim = seam_net.net_input(dim)
    x_bright, f_bright = seam_net.net_input(bright)
    assert x_dim.shape == (256, 320) and f_dim == pytest.approx(4.0)
    assert abs(float(x_dim.mean())) < 1e-4 and float(x_dim.std()) == pytest.approx(1.0, abs=1e-3)
    # the log takes the exposure out, up to the offset that keeps the black from being noise
    assert float(np.corrcoef(x_dim.ravel(), x_bright.ravel())[0, 1]) > 0.99


def test_net_input_does_not_enlarge_a_small_image_and_pads_to_the_halvings():
    x, factor = seam_net.net_input(np.full((150, 203, 3), 90, np.uint8))
    assert x.shape == (150, 203) and factor == 1.0
    assert np.allclose(x, 0.0, atol=1e-5)            # a flat image: no spread to divide by
    p = seam_net.padded(x)
    assert p.shape == (152, 208)


def _find_seams(image, net, cfg):
    return net_search.find_seams(image, net_search.net_map(image, net, cfg), cfg)


def test_a_straight_ridge_is_the_seam_in_the_images_pixels():
    prob = _ridge_map()
    found, _ = _find_seams(np.zeros((960, 1280), np.uint8), MapNet(prob, 4.0),
                           DetectorConfig())
    assert len(found) == 1
    result, features = found[0]
    assert result.found and result.detector == net_search.NAME
    truth = (np.array([20.0, 40.0, 300.0, 200.0]) + 0.5) * 4.0 - 0.5
    assert line_match(result.endpoints_px, truth, (1280, 960)).ok
    assert features['n_mean_p'] > 0.8 and features['n_frac'] == 1.0
    assert features['n_rival'] == 0.0
    assert features['n_length'] == pytest.approx(math.hypot(280, 160) / 320, abs=0.02)


_TWO = (((20.0, 40.0), (300.0, 200.0), 0.95), ((20.0, 200.0), (300.0, 60.0), 0.8))


def test_two_like_ridges_are_both_contenders_and_a_weak_map_gives_none():
    found, _ = _find_seams(np.zeros((240, 320), np.uint8),
                           MapNet(_ridge_map(lines=_TWO), 1.0), DetectorConfig())
    assert len(found) == 2
    (first, f1), (second, f2) = found
    assert line_match(first.endpoints_px, [20.0, 40.0, 300.0, 200.0], (320, 240)).ok
    assert line_match(second.endpoints_px, [20.0, 200.0, 300.0, 60.0], (320, 240)).ok
    # each weighs the other: the weaker one's rival is stronger than itself
    assert 0.6 <= f1['n_rival'] < 1.0 < f2['n_rival'] == pytest.approx(1.0 / f1['n_rival'])
    weak = _ridge_map(lines=(((20.0, 40.0), (300.0, 200.0), 0.3),))
    found, reason = _find_seams(np.zeros((240, 320), np.uint8), MapNet(weak, 1.0),
                                DetectorConfig())
    assert found == [] and 'marks no straight line' in reason


def test_of_two_lines_of_the_network_the_likelier_is_reported_and_two_likely_ones_none():
    image = np.zeros((240, 320), np.uint8)
    net = MapNet(_ridge_map(lines=_TWO), 1.0)
    # P(right) falls with n_rival: the stronger ridge wins
    rival = EvidenceModel(features=('n_rival',), mean=(0.0,), scale=(1.0,), weights=(-4.0,),
                          bias=4.0)
    detector = SeamDetector(net=net, net_evidence=rival)
    result = detector._learned(image)
    assert result.found and line_match(result.endpoints_px, [20.0, 40.0, 300.0, 200.0],
                                       (320, 240)).ok, result.reason
    assert result.confidence == pytest.approx(rival.probability({'n_rival': 0.8 / 0.95}),
                                              abs=0.05)
    both = SeamDetector(net=net, net_evidence=_constant(0.9, 'n_mean_p'))._learned(image)
    assert not both.found
    assert 'two distinct lines of the seam network each look like a joint' in both.reason
    weak = SeamDetector(net=net, net_evidence=_constant(0.3, 'n_mean_p'))._learned(image)
    assert not weak.found and 'best P(right) 0.30 < min_net_evidence 0.6' in weak.reason
    assert weak.reason.startswith('lines of the seam network: 2 found')


def test_a_rival_line_below_min_net_evidence_but_at_net_rival_evidence_leaves_no_seam():
    image = np.zeros((240, 320), np.uint8)
    net = MapNet(_ridge_map(lines=_TWO), 1.0)
    # the stronger ridge at P(right) ~0.7, the weaker at ~0.45: only the first could be
    # reported (min_net_evidence 0.6), but the second is likely enough that which of the
    # two is the joint is not known (net_rival_evidence 0.4)
    close = EvidenceModel(features=('n_rival',), mean=(0.0,), scale=(1.0,), weights=(-3.0,),
                          bias=3.4)
    found, _ = _find_seams(image, net, DetectorConfig())
    p_best, p_rival = sorted((close.probability(f) for _, f in found), reverse=True)
    assert 0.4 <= p_rival < 0.6 <= p_best
    refused = SeamDetector(net=net, net_evidence=close)._learned(image)
    assert not refused.found
    assert f'and {p_rival:.2f}: at least net_rival_evidence 0.4 and half the first\'s): which ' \
        'one is the joint is not known' in refused.reason
    alone = SeamDetector(DetectorConfig(net_rival_evidence=0.6), net=net,
                         net_evidence=close)._learned(image)
    assert alone.found and alone.confidence == pytest.approx(p_best)
    assert line_match(alone.endpoints_px, [20.0, 40.0, 300.0, 200.0], (320, 240)).ok
    # a rival needs half the first's P(right) too: 0.42 beside 0.95 is none
    n_best, n_rival = sorted(f['n_rival'] for _, f in found)

    def logit(p):
        return math.log(p / (1 - p))
    w = (logit(0.42) - logit(0.95)) / (n_rival - n_best)
    clear = EvidenceModel(features=('n_rival',), mean=(n_best,), scale=(1.0,), weights=(w,),
                          bias=logit(0.95))
    kept = SeamDetector(net=net, net_evidence=clear)._learned(image)
    assert kept.found and kept.confidence == pytest.approx(0.95)
    assert line_match(kept.endpoints_px, [20.0, 40.0, 300.0, 200.0], (320, 240)).ok


def test_a_short_ridge_is_no_joint():
    prob = _ridge_map(lines=(((100.0, 100.0), (140.0, 110.0), 0.95),))
    found, reason = _find_seams(np.zeros((240, 320), np.uint8), MapNet(prob, 1.0),
                                DetectorConfig())
    assert found == [] and 'shorter than the minimum joint' in reason


def test_the_model_file_runs_through_cv2_dnn_on_every_image_shape():
    net = seam_net.load_seam_net()
    assert net.info['net_side'] == seam_net.NET_SIDE
    for shape in ((480, 640), (1080, 1920), (1600, 1200, 3), (151, 202)):
        image = np.random.default_rng(1).integers(0, 255, shape, dtype=np.uint8)
        prob, factor = net.probability(image)
        assert prob.shape == seam_net.net_input(image)[0].shape
        assert np.all((prob >= 0) & (prob <= 1)) and factor >= 1.0


def test_a_missing_corrupt_or_mismatched_model_file_is_an_error_naming_it(tmp_path):
    with pytest.raises(seam_net.SeamNetError, match='does not exist'):
        seam_net.load_seam_net(tmp_path / 'none.onnx')
    onnx = tmp_path / 'net.onnx'
    shutil.copy(config_dir() / seam_net.MODEL_FILE, onnx)
    meta = json.loads((config_dir() / seam_net.MODEL_FILE).with_suffix('.json').read_text())
    onnx.with_suffix('.json').write_text('{not json')
    with pytest.raises(seam_net.SeamNetError, match='not readable JSON'):
        seam_net.load_seam_net(onnx)
    onnx.with_suffix('.json').write_text(json.dumps(dict(meta, net_side=256)))
    with pytest.raises(seam_net.SeamNetError, match='net_side 256'):
        seam_net.load_seam_net(onnx)
    onnx.with_suffix('.json').write_text(json.dumps(meta))
    onnx.write_bytes(onnx.read_bytes()[:1000])
    with pytest.raises(seam_net.SeamNetError, match='not a model OpenCV can read'):
        seam_net.load_seam_net(onnx)


def test_the_detector_runs_without_the_net_search_when_told():
    detector = SeamDetector(DetectorConfig(net_search=False))
    assert detector.net is None and detector.net_evidence is None
    assert SeamDetector().net is not None


def test_the_network_on_its_own_thread_gives_the_same_map_and_answer_and_raises_its_error():
    net = seam_net.load_seam_net()
    image = _touching()[0]
    cfg = DetectorConfig()
    pending = net_search.MapOnThread(image, net, cfg)
    alone = net_search.net_map(image, net, cfg)     # meanwhile: waits for the net's lock
    beside = pending.result()
    assert np.array_equal(beside.prob, alone.prob) and beside.factor == alone.factor
    assert [(r.p0.tolist(), r.p1.tolist(), r.mean_p) for r in beside.ridges] == \
        [(r.p0.tolist(), r.p1.tolist(), r.mean_p) for r in alone.ridges]

    class Seen(MapNet):
        """Records the thread it runs on."""

        def probability(self, image):
            self.thread = threading.current_thread().name
            return super().probability(image)

    seen = Seen(beside.prob, beside.factor)
    answers = []
    for threaded, thread in ((True, 'seam_net_forward'), (False, 'MainThread')):
        detector = SeamDetector(DetectorConfig(net_thread=threaded), net=seen,
                                net_evidence=_constant(0.7, 'n_mean_p'))
        answers.append(detector.detect(image))
        assert seen.thread == thread
    assert answers[0].found and answers[0].detector == net_search.NAME, answers[0].reason
    assert answers[0].reason == answers[1].reason
    assert np.array_equal(answers[0].polyline_px, answers[1].polyline_px)

    class Broken(MapNet):
        def probability(self, image):
            raise seam_net.SeamNetError('the forward pass failed')

    with pytest.raises(seam_net.SeamNetError, match='the forward pass failed'):
        net_search.MapOnThread(image, Broken(beside.prob, 4.0), cfg).result()


def _touching(shift_px=0.0, seed=1):
    """Two plates of unlike grey that touch along a line at 20 deg through the middle of a
    1280 x 1024 image (no gap, no dark line), sensor noise; and the true line."""
    w, h = 1280, 1024
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    a = math.radians(20.0)
    d, n = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    c = np.array([w / 2.0, h / 2.0 + shift_px])
    side = np.clip(0.5 + (uu - c[0]) * n[0] + (vv - c[1]) * n[1], 0.0, 1.0)
    img = 150.0 * (1 - side) + 95.0 * side
    img += np.random.default_rng(seed).normal(0.0, 4.0, img.shape)
    t = 0.45 * min(w, h)
    return np.clip(img, 0, 255).astype(np.uint8), np.concatenate([c - t * d, c + t * d])


def test_touching_plates_without_a_dark_line_are_found_by_the_net_search_and_tracked():
    # the shipped network on a drawn scene; its evidence model is fitted on rendered photos,
    # and what it makes of a scene this plain (P(right) 0.55-0.6, border to border, no table
    # in view) is not what is tested here: a fixed P(right) of 0.7
    detector = SeamDetector(net_evidence=_constant(0.7, 'n_mean_p'))
    image, line = _touching()
    # the gap and line searches see no dark line here
    assert not detector._verified(image, detector._detect_native(image)).found
    result = detector.detect(image)
    assert result.found and result.detector == net_search.NAME, result.reason
    assert line_match(result.endpoints_px, line, (1280, 1024)).ok
    assert result.confidence == pytest.approx(0.7)
    moved, moved_line = _touching(shift_px=2.0, seed=2)
    tracked = detector.track(moved, result)
    assert tracked.found and tracked.detector == net_search.NAME
    assert tracked.confidence == pytest.approx(result.confidence)
    assert line_match(tracked.endpoints_px, moved_line, (1280, 1024)).ok
    gone = net_search.track_seam(np.full((1024, 1280), 120, np.uint8), result,
                                 detector.config)
    assert not gone.found and 'no longer seen' in gone.reason


def _constant(p: float, feature: str) -> EvidenceModel:
    """An evidence model that gives P(right) p whatever it sees."""
    return EvidenceModel(features=(feature,), mean=(0.0,), scale=(1.0,), weights=(0.0,),
                         bias=math.log(p / (1.0 - p)))


def _two_gaps(second_ends_at: int = 1280):
    """Plates with two straight dark lines in a 1280 x 1024 image: a wide, dark gap across it
    at v = 300 (what the gap search takes) and a narrower, fainter one at v = 700 from the
    left border to u = second_ends_at (a marker line on the plate when that is inside)."""
    rng = np.random.default_rng(4)
    img = np.full((1024, 1280), 150.0) + rng.normal(0.0, 3.0, (1024, 1280))
    img[296:305] = 40.0
    img[697:702, :second_ends_at] = 90.0
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize('p_net, expect', [(0.95, 'net'), (0.3, 'none')])
def test_a_line_the_network_marks_longer_and_more_strongly_replaces_the_gap_searchs(
        p_net, expect):
    image = _two_gaps()
    # the map (factor 4): the fainter gap is a long strong ridge, the dark one a weaker one
    prob = _ridge_map((256, 320), lines=(((2.0, 174.9), (317.0, 174.9), 0.95),
                                         ((2.0, 74.9), (317.0, 74.9), 0.6)))
    kept = SeamDetector(evidence=_constant(0.9, EVIDENCE_FEATURES[0]), net=MapNet(prob, 4.0),
                        net_evidence=_constant(p_net, 'n_mean_p'))
    alone = kept._verified(image, kept._detect_native(image))
    assert alone.found and abs(alone.endpoints_px[1] - 300.0) < 2.0, alone.reason
    result = kept.detect(image)
    weighed = kept.net_candidates(image)    # what the net model weighs (and is fitted on)
    assert len(weighed) == 1 and abs(weighed[0][0].endpoints_px[1] - 699.0) < 2.0
    assert set(NET_MODEL_FEATURES) <= set(weighed[0][1])
    if expect == 'net':
        assert result.found and result.detector == net_search.NAME, result.reason
        assert abs(result.endpoints_px[1] - 699.0) < 2.0
        assert abs(result.endpoints_px[3] - 699.0) < 2.0
        assert result.confidence == pytest.approx(0.95)
        assert 'preferred to the line' in result.reason
    else:
        assert not result.found
        assert 'marks another line longer and more strongly' in result.reason
        assert 'which one is the joint is not known' in result.reason
    # the network agrees (the dark gap is its strongest ridge), or is not asked: the gap stands
    agree = _ridge_map((256, 320), lines=(((2.0, 74.9), (317.0, 74.9), 0.95),
                                          ((2.0, 174.9), (317.0, 174.9), 0.6)))
    for detector in (SeamDetector(evidence=kept.evidence, net=MapNet(agree, 4.0),
                                  net_evidence=kept.net_evidence),
                     SeamDetector(DetectorConfig(net_check=False), evidence=kept.evidence,
                                  net=MapNet(prob, 4.0), net_evidence=kept.net_evidence)):
        same = detector.detect(image)
        assert same.found and np.allclose(same.endpoints_px, alone.endpoints_px)
    assert SeamDetector(evidence=kept.evidence, net=MapNet(agree, 4.0),
                        net_evidence=kept.net_evidence).net_candidates(image) is None


def test_the_network_prefers_a_ridge_only_when_it_beats_the_answers_in_length_and_p():
    def ridge(v, length, p):
        return net_search.Ridge(p0=np.array([10.0, v]), p1=np.array([10.0 + length, v]),
                                mean_p=p, frac=1.0, rms=0.1, width=2.0)

    def answer(v):          # a found line at map row v, in image px (factor 4)
        return SeamResult(found=True, polyline_px=np.array([[42.0, 4 * v + 1.5],
                                                            [1002.0, 4 * v + 1.5]]))

    def preferred(cands, found):
        own = net_search.own_ridge(cands, found, 4.0, (256, 320))
        return own, net_search.preferred_ridge(cands, own) if own is not None else None

    strong, weak, short_strong = ridge(50, 280, 0.9), ridge(150, 250, 0.7), ridge(200, 100, 0.95)
    cands = [strong, weak, short_strong]
    assert preferred(cands, answer(150)) == (weak, strong)
    assert preferred(cands, answer(50)) == (strong, None)
    # longer but fainter than the answer's ridge: no preference
    assert preferred([ridge(50, 280, 0.6), weak], answer(150)) == (weak, None)
    # the answer on no ridge (the map does not see it), or 3 deg off but on it
    assert preferred(cands, answer(100)) == (None, None)
    tilted = SeamResult(found=True, polyline_px=np.array([[42.0, 601.5], [1002.0, 651.8]]))
    assert preferred(cands, tilted) == (weak, strong)


def test_a_line_the_network_prefers_that_runs_into_a_plate_leaves_the_joint_unknown():
    """A marker line from the border to the middle of a plate: the network marks it strongly
    (it does, on a crop of the standard scenes' marker), and a line that the plate's surface
    runs on past is a marker or a joint that ends where one plate does: no answer."""
    image = _two_gaps(second_ends_at=900)
    prob = _ridge_map((256, 320), lines=(((2.0, 174.9), (224.0, 174.9), 0.95),
                                         ((2.0, 74.9), (317.0, 74.9), 0.55)))
    detector = SeamDetector(evidence=_constant(0.9, EVIDENCE_FEATURES[0]),
                            net=MapNet(prob, 4.0), net_evidence=_constant(0.95, 'n_mean_p'))
    ridges = net_search.ridges(prob.astype(np.float32), 0.5, 0.12)
    gap = detector._verified(image, detector._detect_native(image))
    own = net_search.own_ridge(ridges, gap, 4.0, prob.shape)
    assert gap.found and net_search.preferred_ridge(ridges, own) is not None
    result = detector.detect(image)
    assert not result.found
    assert 'runs into a plate past one end' in result.reason, result.reason
    assert detector.net_candidates(image) is None


def test_a_straight_line_the_network_marks_no_ridge_along_is_not_taken_for_the_joint():
    image = _two_gaps()
    detector = SeamDetector(evidence=_constant(0.9, EVIDENCE_FEATURES[0]),
                            net=MapNet(np.zeros((256, 320)), 4.0),
                            net_evidence=_constant(0.95, 'n_mean_p'))
    gap = detector._verified(image, detector._detect_native(image))
    assert gap.found
    result = detector.detect(image)
    assert not result.found and 'marks no straight ridge along it' in result.reason
    assert detector.net_candidates(image) == []     # the net search's lines: none
