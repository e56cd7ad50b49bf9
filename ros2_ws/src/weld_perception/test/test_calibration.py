"""calibration: recover a known camera from synthetic views and real photos (where
../shared exists); weld-seam calibrate checkerboard; the one calibration file."""

import json
import os
import pathlib

import cv2
import numpy as np
import pytest
import yaml

from weld_perception.calibration import (OUTLIER_FLOOR_PX, board_points, calibrate_checkerboard,
                                         calibration_report, corner_spacing, find_checkerboard,
                                         plate_homography, plate_pose, rectangle_scale,
                                         subpix_half_window, write_camera_info)
from weld_perception.camera_model import (CameraModel, CameraModelError, load_calibration,
                                          load_camera_model, save_calibration)
from weld_perception.errors import CalibrationError
from weld_perception.seam_cli import main

K_TRUE = np.array([[620.0, 0, 322.0], [0, 615.0, 238.0], [0, 0, 1]])
D_TRUE = np.array([-0.12, 0.05, 0.0008, -0.0005, 0.0])
SIZE = (640, 480)


def render_board(rvec, tvec, cols=9, rows=6, square=0.025, size=SIZE, k=K_TRUE, d=D_TRUE):
    """Image of a checkerboard through k/d: each pixel's ray meets the board; the squares are
    area-averaged over the pixel's footprint on the board (antialiased), so the corners are
    exact to a few hundredths of a pixel."""
    w, h = size
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    norm = cv2.undistortPointsIter(np.column_stack([uu.ravel(), vv.ravel()]).reshape(-1, 1, 2),
                                   k, d, None, None,
                                   (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20,
                                    1e-10)).reshape(-1, 2)
    rot, _ = cv2.Rodrigues(np.asarray(rvec, float))
    # ray p = s * (x, y, 1) in camera; board plane: R^T (p - t) has z = 0
    rays = np.column_stack([norm, np.ones(len(norm))])
    n = rot[:, 2]
    s = (n @ np.asarray(tvec, float)) / (rays @ n)
    board = ((rays * s[:, None] - np.asarray(tvec, float)) @ rot)[:, :2].reshape(h, w, 2)
    foot = np.sqrt(np.linalg.norm(np.gradient(board, axis=1), axis=2)
                   * np.linalg.norm(np.gradient(board, axis=0), axis=2))   # [m] per pixel
    # signed distance to the nearest grid line [m], its sign alternating square by square
    sx = square / np.pi * np.arcsin(np.sin(np.pi * board[..., 0] / square))
    sy = square / np.pi * np.arcsin(np.sin(np.pi * board[..., 1] / square))
    shade = np.clip(sx / foot, -0.5, 0.5) * np.clip(sy / foot, -0.5, 0.5) * 4
    i = board[..., 0] / square + 1
    j = board[..., 1] / square + 1
    inside = (i >= 0) & (i <= cols + 1) & (j >= 0) & (j <= rows + 1)
    val = np.where(inside, 127.5 - 102.5 * shade, 140.0)
    return cv2.GaussianBlur(np.clip(val, 0, 255).astype(np.uint8), (3, 3), 0.6)


def board_views(count=10, seed=1, **kw):
    """count rendered views of the 9 x 6 board from random poses 0.35-0.5 m away."""
    rng = np.random.default_rng(seed)
    views = []
    for _ in range(count):
        rvec = rng.uniform(-0.35, 0.35, 3)
        tvec = np.array([-0.1 + rng.uniform(-0.03, 0.03), -0.07 + rng.uniform(-0.03, 0.03),
                         rng.uniform(0.35, 0.5)])
        views.append(render_board(rvec, tvec, **kw))
    return views


def add_reflection(image, corners, first, last, value=220.0, width_px=1.5, offset_px=3.0):
    """A bright reflection streak along the board, from corner first to corner last, offset_px
    beside the line through them (a glint on a printed board's laminate)."""
    h, w = image.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(float)
    p, q = corners[first], corners[last]
    length = np.linalg.norm(q - p)
    along = (q - p) / length
    t = (uu - p[0]) * along[0] + (vv - p[1]) * along[1]
    dist = -(uu - p[0]) * along[1] + (vv - p[1]) * along[0] - offset_px
    glow = np.exp(-0.5 * (dist / width_px) ** 2) * ((t > -5) & (t < length + 5))
    return np.clip(image + value * glow, 0, 255).astype(np.uint8)


def test_checkerboard_recovers_the_camera(tmp_path):
    views = board_views()
    result = calibrate_checkerboard(views, (9, 6), 0.025)
    assert result.views_used >= 8 and result.views_dropped == ()
    assert result.rms_px < 0.1
    assert np.allclose(result.camera_matrix, K_TRUE, rtol=0.002, atol=1.0)
    assert [v.status for v in result.views].count('used') == result.views_used
    assert all(v.rms_px < 0.1 for v in result.views if v.status == 'used')
    # distortion: compare its effect at the image corner, not the raw coefficients
    corner = np.array([[[0.3, 0.2, 1.0]]])      # where the views put board corners
    a, _ = cv2.projectPoints(corner, np.zeros(3), np.zeros(3), K_TRUE, D_TRUE)
    b, _ = cv2.projectPoints(corner, np.zeros(3), np.zeros(3), result.camera_matrix,
                             result.distortion)
    assert np.linalg.norm(a - b) < 1.0
    path = write_camera_info(tmp_path / 'info.yaml', result)
    ext = tmp_path / 'ext.yaml'
    ext.write_text('translation: [0.25, 0.0, 0.5]\nrotation: [0, -1, 0, -1, 0, 0, 0, 0, -1]\n')
    model = load_camera_model(camera_info=path, extrinsics=ext)
    assert np.allclose(model.camera_matrix, result.camera_matrix)


def test_checkerboard_needs_three_views():
    with pytest.raises(CalibrationError, match='found in 0 of 2 images'):
        calibrate_checkerboard([np.full(SIZE[::-1], 128, np.uint8)] * 2, (8, 5), 0.025)


def test_board_points_layout():
    pts = board_points((3, 2), 0.01)
    assert pts.shape == (6, 3) and np.allclose(pts[1], [0.01, 0, 0])


def test_rectangle_scale_is_the_papers_mm_per_pixel():
    cam = load_camera_model()
    dx, dy = 0.100, 0.060                       # a 100 x 60 mm plate on the table, 0.5 m below
    corners = np.array([[0.25 - dy / 2, dx / 2, 0], [0.25 - dy / 2, -dx / 2, 0],
                        [0.25 + dy / 2, -dx / 2, 0], [0.25 + dy / 2, dx / 2, 0]])
    px = cam.project(corners)
    img = np.full((cam.height, cam.width), 60, np.uint8)
    cv2.fillPoly(img, [np.round(px * 16).astype(np.int32)], 200, cv2.LINE_AA, shift=4)
    scale = rectangle_scale(img, dx, dy, 0.5)
    assert scale.metres_per_px_x == pytest.approx(0.0002, rel=0.02)
    assert scale.metres_per_px_y == pytest.approx(0.0002, rel=0.02)
    assert scale.focal_px == pytest.approx(2500, rel=0.02)
    with pytest.raises(CalibrationError, match='dz = -1'):
        rectangle_scale(img, dx, dy, -1)
    with pytest.raises(CalibrationError, match='no rectangle'):
        rectangle_scale(np.full((100, 100), 9, np.uint8), dx, dy, 0.5)


def test_plate_pose_from_reference_points_recovers_the_extrinsics(tmp_path):
    cam = load_camera_model()
    rng = np.random.default_rng(2)
    base = np.column_stack([rng.uniform(0.17, 0.33, 12), rng.uniform(-0.1, 0.1, 12),
                            np.zeros(12)])
    px = cam.project(base) + rng.normal(0, 0.1, (12, 2))
    pose = plate_pose(px, base, cam.camera_matrix, cam.distortion)
    assert np.allclose(pose.translation, cam.translation, atol=2e-3)
    assert np.allclose(pose.rotation, cam.rotation, atol=5e-3)
    assert pose.rms_px < 0.3 and pose.rms_m < 1e-4
    hom = plate_homography(px, base[:, :2], cam.camera_matrix, cam.distortion)
    und = cv2.undistortPoints(px.reshape(-1, 1, 2), cam.camera_matrix, cam.distortion,
                              P=cam.camera_matrix)
    xy = cv2.perspectiveTransform(und, hom).reshape(-1, 2)
    assert np.max(np.abs(xy - base[:, :2])) < 1e-4
    with pytest.raises(CalibrationError, match='collinear'):
        plate_pose(px[:4], np.column_stack([np.linspace(0.2, 0.3, 4), np.zeros(4),
                                            np.zeros(4)]), cam.camera_matrix, cam.distortion)
    with pytest.raises(CalibrationError, match='need at least 4'):
        plate_pose(px[:3], base[:3], cam.camera_matrix, cam.distortion)


def test_calibration_file_round_trip(tmp_path):
    cam = load_camera_model()
    moved = CameraModel(width=cam.width, height=cam.height, camera_matrix=cam.camera_matrix,
                        distortion=cam.distortion, rotation=cam.rotation,
                        translation=np.array([0.26, 0.01, 0.48]), plate_surface_z=0.002)
    path = save_calibration(moved, tmp_path / 'calibration.yaml', comment='test')
    back = load_calibration(path)
    assert np.allclose(back.translation, moved.translation)
    assert back.plate_surface_z == pytest.approx(0.002)
    px = np.array([[100.0, 200.0], [900.0, 700.0]])
    assert np.allclose(back.pixel_to_plate(px), moved.pixel_to_plate(px))
    # a plain camera_info is not a calibration file
    from weld_perception.camera_model import config_dir
    with pytest.raises(CameraModelError, match='no extrinsics'):
        load_calibration(config_dir() / 'camera_info.yaml')


# ---------------------------------------------------------------------------------------------
# Checkerboard: window scaled to the corner spacing, per-view errors, outlier views dropped
def test_a_view_with_a_reflection_streak_is_dropped_and_named():
    views = board_views()
    corners = find_checkerboard(views[3], (9, 6))
    views[3] = add_reflection(views[3], corners, 19, 23)
    names = [f'view{i:02d}.png' for i in range(len(views))]
    result = calibrate_checkerboard(views, (9, 6), 0.025, names=names)
    assert result.dropped_names == ['view03.png']
    assert result.views_used == 9
    record = result.views[3]
    assert record.status == 'dropped' and record.dropped_rms_px > OUTLIER_FLOOR_PX
    assert record.rms_px > 3 * max(v.rms_px for v in result.views if v.status == 'used')
    assert np.allclose(result.camera_matrix, K_TRUE, rtol=0.002, atol=1.0)
    # the same views with the outlier kept: the streak drags the camera
    kept = calibrate_checkerboard(views, (9, 6), 0.025, names=names, outlier_factor=np.inf)
    assert kept.views_dropped == ()
    assert (np.abs(kept.camera_matrix - K_TRUE).max()
            > 3 * np.abs(result.camera_matrix - K_TRUE).max())
    report = calibration_report(result)
    assert report['views_dropped'] == ['view03.png']
    assert report['views'][3]['status'] == 'dropped'


def test_refinement_window_follows_the_corner_spacing_on_small_images():
    scale = 202 / 640
    k_small = K_TRUE * [[scale], [scale], [1.0]]
    size = (202, 151)
    views = board_views(size=size, k=k_small, d=D_TRUE)
    result = calibrate_checkerboard(views, (9, 6), 0.025)
    big = calibrate_checkerboard(board_views(), (9, 6), 0.025)
    for small_view, big_view in zip(result.views, big.views):
        if small_view.status == 'used' and big_view.status == 'used':
            assert small_view.half_window_px < big_view.half_window_px
            assert small_view.half_window_px <= 0.5 * small_view.spacing_px
    assert result.views_used >= 8
    assert np.allclose(np.diag(result.camera_matrix)[:2], np.diag(k_small)[:2], rtol=0.005)
    assert np.allclose(result.camera_matrix[:2, 2], k_small[:2, 2], atol=1.0)


def test_corner_spacing_and_window():
    corners = board_points((4, 3), 0.01)[:, :2] * 1000.0       # 10 px apart
    corners[:, 0] *= 2.0                                          # 20 px along rows
    assert corner_spacing(corners, (4, 3)) == pytest.approx(10.0)
    assert subpix_half_window(10.0) == 3
    assert subpix_half_window(1.0) == 2                           # never below 5 x 5


@pytest.mark.parametrize('board, square, match', [
    ((2, 6), 0.025, 'columns = 2'), ((9, -6), 0.025, 'rows = -6'),
    ((9, 6), float('nan'), 'square size nan'), ((9, 6), -0.01, 'square size -0.01'),
    ((9, 6), 0.0, 'square size 0.0')])
def test_bad_board_is_refused_naming_the_value(board, square, match):
    with pytest.raises(CalibrationError, match=match):
        calibrate_checkerboard([np.zeros((48, 64), np.uint8)] * 3, board, square)


def test_mixed_image_sizes_name_the_odd_files_and_the_majority():
    images = [np.zeros((480, 640), np.uint8)] * 3 + [np.zeros((240, 320), np.uint8)]
    names = ['a.png', 'b.png', 'c.png', 'd.png']
    with pytest.raises(CalibrationError, match=r'3 of 4 are 640x480 px.*d\.png \(320x240\)'):
        calibrate_checkerboard(images, (9, 6), 0.025, names=names)


def test_camera_info_file_carries_the_per_view_errors(tmp_path):
    views = board_views(count=5)
    result = calibrate_checkerboard(views, (9, 6), 0.025, names=list('abcde'))
    path = write_camera_info(tmp_path / 'info.yaml', result)
    data = yaml.safe_load(path.read_text())
    table = data['checkerboard_calibration']
    assert [v['image'] for v in table['views']] == list('abcde')
    assert table['rms_px'] == pytest.approx(result.rms_px, abs=1e-4)
    assert load_camera_model(camera_info=path).width == 640


# ---------------------------------------------------------------------------------------------
# The real photographs (../shared/real_checkerboards, where it exists)
SHARED = pathlib.Path(__file__).resolve().parents[4] / '..' / 'shared'
REAL = SHARED / 'real_checkerboards'
# The reference calibration of these 18 photos, from ../shared/real_checkerboards/README.md
# (OpenCV tutorial procedure, 11x11 window, all views): fx, fy, cx, cy [px].
REAL_REFERENCE = (972.9, 972.3, 349.8, 235.5)
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason=f'{REAL} is absent')


def _real_views():
    paths = sorted(REAL.glob('left*.jpg'))
    return [cv2.imread(str(p)) for p in paths], [p.name for p in paths]


@needs_real
def test_real_photos_match_the_reference_calibration():
    images, names = _real_views()
    assert len(images) == 18
    result = calibrate_checkerboard(images, (6, 5), 0.030, names=names)
    fx, fy, cx, cy = REAL_REFERENCE
    k = result.camera_matrix
    assert abs(k[0, 2] - cx) <= 2.0 and abs(k[1, 2] - cy) <= 2.0
    assert k[0, 0] == pytest.approx(fx, rel=0.005) and k[1, 1] == pytest.approx(fy, rel=0.005)
    assert result.views_used >= 16 and result.rms_px < 0.2
    assert len(result.views) == 18 and all(np.isfinite(v.rms_px) for v in result.views)


@needs_real
def test_real_photos_downscaled_to_202x151_keep_the_focal_length():
    images, names = _real_views()
    small = [cv2.resize(img, (202, 151), interpolation=cv2.INTER_AREA) for img in images]
    result = calibrate_checkerboard(small, (6, 5), 0.030, names=names)
    fx, fy, _, _ = REAL_REFERENCE
    assert result.camera_matrix[0, 0] * 640 / 202 == pytest.approx(fx, rel=0.005)
    assert result.camera_matrix[1, 1] * 480 / 151 == pytest.approx(fy, rel=0.005)


# ---------------------------------------------------------------------------------------------
# weld-seam calibrate checkerboard
def run_cli(capsys, *argv):
    """(exit code, stdout, stderr) of weld-seam argv; argparse's exit is caught."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope='module')
def views_dir(tmp_path_factory):
    """Ten rendered 640x480 views of a 9 x 6 board (25 mm), view03.png with a reflection."""
    folder = tmp_path_factory.mktemp('views')
    views = board_views()
    views[3] = add_reflection(views[3], find_checkerboard(views[3], (9, 6)), 19, 23)
    paths = []
    for i, view in enumerate(views):
        path = folder / f'view{i:02d}.png'
        cv2.imwrite(str(path), view)
        paths.append(str(path))
    return paths


def test_checkerboard_prints_the_per_view_table_and_names_the_dropped_view(
        views_dir, tmp_path, capsys):
    out_file = tmp_path / 'info.yaml'
    code, out, err = run_cli(capsys, 'calibrate', 'checkerboard', *views_dir, '--cols', '9',
                         '--rows', '6', '--square-mm', '25', '--out', str(out_file))
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].split() == ['image', 'status', 'RMS', 'px', 'spacing', 'px', 'window', 'px']
    row = next(line for line in lines if 'view03.png' in line)
    assert 'dropped' in row and 'was' in row
    assert 'dropped: ' + views_dir[3] in out
    data = yaml.safe_load(out_file.read_text())
    table = data['checkerboard_calibration']
    assert table['views_dropped'] == [views_dir[3]]
    assert len(table['views']) == 10 and table['views_used'] == 9
    assert data['camera_matrix']['data'][0] == pytest.approx(620.0, rel=0.005)
    code, out, _ = run_cli(capsys, 'calibrate', 'checkerboard', *views_dir, '--cols', '9',
                       '--rows', '6', '--square-mm', '25', '--out', str(out_file), '--json')
    record = json.loads(out)
    assert record['views_dropped'] == [views_dir[3]]
    assert [v['status'] for v in record['views']].count('used') == 9


@pytest.mark.parametrize('option, value, message', [
    ('--square-mm', 'nan', "argument --square-mm: 'nan' mm"),
    ('--square-mm', '-25', "argument --square-mm: '-25' mm"),
    ('--square-mm', '0', "argument --square-mm: '0' mm"),
    ('--cols', '2', 'argument --cols: 2 inner corners: need at least 3'),
    ('--rows', '-6', 'argument --rows: -6 inner corners'),
    ('--cols', 'nine', "argument --cols: 'nine' is not a whole number")])
def test_bad_board_options_are_refused_naming_the_value(views_dir, tmp_path, capsys, option,
                                                        value, message):
    argv = {'--cols': '9', '--rows': '6', '--square-mm': '25'}
    argv[option] = value
    code, out, err = run_cli(capsys, 'calibrate', 'checkerboard', *views_dir[:3],
                         *[x for kv in argv.items() for x in kv], '--out',
                         str(tmp_path / 'info.yaml'))
    assert code == 2 and message in err and 'Traceback' not in err
    assert not (tmp_path / 'info.yaml').exists()


def test_output_folder_is_checked_before_any_work(views_dir, tmp_path, capsys):
    missing = tmp_path / 'no' / 'info.yaml'
    code, out, err = run_cli(capsys, 'calibrate', 'checkerboard', *views_dir, '--cols', '9',
                         '--rows', '6', '--square-mm', '25', '--out', str(missing))
    assert code == 2 and f'folder {missing.parent} does not exist' in err and out == ''
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip('running as a user who can write anywhere (root)')
        code, _, err = run_cli(capsys, 'calibrate', 'checkerboard', *views_dir, '--cols', '9',
                           '--rows', '6', '--square-mm', '25', '--out',
                           str(locked / 'info.yaml'))
        assert code == 2 and 'cannot write there' in err
    finally:
        locked.chmod(0o700)


def test_mixed_sizes_and_unreadable_images_are_named(views_dir, tmp_path, capsys):
    odd = tmp_path / 'odd.png'
    cv2.imwrite(str(odd), np.zeros((240, 320), np.uint8))
    code, _, err = run_cli(capsys, 'calibrate', 'checkerboard', *views_dir[:4], str(odd), '--cols',
                       '9', '--rows', '6', '--square-mm', '25', '--out',
                       str(tmp_path / 'info.yaml'))
    assert code == 2 and '4 of 5 are 640x480 px' in err and f'{odd} (320x240)' in err
    junk = tmp_path / 'junk.png'
    junk.write_bytes(b'not an image')
    code, _, err = run_cli(capsys, 'calibrate', 'checkerboard', *views_dir[:3], str(junk),
                       str(tmp_path / 'gone.png'), '--cols', '9', '--rows', '6',
                       '--square-mm', '25', '--out', str(tmp_path / 'info.yaml'))
    assert code == 2 and 'cannot read 2 of 5 images' in err
    assert f'{junk} (not an image OpenCV reads)' in err and 'gone.png (no such file)' in err


def test_help_describes_the_outlier_rule(capsys):
    code, out, _ = run_cli(capsys, 'calibrate', 'checkerboard', '--help')
    assert code == 0 and 'median view RMS' in out and '--square-mm' in out


@pytest.mark.skipif(not REAL.is_dir(), reason=f'{REAL} is absent')
def test_real_photos_through_the_command(tmp_path, capsys):
    photos = sorted(str(p) for p in REAL.glob('left*.jpg'))
    code, out, err = run_cli(capsys, 'calibrate', 'checkerboard', *photos, '--cols', '6', '--rows',
                         '5', '--square-mm', '30', '--out', str(tmp_path / 'info.yaml'),
                         '--json')
    assert code == 0, err
    record = json.loads(out)
    k = np.array(record['camera_matrix'])
    assert abs(k[0, 2] - 349.8) <= 2.0 and abs(k[1, 2] - 235.5) <= 2.0   # shared README
    assert len(record['views']) == 18
