"""line_search, the general detector for photographs, on synthetic scenes that are not the
renderer's: touching textured plates with only a thin crease between them, uneven light,
colour or mono, 640x480 to 4K, and the things that are not joints (a shadow cast beside one
plate's edge, a soft shading boundary, a line drawn on one plate)."""

import math

import cv2
import numpy as np
import pytest

from weld_perception import line_search
from weld_perception.seam_detector import DetectorConfig, SeamDetector
from weld_perception.seam_result import JOINT_UNKNOWN


def line_distance(result, p0, p1) -> float:
    """Largest distance [px] of the two true points from the detected line."""
    (u1, v1), (u2, v2) = result.polyline_px[0], result.polyline_px[-1]
    n = math.hypot(u2 - u1, v2 - v1)
    return max(abs((u2 - u1) * (v1 - y) - (u1 - x) * (v2 - v1)) / n for x, y in (p0, p1))


def touching_plates(width: int, height: int, angle_deg: float = 8.0, crease: float = 0.5,
                    seed: int = 0, colour: bool = True):
    """Two textured plates meeting along a line through the image centre at angle_deg from the
    v axis, with no gap: only a thin crease (crease x the plate's level, 3 px wide at 1280 px,
    i.e. the same fraction of any image), a lamp-like light falloff from the top left, noise;
    the image and two true centreline points."""
    rng = np.random.default_rng(seed)
    scale = max(width, height) / 1280.0
    vv, uu = np.mgrid[0:height, 0:width].astype(np.float32)
    a = math.radians(angle_deg)
    centre = np.array([width / 2.0, height / 2.0])
    d = np.array([math.sin(a), math.cos(a)])
    n = np.array([d[1], -d[0]])
    across = (uu - centre[0]) * n[0] + (vv - centre[1]) * n[1]
    # plate texture: blurred noise (rust, mill scale) at a size proportional to the image
    tex = cv2.GaussianBlur(rng.normal(0, 1, (height, width)).astype(np.float32), (0, 0),
                           3.0 * scale)
    tex /= max(float(tex.std()), 1e-6)
    left = 140.0 * (1 + 0.08 * tex)
    right = 95.0 * (1 + 0.10 * tex)
    img = np.where(across < 0, left, right)
    crease_w = 3.0 * scale
    dip = 1.0 - (1.0 - crease) * np.exp(-0.5 * (across / (0.5 * crease_w)) ** 2)
    img = img * dip
    light = 0.35 + 0.9 * np.exp(-((uu / width) ** 2 + (vv / height) ** 2) / 0.6)
    img = img * light + rng.normal(0, 2.0, img.shape)
    img = np.clip(img, 0, 255).astype(np.uint8)
    half = 0.45 * min(width, height)
    p0, p1 = centre - half * d, centre + half * d
    if colour:
        img = cv2.merge([(img * 0.85).astype(np.uint8), img, np.clip(img * 1.1, 0, 255).astype(
            np.uint8)])
    return img, p0, p1


@pytest.mark.parametrize('size', [(640, 480), (1280, 1024), (3840, 2160)])
def test_touching_plates_found_at_any_size(size):
    image, p0, p1 = touching_plates(*size)
    result = SeamDetector().detect(image)
    assert result.found, result.reason
    tol = 2.0 * max(size) / 1280.0
    assert line_distance(result, p0, p1) <= tol
    # the confidence is the evidence model's P(right) (fitted on rendered scenes): reported,
    # not refused; at 4K this synthetic crease gets ~0.3
    assert result.confidence >= DetectorConfig().min_evidence
    assert result.length_px >= 0.6 * np.hypot(*(p1 - p0))


def test_mono_and_colour_give_the_same_seam():
    colour, p0, p1 = touching_plates(1024, 768, colour=True)
    mono = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
    a, b = SeamDetector().detect(colour), SeamDetector().detect(mono)
    assert a.found and b.found
    assert line_distance(b, a.polyline_px[0], a.polyline_px[-1]) < 0.5


def test_jpeg_artefacts_and_dim_light():
    image, p0, p1 = touching_plates(1024, 768, angle_deg=-30.0, seed=3)
    dim = (image.astype(np.float32) * 0.3).astype(np.uint8)
    ok, buf = cv2.imencode('.jpg', dim, [cv2.IMWRITE_JPEG_QUALITY, 30])
    result = SeamDetector().detect(cv2.imdecode(buf, cv2.IMREAD_COLOR))
    assert result.found, result.reason
    assert line_distance(result, p0, p1) <= 2.0


def test_a_faint_crease_has_lower_confidence_than_a_clear_one():
    clear = SeamDetector().detect(touching_plates(1024, 768, crease=0.45, seed=5)[0])
    faint = SeamDetector().detect(touching_plates(1024, 768, crease=0.62, seed=5)[0])
    assert clear.found
    raw = SeamDetector(DetectorConfig(evidence_model=False))
    clear = raw.detect(touching_plates(1024, 768, crease=0.45, seed=5)[0])
    faint = raw.detect(touching_plates(1024, 768, crease=0.62, seed=5)[0])
    assert clear.found
    assert not faint.found or faint.confidence < clear.confidence


def plate_with_shadow(width: int = 1024, height: int = 768, seed: int = 1):
    """A bright plate on a darker table, its right edge casting a shadow: sharp at the edge,
    fading linearly into the table over 3 % of the image width (no joint anywhere)."""
    rng = np.random.default_rng(seed)
    vv, uu = np.mgrid[0:height, 0:width].astype(np.float32)
    edge = 0.55 * width + 0.05 * (vv - height / 2)
    table = np.full((height, width), 80.0, np.float32)
    ramp = np.clip((uu - edge) / (0.03 * width), 0, 1)
    table = table * (0.45 + 0.55 * ramp)
    plate = 150.0 + 6.0 * cv2.GaussianBlur(rng.normal(0, 1, (height, width)).astype(
        np.float32), (0, 0), 2.0)
    inside = (uu < edge) & (vv > 0.1 * height) & (vv < 0.9 * height) & (uu > 0.15 * width)
    img = np.where(inside, plate, np.where(uu < edge, 80.0, table))
    img = img + rng.normal(0, 2.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_shadow_beside_a_plate_edge_is_not_a_joint():
    result = SeamDetector(DetectorConfig(min_length_frac=0.1)).detect(plate_with_shadow())
    assert not result.found, result.polyline_px


def test_soft_shading_boundary_and_texture_are_not_a_joint():
    rng = np.random.default_rng(2)
    vv, uu = np.mgrid[0:768, 0:1024].astype(np.float32)
    shade = 60.0 + 80.0 / (1.0 + np.exp(-(uu - 300.0) / 12.0))
    tex = cv2.GaussianBlur(rng.normal(0, 1, shade.shape).astype(np.float32), (0, 0), 1.5)
    image = np.clip(shade * (1 + 0.05 * tex) + rng.normal(0, 3, shade.shape), 0, 255)
    result = SeamDetector().detect(image.astype(np.uint8))
    assert not result.found, result.polyline_px


def test_line_drawn_on_one_plate_is_not_a_joint():
    rng = np.random.default_rng(4)
    image = np.clip(120 + rng.normal(0, 3, (768, 1024)), 0, 255).astype(np.uint8)
    cv2.line(image, (300, 200), (700, 560), 60, 3, cv2.LINE_AA)
    result = SeamDetector(DetectorConfig(min_length_frac=0.1)).detect(image)
    assert not result.found
    assert 'one plate' in result.reason or 'marker' in result.reason


def test_result_of_the_line_search_is_complete():
    image, p0, p1 = touching_plates(1280, 1024)
    result = line_search.find_seam(image, DetectorConfig())
    assert result.found and result.detector == line_search.NAME
    assert result.joint_type == JOINT_UNKNOWN
    assert result.edges_px is not None and result.gap_px > 0
    assert 0.0 <= result.confidence <= 1.0
    # ordered start to end, within the image
    assert np.all(result.polyline_px >= 0) and np.all(result.polyline_px[:, 0] <= 1279)


def test_tracking_a_line_search_seam_keeps_it_and_notices_when_it_is_gone():
    image, p0, p1 = touching_plates(1280, 1024, seed=7)
    detector = SeamDetector()
    first = line_search.find_seam(image, detector.config)
    assert first.found
    again = detector.track(image, first)
    assert again.found and again.detector == line_search.NAME
    assert np.max(np.abs(again.polyline_px - first.polyline_px)) < 1.0
    assert line_distance(again, p0, p1) <= 2.0
    blank = np.full_like(image, 90)
    gone = detector.track(blank, first)
    assert not gone.found


def plates_crossing_part_of_the_view(joint_px: int, seed: int = 3):
    """Two plates on a dark table, in a band joint_px high across a 1280 x 1024 image, with a
    dark gap between them from the band's top edge to its bottom: a joint that crosses only
    part of the image and ends where the plates do."""
    rng = np.random.default_rng(seed)
    img = np.full((1024, 1280), 45.0)
    top = 512 - joint_px // 2
    img[top:top + joint_px, 300:650] = 135.0
    img[top:top + joint_px, 650:1000] = 125.0
    img[top:top + joint_px, 648:653] = 70.0
    img += rng.normal(0, 3.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_a_joint_across_a_quarter_of_the_view_is_found_and_the_minimum_does_not_set_confidence():
    """The shortest joint is min_length_frac of the short side (0.25: 256 px at 1024); a joint
    of 280 px is found, and refused at 0.3. The line search's raw confidence of a line long
    enough either way does not follow the minimum: the evidence models are fitted on it."""
    short = plates_crossing_part_of_the_view(280)
    assert DetectorConfig().min_length_frac == 0.25
    found = SeamDetector().detect(short)
    assert found.found and abs(found.polyline_px[0][0] - 650.0) < 2.0, found.reason
    refused = SeamDetector(DetectorConfig(min_length_frac=0.3)).detect(short)
    assert not refused.found and 'minimum joint length' in refused.reason
    longer = plates_crossing_part_of_the_view(420)
    raw = [line_search.find_seam(longer, DetectorConfig(min_length_frac=f)) for f in (0.25, 0.3)]
    assert all(r.found for r in raw)
    assert raw[0].confidence == pytest.approx(raw[1].confidence)
