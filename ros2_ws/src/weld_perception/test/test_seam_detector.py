"""seam_detector: the improved detector on rendered scenes with exact ground truth, the paper's
pipeline as the baseline, and results (never exceptions) for bad input."""

import numpy as np
import pytest

from weld_sim import scene_renderer as sr
from weld_perception.camera_model import load_camera_model
from weld_perception.paper_pipeline import PaperPipeline
from weld_perception.seam_detector import SeamDetector, seam_in_base
from weld_perception.seam_result import (JOINT_BUTT, JOINT_T, ORIENTATION_CURVED, SeamResult,
                                         classify_orientation)
from weld_perception.seam_metrics import seam_error

CAMERA = load_camera_model()
SCENES = {spec.name: spec for spec in sr.standard_scenes()}
POSITIVE = [name for name, spec in SCENES.items() if spec.has_seam]
NEGATIVE = [name for name, spec in SCENES.items() if not spec.has_seam]


@pytest.fixture(scope='module')
def frames():
    cache = {}

    def get(name, index=0):
        if (name, index) not in cache:
            cache[(name, index)] = sr.render_frame(SCENES[name], index)
        return cache[(name, index)]
    return get


@pytest.mark.parametrize('name', POSITIVE)
def test_centreline_within_targets_on_every_scene(frames, name):
    frame = frames(name)
    result = SeamDetector().detect(frame.image)
    assert result.found, result.reason
    err = seam_error(result.polyline_px, frame.seam_base, CAMERA)
    assert err.rms_m <= 0.1e-3, err
    assert err.max_m <= 0.3e-3, err
    assert err.coverage > 0.95, err                 # the joint's start and end, not a piece
    assert err.end_m < 3e-3, err
    assert result.orientation == frame.orientation
    assert result.gap_px == pytest.approx(frame.gap_px, abs=1.5)
    assert 0.3 < result.confidence <= 1.0


@pytest.mark.parametrize('name', NEGATIVE)
def test_negative_scenes_say_no_seam_with_a_reason(frames, name):
    for index in (0, 1):
        result = SeamDetector().detect(frames(name, index).image)
        assert not result.found
        assert len(result.reason) > 10
        assert result.polyline_px.shape == (0, 2)


def test_joint_type_t_and_butt(frames):
    assert SeamDetector().detect(frames('t_joint').image).joint_type == JOINT_T
    assert SeamDetector().detect(frames('vertical').image).joint_type == JOINT_BUTT


def test_flash_frame_still_finds_the_seam(frames):
    spec = SCENES['noisy_flash']
    index = next(i for i in range(12) if sr.render_frame(spec, i).flash)
    frame = frames('noisy_flash', index)
    result = SeamDetector().detect(frame.image)
    assert result.found, result.reason
    assert seam_error(result.polyline_px, frame.seam_base, CAMERA).max_m < 0.5e-3


def test_mono_input_gives_the_same_seam(frames):
    import cv2
    frame = frames('oblique')
    colour = SeamDetector().detect(frame.image)
    mono = SeamDetector().detect(cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY))
    assert mono.found
    assert np.max(np.abs(mono.polyline_px[[0, -1]] - colour.polyline_px[[0, -1]])) < 3.0


def test_calibrated_output_is_on_the_plate_in_base_link(frames):
    frame = frames('horizontal')
    result = SeamDetector().detect(frame.image)
    points, gap_m = seam_in_base(result, CAMERA)
    assert np.allclose(points[:, 2], CAMERA.plate_surface_z)
    assert gap_m == pytest.approx(frame.gap_m, abs=0.3e-3)
    assert np.linalg.norm(points[0, :2] - frame.seam_base[0, :2]) < 3e-3 or \
        np.linalg.norm(points[0, :2] - frame.seam_base[-1, :2]) < 3e-3


@pytest.mark.parametrize('angle', [0, 30, 60, 90, 120, 150])
def test_any_direction_on_a_simple_synthetic_image(angle):
    """A plain two-plate image (no renderer), gap 6 px, seam through the centre."""
    h, w = 480, 640
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    a = np.radians(angle)
    dist = -(u - w / 2) * np.sin(a) + (v - h / 2) * np.cos(a)
    along = (u - w / 2) * np.cos(a) + (v - h / 2) * np.sin(a)
    cover = np.clip(3.5 - np.abs(dist), 0, 1) * (np.abs(along) < 180)
    plates = (np.abs(along) < 180) & (np.abs(dist) < 150)
    img = np.where(plates, 150.0, 70.0) * (1 - cover) + 15 * cover
    img += np.random.default_rng(angle).normal(0, 2, img.shape)
    img = np.clip(img, 0, 255).astype(np.uint8)
    result = SeamDetector().detect(img)
    assert result.found, result.reason
    normal = np.array([-np.sin(a), np.cos(a)])
    across = (result.polyline_px - [w / 2, h / 2]) @ normal
    assert np.max(np.abs(across)) < 0.3
    assert result.length_px == pytest.approx(360, abs=12)


def test_paper_pipeline_runs_as_the_baseline(frames):
    clean = np.full((480, 640), 150, np.uint8)
    clean[237:243, :] = 20
    result = PaperPipeline().detect(clean)
    assert result.found and result.detector == 'paper'
    assert abs(result.polyline_px[:, 1].mean() - 239.5) < 1.5
    assert isinstance(PaperPipeline().detect(frames('horizontal').image).found, bool)


@pytest.mark.parametrize('image, words', [
    (np.zeros((0, 0), np.uint8), 'not an image'),
    (np.full((600, 800), 128, np.uint8), 'uniform'),
    (np.zeros((10, 10), np.uint8), 'too small'),
    (np.zeros((100, 100), np.float32), '8-bit'),
])
def test_bad_input_gives_a_reason_not_an_exception(image, words):
    result = SeamDetector().detect(image)
    assert not result.found and words in result.reason


def test_classify_orientation():
    assert classify_orientation(np.array([[0, 0], [100, 5]])) == 1
    assert classify_orientation(np.array([[0, 0], [5, 100]])) == 2
    assert classify_orientation(np.array([[0, 0], [100, 60]])) == 3
    assert classify_orientation(np.array([[0, 0], [50, 10], [100, 0]])) == ORIENTATION_CURVED


def test_marker_line_on_one_plate_is_not_a_joint_even_when_long_enough(frames):
    """The no_joint scene's black marker cut line looks like a narrow gap across its profile;
    it is rejected because plate continues on both sides past both of its ends."""
    from weld_perception.seam_detector import DetectorConfig
    detector = SeamDetector(DetectorConfig(min_length_frac=0.05))
    for index in (0, 1, 2):
        result = detector.detect(frames('no_joint', index).image)
        assert not result.found, result.polyline_px


def test_tracking_a_known_seam_matches_a_full_search(frames):
    first, second = frames('curved', 0), frames('curved', 1)
    detector = SeamDetector()
    prior = detector.detect(first.image)
    tracked = detector.track(second.image, prior)
    assert tracked.found and tracked.orientation == ORIENTATION_CURVED
    err = seam_error(tracked.polyline_px, second.seam_base, CAMERA)
    assert err.max_m <= 0.3e-3 and err.coverage > 0.95
    # a prior that is not in the image: tracking falls back to a full search
    wrong = SeamResult(found=True, polyline_px=np.array([[50.0, 50.0], [60.0, 900.0]]),
                       gap_px=5.0)
    again = detector.track(second.image, wrong)
    assert again.found
    assert seam_error(again.polyline_px, second.seam_base, CAMERA).max_m <= 0.3e-3


def test_a_large_photo_is_worked_at_camera_scale_and_answered_in_its_pixels(frames):
    import cv2
    frame = frames('oblique')
    big = cv2.resize(frame.image, (2560 * 3 // 2, 2048 * 3 // 2), interpolation=cv2.INTER_CUBIC)
    result = SeamDetector().detect(big)
    assert result.found, result.reason
    truth = (frame.seam_px + 0.5) * 3 - 0.5
    ends = result.polyline_px[[0, -1]]
    assert min(np.abs(ends - truth[[0, -1]]).max(), np.abs(ends - truth[[-1, 0]]).max()) < 12
    assert result.gap_px == pytest.approx(frame.gap_px * 3, rel=0.15)


@pytest.mark.parametrize('name', ['horizontal', 'vertical', 'oblique', 't_joint'])
def test_photo_like_variants_border_to_border_steep_gamma_and_light_ramp(frames, name):
    """A close crop (the joint runs from border to border, no table), a steep camera gamma
    that darkens and hardens the texture, and a 4:1 light ramp across the picture."""
    frame = frames(name)
    centre = frame.seam_px[len(frame.seam_px) // 2].astype(int)
    v0, u0 = max(0, centre[1] - 200), max(0, centre[0] - 250)
    crop = frame.image[v0:centre[1] + 200, u0:centre[0] + 250]
    gamma = np.clip((crop / 255.0) ** 1.8 * 120, 0, 255).astype(np.uint8)
    ramp = np.clip(crop * np.linspace(0.4, 1.6, crop.shape[1])[None, :, None], 0,
                   255).astype(np.uint8)
    truth = frame.seam_px - [u0, v0]
    refused = 0
    for variant in (crop, gamma, ramp):
        result = SeamDetector().detect(variant)
        if not result.found:
            # the seam network marks the scene's marker line more strongly than the gap in
            # one variant (vertical, gamma): no answer then, never the marker
            assert 'seam network marks another line' in result.reason, result.reason
            refused += 1
            continue
        # every detected point lies on the true centreline (in crop pixels)
        from weld_perception.seam_metrics import _nearest_on_polyline
        dist, _ = _nearest_on_polyline(result.polyline_px, truth)
        assert dist.max() < 1.5
        assert result.length_px > 0.8 * min(crop.shape[:2])
    assert refused <= 1
