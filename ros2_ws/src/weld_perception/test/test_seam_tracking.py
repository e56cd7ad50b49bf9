"""seam_tracking: the seam ahead of the torch, measured on rendered frames with a drawn torch.

The frames are the bag scenes (weld_sim.scene_renderer through the default camera). A lateral
move of the plates is the frame shifted (or rotated about the seam's start) in the image, the
ground truth moved with it; the torch (nozzle, body, its shadow, a highlight) and the arc glare
are drawn over the frame at the tip's projection; a flash is a global brightening.
"""

import cv2
import numpy as np
import pytest
from weld_geometry import polyline
from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import forward_position
from weld_sim import scene_renderer as sr

from weld_perception.camera_model import load_camera_model
from weld_perception.seam_tracking import SeamTracker, TrackerConfig, torch_from_joints

CTWD = 0.015          # [m] contact tip above the plate


@pytest.fixture(scope='module')
def camera():
    return load_camera_model()


@pytest.fixture(scope='module')
def frames():
    return {name: sr.render_frame(sr.scene_by_name(name), 0) for name in ('oblique',
                                                                          'horizontal')}


def point_along(seam: np.ndarray, frac: float, z: float = 0.0) -> np.ndarray:
    """(3,) [m] the point at frac of the seam's length, at height z."""
    s = polyline.cumulative_arc_length(seam[:, :2])
    return np.array([np.interp(frac * s[-1], s, seam[:, 0]),
                     np.interp(frac * s[-1], s, seam[:, 1]), z])


def torch_at(seam: np.ndarray, frac: float) -> tuple[np.ndarray, np.ndarray]:
    """A torch tip CTWD above the seam at frac, its body rising towards the arm's base."""
    tip = point_along(seam, frac, CTWD)
    d = -tip[:2] / np.linalg.norm(tip[:2])
    t = np.linspace(0.0, 0.15, 16)
    body = np.column_stack([tip[0] + d[0] * t * 0.6, tip[1] + d[1] * t * 0.6, tip[2] + t * 0.8])
    return tip, body


def draw_torch(image, camera, tip, body, glare=True, shadow=(0.0, 0.02), width_px=60):
    """The frame with a dark torch body and nozzle, a highlight, its shadow, and arc glare."""
    img = image.astype(np.float32)
    h, w = img.shape[:2]

    def stroke(pts_px, thickness):
        m = np.zeros((h, w), np.uint8)
        cv2.polylines(m, [np.round(pts_px * 16).astype(np.int32)], False, 255, thickness,
                      cv2.LINE_AA, 4)
        return m.astype(np.float32) / 255.0
    if shadow is not None:
        foot = body.copy()
        foot[:, 2] = 0.0
        foot[:, :2] += shadow
        sh = cv2.GaussianBlur(stroke(camera.project(foot), width_px + 10), (0, 0), 8)
        img *= (1.0 - 0.55 * sh)[..., None]
    px = camera.project(body)
    mask = stroke(px, width_px)
    tp = camera.project(tip[None])[0]
    disk = np.zeros((h, w), np.uint8)
    cv2.circle(disk, (int(round(tp[0] * 16)), int(round(tp[1] * 16))), 40 * 16, 255, -1,
               cv2.LINE_AA, 4)
    mask = np.maximum(mask, disk.astype(np.float32) / 255.0)
    img = img * (1.0 - mask[..., None]) + 45.0 * mask[..., None]
    img += (stroke(px + [8.0, 0.0], 10) * 150.0)[..., None]
    if glare:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = (xx - tp[0]) ** 2 + (yy - tp[1]) ** 2
        img += (220.0 * np.exp(-r2 / (2 * 45.0 ** 2)) + 600.0 * np.exp(-r2 / (2 * 12.0 ** 2))
                )[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def lateral_px(camera, seam: np.ndarray, metres: float) -> np.ndarray:
    """(2,) [px] the image shift of a lateral move [m] (left of start -> end) at mid-seam."""
    t = seam[-1, :2] - seam[0, :2]
    t /= np.linalg.norm(t)
    mid = seam[len(seam) // 2]
    moved = mid + np.array([-t[1], t[0], 0.0]) * metres
    return camera.project(moved[None])[0] - camera.project(mid[None])[0]


def warped(image, matrix):
    return cv2.warpAffine(image, np.float32(matrix), (image.shape[1], image.shape[0]),
                          flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def rms_mm(points_m: np.ndarray, truth_m: np.ndarray) -> tuple[float, float]:
    err = polyline.distance_to_polyline(points_m[:, :2], truth_m[:, :2])
    return float(np.sqrt(np.mean(err ** 2)) * 1e3), float(err.max() * 1e3)


@pytest.mark.parametrize('scene', ['oblique', 'horizontal'])
def test_a_still_plate_with_the_torch_and_glare_is_measured_within_0_05_mm(
        scene, camera, frames):
    frame = frames[scene]
    tip, body = torch_at(frame.seam_base, 0.3)
    image = draw_torch(frame.image, camera, tip, body)
    tracker = SeamTracker(camera, TrackerConfig())
    result = tracker.measure(image, frame.seam_base, tip, body)
    assert result.found and not result.flash, result.reason
    rms, worst = rms_mm(result.points_m, frame.seam_base)
    assert rms < 0.05 and worst < 0.1
    assert result.gap_width_m == pytest.approx(frame.gap_m, abs=0.1e-3)
    assert 0.5 < result.confidence <= 1.0
    # ahead of the torch only, in the weld direction, on the plate, pixels parallel
    ref = frame.seam_base[:, :2]
    s = polyline.project_to_polyline(result.points_m[:, :2], ref).arc_length
    torch_s = polyline.project_to_polyline(tip[None, :2], ref).arc_length[0]
    assert result.torch_s_m == pytest.approx(torch_s)
    assert s.min() >= torch_s + tracker.config.torch_mask_radius - 1e-9
    assert np.all(np.diff(s) > 0)
    assert np.allclose(result.points_m[:, 2], camera.plate_surface_z)
    assert np.allclose(result.image_points_px, camera.project(result.points_m), atol=1e-6)
    assert result.stations_used == len(result.points_m) >= 0.8 * result.stations_tried
    # the seam's end is reached (covering what was measured, up to the plate's end)
    assert polyline.arc_length(ref) - s.max() < 0.01


@pytest.mark.parametrize('move_mm', [1.0, 3.0, -2.5])
def test_a_lateral_move_of_the_plates_is_measured(move_mm, camera, frames):
    frame = frames['oblique']
    shift = lateral_px(camera, frame.seam_base, move_mm * 1e-3)
    image = warped(frame.image, [[1, 0, shift[0]], [0, 1, shift[1]]])
    tip, body = torch_at(frame.seam_base, 0.2)
    image = draw_torch(image, camera, tip, body)
    truth = camera.pixel_to_plate(frame.seam_px + shift)
    result = SeamTracker(camera).measure(image, frame.seam_base, tip, body)
    assert result.found, result.reason
    assert rms_mm(result.points_m, truth)[0] < 0.05
    assert result.offset_m == pytest.approx(move_mm * 1e-3, abs=0.05e-3)


def test_one_end_drifting_is_measured(camera, frames):
    frame = frames['horizontal']
    start = frame.seam_px[0]
    length = polyline.arc_length(frame.seam_base[:, :2])
    matrix = cv2.getRotationMatrix2D((float(start[0]), float(start[1])),
                                     float(np.degrees(3e-3 / length)), 1.0)
    truth = camera.pixel_to_plate(frame.seam_px @ matrix[:, :2].T + matrix[:, 2])
    assert polyline.distance_to_polyline(truth[-1:, :2], frame.seam_base[:, :2])[0] == \
        pytest.approx(3e-3, abs=0.05e-3)
    tip, body = torch_at(frame.seam_base, 0.25)
    image = draw_torch(warped(frame.image, matrix), camera, tip, body)
    result = SeamTracker(camera).measure(image, frame.seam_base, tip, body)
    assert result.found, result.reason
    assert rms_mm(result.points_m, truth)[0] < 0.05
    # the offset grows along the seam: the far end is measured where it went, not the plan
    far = polyline.distance_to_polyline(result.points_m[-1:, :2], frame.seam_base[:, :2])[0]
    assert far > 2.5e-3


def test_a_move_beyond_the_window_is_not_taken_for_the_seam(camera, frames):
    frame = frames['oblique']
    shift = lateral_px(camera, frame.seam_base, 9e-3)          # window: 6 mm
    image = warped(frame.image, [[1, 0, shift[0]], [0, 1, shift[1]]])
    tip, body = torch_at(frame.seam_base, 0.2)
    result = SeamTracker(camera).measure(draw_torch(image, camera, tip, body),
                                         frame.seam_base, tip, body)
    truth = camera.pixel_to_plate(frame.seam_px + shift)
    if result.found:        # whatever it reports, it is not the plan's seam kept by default
        assert rms_mm(result.points_m, truth)[0] < 0.05
    else:
        assert 'stations' in result.reason


@pytest.mark.parametrize('offset_mm', [0.0, 7.5, -8.5])
def test_a_torch_body_over_or_beside_the_seam_ahead_is_rejected_not_measured(
        offset_mm, camera, frames):
    """Another dark body (the tracker is not told where) over or next to the seam ahead."""
    frame = frames['oblique']
    tip, body = torch_at(frame.seam_base, 0.3)
    seam = frame.seam_base
    t = seam[-1] - seam[0]
    t /= np.linalg.norm(t)
    n = np.array([-t[1], t[0], 0.0])
    centre = point_along(seam, 0.6, 0.05) + n * offset_mm * 1e-3
    bar = np.array([centre - t * 0.03, centre + t * 0.03]) if offset_mm else \
        np.array([centre - n * 0.03, centre + n * 0.03])
    image = draw_torch(frame.image, camera, tip, body)
    image = draw_torch(image, camera, bar[0], bar, glare=False, shadow=None)
    result = SeamTracker(camera).measure(image, seam, tip, None)
    assert result.found, result.reason
    assert rms_mm(result.points_m, seam)[0] < 0.05
    if offset_mm == 0.0:      # the seam under the bar is not reported
        hidden = polyline.distance_to_polyline(result.points_m[:, :2], bar[:, :2]) < 5e-3
        assert not hidden.any()


def test_the_torch_and_its_body_are_masked(camera, frames):
    frame = frames['horizontal']
    tip, body = torch_at(frame.seam_base, 0.5)
    cfg = TrackerConfig(torch_mask_radius=0.02, torch_body_radius=0.01)
    result = SeamTracker(camera, cfg).measure(draw_torch(frame.image, camera, tip, body),
                                              frame.seam_base, tip, body)
    assert result.found, result.reason
    assert np.all(np.linalg.norm(result.points_m[:, :2] - tip[:2], axis=1) > 0.02)
    shade = camera.pixel_to_plate(camera.project(body))[:, :2]
    assert np.all(polyline.distance_to_polyline(result.points_m[:, :2], shade) > 0.01)


def test_lookahead_limits_the_measured_part(camera, frames):
    frame = frames['horizontal']
    tip, body = torch_at(frame.seam_base, 0.2)
    cfg = TrackerConfig(lookahead=0.05)
    result = SeamTracker(camera, cfg).measure(draw_torch(frame.image, camera, tip, body),
                                              frame.seam_base, tip, body)
    assert result.found, result.reason
    s = polyline.project_to_polyline(result.points_m[:, :2], frame.seam_base[:, :2]).arc_length
    assert s.max() <= result.torch_s_m + 0.05 + 1e-9


@pytest.mark.parametrize('frac', [0.91, 0.97, 1.0])
def test_the_end_of_the_seam_is_said_so(frac, camera, frames):
    frame = frames['horizontal']            # 160 mm: mask 10 mm + 3 stations of 2 mm = 16 mm
    tip, body = torch_at(frame.seam_base, frac)
    result = SeamTracker(camera).measure(draw_torch(frame.image, camera, tip, body),
                                         frame.seam_base, tip, body)
    assert not result.found and not result.flash
    assert result.reason.startswith('end of the seam: '), result.reason
    before = SeamTracker(camera).measure(frame.image, frame.seam_base,
                                         point_along(frame.seam_base, 0.8, CTWD))
    assert before.found, before.reason


def test_without_a_torch_the_whole_seam_is_measured_and_order_follows_the_reference(
        camera, frames):
    frame = frames['oblique']
    tracker = SeamTracker(camera)
    result = tracker.measure(frame.image, frame.seam_base, None)
    assert result.found, result.reason
    assert rms_mm(result.points_m, frame.seam_base)[0] < 0.05
    assert np.linalg.norm(result.points_m[0, :2] - frame.seam_base[0, :2]) < 0.01
    back = tracker.measure(frame.image, frame.seam_base[::-1], None)
    assert back.found
    assert np.linalg.norm(back.points_m[0, :2] - frame.seam_base[-1, :2]) < 0.01


def test_flash_frames_are_rejected_and_counted(camera):
    spec = sr.scene_by_name('noisy_flash')
    first = sr.render_frame(spec, 0)
    tip, body = torch_at(first.seam_base, 0.3)
    tracker = SeamTracker(camera)
    flagged, truth = [], []
    for i in range(16):
        frame = first if i == 0 else sr.render_frame(spec, i)
        result = tracker.measure(draw_torch(frame.image, camera, tip, body), frame.seam_base,
                                 tip, body)
        flagged.append(result.flash)
        truth.append(frame.flash)
        if result.flash:
            assert not result.found and result.reason.startswith('flash frame rejected: ')
            assert len(result.points_m) == 0
        else:
            assert result.found, result.reason
            assert rms_mm(result.points_m, frame.seam_base)[0] < 0.05
    flagged, truth = np.array(flagged), np.array(truth)
    assert not np.any(flagged & ~truth)               # no still frame taken for a flash
    assert np.all(flagged[3:] == truth[3:])           # with 3 frames of history: every flash
    assert tracker.flash_frames == int(flagged.sum()) >= 3
    tracker.reset()
    assert tracker.flash_frames == 0


def test_arc_glare_is_not_a_flash_but_a_brightened_frame_is(camera, frames):
    frame = frames['oblique']
    tip, body = torch_at(frame.seam_base, 0.3)
    tracker = SeamTracker(camera)
    dark = draw_torch(frame.image, camera, tip, body, glare=False)
    for _ in range(5):
        assert not tracker.measure(dark, frame.seam_base, tip, body).flash
    lit = draw_torch(frame.image, camera, tip, body, glare=True)     # the arc strikes
    assert not tracker.measure(lit, frame.seam_base, tip, body).flash
    bright = np.clip(lit.astype(np.float32) * 1.3, 0, 255).astype(np.uint8)
    result = tracker.measure(bright, frame.seam_base, tip, body)
    assert result.flash and result.reason.startswith('flash frame rejected: median grey')
    assert tracker.flash_frames == 1


def test_bad_inputs_are_reasons_not_exceptions(camera, frames):
    frame = frames['oblique']
    tracker = SeamTracker(camera)
    tip = point_along(frame.seam_base, 0.3, CTWD)
    for ref, words in ((frame.seam_base[:1], 'no reference seam'),
                       (np.full((5, 3), np.nan), 'no reference seam'),
                       (np.array([[0.25, 0.0, 0.0], [0.2501, 0.0, 0.0]]), 'too short')):
        result = tracker.measure(frame.image, ref, tip)
        assert not result.found and words in result.reason, result.reason
    small = tracker.measure(frame.image[::2, ::2], frame.seam_base, tip)
    assert not small.found and "camera's 1280x1024" in small.reason
    assert 'not an 8-bit image' in tracker.measure(frame.image.astype(np.float32),
                                                   frame.seam_base, tip).reason
    with pytest.raises(ValueError, match='window'):
        SeamTracker(camera, TrackerConfig(window=0.0))
    with pytest.raises(ValueError, match='flash_ratio'):
        SeamTracker(camera, TrackerConfig(flash_ratio=1.0))


def test_torch_from_joints_is_forward_kinematics():
    arm = load_arm()
    q = np.array([0.1, 0.6, -1.4])
    tip, body = torch_from_joints(arm, q)
    assert np.allclose(tip, forward_position(arm, q))
    assert np.allclose(body[0], tip)
    assert np.linalg.norm(body[-1] - tip) == pytest.approx(arm.a3)          # the forearm
    shoulder = np.array([0.0, 0.0, arm.d1])
    assert np.linalg.norm(body[-1] - shoulder) == pytest.approx(arm.a2)     # the elbow


def test_the_node_table_takes_its_tracking_defaults_from_the_tracker():
    from weld_perception.node_parameters import SEAM_DETECTOR, TRACKING_FIELDS
    given = {field: SEAM_DETECTOR[name].default for name, field in TRACKING_FIELDS.items()}
    assert TrackerConfig(**given) == TrackerConfig()
    assert SEAM_DETECTOR['tracking'].default is False


def streak_along_gap(image, frame, camera, a_frac, b_frac, side_px=2.0):
    """A bright spatter streak lying along the gap, over one of its edges, from a to b."""
    img = image.copy()
    seam = frame.seam_base
    pa, pb = camera.project(np.array([point_along(seam, a_frac), point_along(seam, b_frac)]))
    d = (pb - pa) / np.linalg.norm(pb - pa)
    off = np.array([-d[1], d[0]]) * side_px
    cv2.line(img, tuple(np.round((pa + off) * 16).astype(int)),
             tuple(np.round((pb + off) * 16).astype(int)), (235, 235, 235), 2, cv2.LINE_AA, 4)
    return img


def test_a_spatter_streak_along_the_gap_in_one_frame_is_rejected(camera, frames):
    frame = frames['horizontal']
    tip, body = torch_at(frame.seam_base, 0.3)
    clean = draw_torch(frame.image, camera, tip, body)
    streaked = streak_along_gap(clean, frame, camera, 0.5, 0.65)
    alone = SeamTracker(camera, TrackerConfig(temporal_frames=1))
    fooled = alone.measure(streaked, frame.seam_base, tip, body)
    assert not fooled.found or rms_mm(fooled.points_m, frame.seam_base)[1] > 0.1
    tracker = SeamTracker(camera)
    for _ in range(4):
        assert tracker.measure(clean, frame.seam_base, tip, body).found
    result = tracker.measure(streaked, frame.seam_base, tip, body)
    assert result.found, result.reason
    rms, worst = rms_mm(result.points_m, frame.seam_base)
    assert rms < 0.05 and worst < 0.1
    # a new reference starts the history again (another weld)
    other = tracker.measure(clean, frame.seam_base[::-1], None)
    assert other.found
