"""scene_renderer: exact ground truth, realistic content, determinism, bad specs."""

import dataclasses

import cv2
import numpy as np
import pytest

from weld_sim import scene_renderer as sr
from weld_perception.camera_model import load_camera_model


@pytest.fixture(scope='module')
def camera():
    return load_camera_model()


def _clean(spec):
    """The scene without sensor noise, marks and tacks: only plates, gap, texture, light."""
    return dataclasses.replace(spec, noise_sigma=0.0, tack_welds=0, marker_lines=False,
                               rust=0.0, flash=False, glare=False, spatter=False)


def test_standard_scenes_cover_every_layout_in_the_workspace():
    scenes = sr.standard_scenes()
    assert len(scenes) >= 7
    names = [s.name for s in scenes]
    assert len(set(names)) == len(names)
    assert set(sr.LAYOUTS) <= {s.layout for s in scenes}
    assert any(s.flash and s.glare and s.spatter for s in scenes)
    for s in scenes:
        if not s.has_seam:
            continue
        assert 0.100 <= s.seam_length_m <= 0.200, s.name
        pts = s.seam_polyline()
        assert np.all((pts[:, 0] >= 0.15) & (pts[:, 0] <= 0.35)), s.name
        assert np.all((pts[:, 1] >= -0.12) & (pts[:, 1] <= 0.12)), s.name
        assert 0.3e-3 <= s.gap_m <= 3e-3


def test_workspace_is_the_arm_files():
    from weld_geometry.arm_model import load_arm
    arm = load_arm()
    assert sr.workspace() == (arm.workspace_x, arm.workspace_y)


def test_ground_truth_is_the_camera_projection_of_the_seam(camera):
    for spec in sr.standard_scenes():
        if not spec.has_seam:
            continue
        frame = sr.render_frame(spec, 0, camera) if spec.layout == 'curved' else \
            sr.scene_ground_truth(spec, camera)
        if spec.layout == 'curved':
            assert frame.image.shape == (1024, 1280, 3) and frame.image.dtype == np.uint8
        assert frame.seam_base.shape == (sr.N_SEAM_POINTS, 3)
        assert np.allclose(frame.seam_base[:, 2], camera.plate_surface_z)
        assert np.allclose(frame.seam_base[0, :2], spec.seam_start, atol=1e-9)
        assert np.allclose(frame.seam_base[-1, :2], spec.seam_end, atol=1e-9)
        assert np.allclose(camera.project(frame.seam_base), frame.seam_px)
        back = camera.pixel_to_plate(frame.seam_px)
        assert np.max(np.abs(back - frame.seam_base)) < 1e-9
        assert frame.gap_px == pytest.approx(spec.gap_m / camera.metres_per_pixel(), rel=0.1)


def _profile_centre(gray, seam_px, i, half=8.0, step=0.125):
    """Centre [px] of the dark gap across the seam at polyline point i (0 = on the GT).

    The two plates may differ in brightness, so each edge is found where the profile crosses
    half way between its own plate's level and the gap floor; the centre is their midpoint.
    :return: centre offset [px], dip depth [levels]
    """
    tan = seam_px[min(i + 1, len(seam_px) - 1)] - seam_px[max(i - 1, 0)]
    tan /= np.linalg.norm(tan)
    nrm = np.array([-tan[1], tan[0]])
    offs = np.arange(-half, half + step / 2, step)
    pts = seam_px[i] + offs[:, None] * nrm
    vals = cv2.remap(gray, pts[:, 0].astype(np.float32).reshape(1, -1),
                     pts[:, 1].astype(np.float32).reshape(1, -1), cv2.INTER_LINEAR).ravel()
    left = np.median(vals[offs < -half + 3])
    right = np.median(vals[offs > half - 3])
    k_min = int(np.argmin(vals))
    floor = vals[k_min]

    def crossing(level, idx):
        for a, b in zip(idx[:-1], idx[1:]):
            if (vals[a] - level) * (vals[b] - level) <= 0 and vals[a] != vals[b]:
                return offs[a] + (level - vals[a]) / (vals[b] - vals[a]) * (offs[b] - offs[a])
        return np.nan

    x_left = crossing((left + floor) / 2, np.arange(k_min, -1, -1))
    x_right = crossing((right + floor) / 2, np.arange(k_min, len(offs)))
    return float((x_left + x_right) / 2), float(min(left, right) - floor)


@pytest.mark.parametrize('name', ['horizontal', 'curved', 'narrow_gap', 'vertical'])
def test_dark_gap_is_centred_on_the_ground_truth_to_subpixel(camera, name):
    spec = _clean(sr.scene_by_name(name))
    frame = sr.render_frame(spec, 0, camera)
    gray = cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY).astype(np.float32)
    centres = []
    for i in range(3, sr.N_SEAM_POINTS - 3, 2):
        centre, depth = _profile_centre(gray, frame.seam_px, i)
        assert depth > 15, f'{name}: no dark gap at seam point {i} (dip {depth:.1f} levels)'
        centres.append(centre)
    centres = np.array(centres)
    # texture under the profile biases single profiles a little; the mean is near exact
    assert abs(np.mean(centres)) < 0.1, centres
    assert np.max(np.abs(centres)) < 0.45, centres


def test_wider_gap_is_wider_in_the_image(camera):
    base = _clean(sr.scene_by_name('horizontal'))
    widths = []
    for gap in (0.5e-3, 3.0e-3):
        frame = sr.render_frame(dataclasses.replace(base, gap_m=gap), 0, camera)
        gray = cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY).astype(np.float32)
        i = sr.N_SEAM_POINTS // 2 + 3
        tan = frame.seam_px[i + 1] - frame.seam_px[i - 1]
        nrm = np.array([-tan[1], tan[0]]) / np.linalg.norm(tan)
        offs = np.arange(-15, 15.01, 0.25)
        pts = frame.seam_px[i] + offs[:, None] * nrm
        vals = cv2.remap(gray, pts[:, 0].astype(np.float32).reshape(1, -1),
                         pts[:, 1].astype(np.float32).reshape(1, -1), cv2.INTER_LINEAR).ravel()
        dark = vals < (np.median(vals) + vals.min()) / 2
        widths.append(np.sum(dark) * 0.25)
        assert frame.gap_px == pytest.approx(gap / camera.metres_per_pixel(), rel=0.1)
    assert widths[0] < widths[1]
    assert widths[0] == pytest.approx(0.5e-3 / camera.metres_per_pixel(), abs=1.5)
    assert widths[1] == pytest.approx(3.0e-3 / camera.metres_per_pixel(), rel=0.25)


def test_plates_do_not_fill_the_image_and_the_joint_ends_inside(camera):
    spec = sr.scene_by_name('horizontal')
    frame = sr.render_frame(spec, 0, camera)
    gray = cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY).astype(float)
    border = np.concatenate([gray[:20].ravel(), gray[-20:].ravel(), gray[:, :20].ravel(),
                             gray[:, -20:].ravel()])
    u, v = np.round(frame.seam_px[sr.N_SEAM_POINTS // 4]).astype(int)
    plate = gray[v - 60:v - 20, u - 20:u + 20]          # plate A, beside the seam
    assert np.median(border) < 0.7 * np.median(plate)   # the table around is darker
    m = sr.IMAGE_MARGIN_PX
    assert np.all(frame.seam_px >= m)
    assert np.all(frame.seam_px[:, 0] <= 1279 - m) and np.all(frame.seam_px[:, 1] <= 1023 - m)
    # beyond the seam's ends (same line, 15 mm further) is table, not a gap between plates
    d = np.subtract(spec.seam_end, spec.seam_start)
    d /= np.linalg.norm(d)
    beyond = camera.project([[*(np.asarray(spec.seam_end) + 0.015 * d), 0.0]])[0]
    bu, bv = np.round(beyond).astype(int)
    assert np.median(gray[bv - 5:bv + 5, bu - 5:bu + 5]) < 0.7 * np.median(plate)


def test_orientation_and_joint_type_of_the_standard_scenes(camera):
    expected = {'horizontal': (sr.ORIENTATION_HORIZONTAL, sr.JOINT_BUTT),
                'vertical': (sr.ORIENTATION_VERTICAL, sr.JOINT_BUTT),
                'oblique': (sr.ORIENTATION_OBLIQUE, sr.JOINT_BUTT),
                't_joint': (sr.ORIENTATION_HORIZONTAL, sr.JOINT_T),
                'curved': (sr.ORIENTATION_CURVED, sr.JOINT_BUTT),
                'no_joint': (sr.ORIENTATION_UNKNOWN, sr.JOINT_UNKNOWN),
                'empty_table': (sr.ORIENTATION_UNKNOWN, sr.JOINT_UNKNOWN)}
    for name, (orientation, joint) in expected.items():
        truth = sr.scene_ground_truth(sr.scene_by_name(name), camera)
        assert (truth.orientation, truth.joint_type) == (orientation, joint), name
        assert truth.has_seam == (joint != sr.JOINT_UNKNOWN)
        if not truth.has_seam:
            assert truth.seam_px.shape == (0, 2) and truth.gap_m == 0.0
    frame = sr.render_frame(sr.scene_by_name('curved'), 0, camera)     # the same in a frame
    assert frame.orientation == sr.ORIENTATION_CURVED and frame.joint_type == sr.JOINT_BUTT
    no_joint = sr.render_frame(sr.scene_by_name('no_joint'), 0, camera)
    assert not no_joint.has_seam and no_joint.seam_px.shape == (0, 2)


def test_constants_match_seam_path_message():
    from weld_msgs.msg import SeamPath
    assert sr.ORIENTATION_HORIZONTAL == SeamPath.ORIENTATION_HORIZONTAL
    assert sr.ORIENTATION_VERTICAL == SeamPath.ORIENTATION_VERTICAL
    assert sr.ORIENTATION_OBLIQUE == SeamPath.ORIENTATION_OBLIQUE
    assert sr.ORIENTATION_CURVED == SeamPath.ORIENTATION_CURVED
    assert sr.JOINT_BUTT == SeamPath.JOINT_BUTT and sr.JOINT_T == SeamPath.JOINT_T


def test_rendering_is_deterministic_and_frames_vary(camera):
    spec = sr.scene_by_name('no_joint')
    a0 = sr.render_frame(spec, 0, camera).image
    a3 = sr.render_frame(spec, 3, camera).image
    sr._BASE_CACHE.clear()
    sr._MAP_CACHE.clear()
    b0 = sr.render_frame(spec, 0, camera).image
    assert np.array_equal(a0, b0)
    assert not np.array_equal(a0, a3)                       # noise and flicker per frame
    assert np.mean(np.abs(a0.astype(int) - a3.astype(int))) < 8   # but the scene is still
    other = sr.render_frame(dataclasses.replace(spec, seed=spec.seed + 1), 0, camera).image
    assert np.mean(np.abs(a0.astype(int) - other.astype(int))) > 8


def test_noisy_scene_has_flash_frames_brighter_than_the_others(camera):
    spec = sr.scene_by_name('noisy_flash')
    frames = [sr.render_frame(spec, i, camera) for i in range(6)]
    flashes = [f for f in frames if f.flash]
    calm = [f for f in frames if not f.flash]
    assert flashes and calm
    assert min(f.image.mean() for f in flashes) > max(f.image.mean() for f in calm)
    assert max(np.count_nonzero(f.image.min(axis=2) == 255) for f in flashes) > 200   # saturated
    quiet = sr.render_frame(sr.scene_by_name('horizontal'), 0, camera)
    assert not quiet.flash


def test_ground_truth_message(camera):
    from builtin_interfaces.msg import Time
    frame = sr.render_frame(sr.scene_by_name('curved'), 2, camera)
    msg = sr.ground_truth_msg(frame, Time(sec=5, nanosec=7))
    assert msg.header.frame_id == 'base_link' and msg.header.stamp.sec == 5
    assert msg.found and msg.confidence == 1.0
    assert len(msg.points) == len(msg.image_points) == sr.N_SEAM_POINTS
    assert msg.points[0].x == pytest.approx(frame.seam_base[0, 0])
    assert msg.image_points[-1].y == pytest.approx(frame.seam_px[-1, 1], abs=1e-3)
    assert msg.gap_width == pytest.approx(1.0e-3) and msg.orientation == msg.ORIENTATION_CURVED
    msg = sr.ground_truth_msg(frame, 1.25)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 250_000_000)
    none = sr.ground_truth_msg(sr.render_frame(sr.scene_by_name('no_joint'), 0, camera))
    assert not none.found and not none.points and 'no joint' in none.reason


@pytest.mark.parametrize('changes, match', [
    (dict(gap_m=5e-3), 'gap_m 0.005'),
    (dict(layout='zigzag'), "layout 'zigzag'"),
    (dict(seam_start=(0.40, 0.08), seam_end=(0.40, -0.08)), 'outside the workspace'),
    (dict(seam_start=(0.25, 0.03), seam_end=(0.25, -0.03)), 'seam length 60.0 mm'),
    (dict(fps=0.0), 'fps 0.0'),
    (dict(n_frames=0), 'n_frames 0'),
])
def test_bad_specs_name_the_value(changes, match):
    spec = sr.scene_by_name('horizontal')
    with pytest.raises(sr.SceneError, match=match):
        dataclasses.replace(spec, **changes)


def test_bad_frame_index_and_unknown_scene():
    with pytest.raises(sr.SceneError, match='frame_index -1'):
        sr.render_frame(sr.scene_by_name('horizontal'), -1)
    with pytest.raises(sr.SceneError, match="no standard scene 'nope'"):
        sr.scene_by_name('nope')


def test_a_mark_past_the_imaged_field_is_not_folded_back_into_the_picture(camera):
    """cv2.projectPoints maps a point past the radius where the barrel distortion turns back
    (slope of the distorted radius <= 0) to a pixel inside the image; the renderer draws only
    what the lens images. A line in view is drawn as cv2 draws it."""
    cam = dataclasses.replace(camera, distortion=np.array([-0.3, 0.0, 0.0, 0.0, 0.0]))
    depth = cam.translation[2] - cam.plate_surface_z

    def at(xn, yn):       # base_link (k, 2) [m] of normalised image coordinates on the plate
        optical = np.column_stack([xn, yn, np.ones_like(xn)]) * depth
        return (cam.translation + optical @ cam.rotation.T)[:, :2]

    # 1 - 0.3 r^2 turns the radius back past r = 1.83: r 1.75-1.9 lands near the centre
    far = at(np.array([1.75, 1.9]), np.zeros(2))
    px = sr._project_polyline(cam, far)
    assert np.all((px >= 0) & (px < [cam.width, cam.height])), px   # folded back into view
    layer = np.zeros((cam.height, cam.width), np.float32)
    sr._draw_lines(layer, cam, [far], 0.002, cam.metres_per_pixel())
    assert not layer.any()
    across = at(np.array([-3.0, 3.0]), np.array([0.05, 0.05]))     # leaves the field twice
    sr._draw_lines(layer, cam, [across], 0.002, cam.metres_per_pixel())
    rows, cols = np.nonzero(layer)
    # imaged while the slope 1 - 0.9 r^2 >= 0.2: |r| <= 0.943
    xn = np.linspace(-0.943, 0.943, 200)
    imaged = sr._project_polyline(cam, at(xn, np.full(200, 0.05)))
    thick = max(1, int(round(0.002 / cam.metres_per_pixel())))
    lo, hi = imaged.min(axis=0) - thick - 1, imaged.max(axis=0) + thick + 1
    assert rows.size and np.all((cols >= lo[0]) & (cols <= hi[0]))
    assert np.all((rows >= lo[1]) & (rows <= hi[1]))
    first, last = sorted((imaged[0, 0], imaged[-1, 0]))          # all of that part, clipped
    assert cols.min() <= max(first, 0) + 2 and cols.max() >= min(last, cam.width - 1) - 2
    near = at(np.array([-0.2, 0.2]), np.array([0.1, 0.1]))
    mine = np.zeros_like(layer)
    sr._draw_lines(mine, cam, [near], 0.002, cam.metres_per_pixel())
    theirs = np.zeros_like(layer)
    pts = np.round(sr._project_polyline(cam, near) * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(theirs, [pts], False, 1.0, thick, cv2.LINE_AA, shift=4)
    assert np.array_equal(mine, theirs)
