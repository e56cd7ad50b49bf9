"""calibration: recover a known camera from synthetic views; the one calibration file."""

import cv2
import numpy as np
import pytest

from weld_perception.calibration import (board_points, calibrate_checkerboard, plate_homography,
                                         plate_pose, rectangle_scale, write_camera_info)
from weld_perception.camera_model import (CameraModel, CameraModelError, load_calibration,
                                          load_camera_model, save_calibration)
from weld_perception.errors import CalibrationError

K_TRUE = np.array([[620.0, 0, 322.0], [0, 615.0, 238.0], [0, 0, 1]])
D_TRUE = np.array([-0.12, 0.05, 0.0008, -0.0005, 0.0])
SIZE = (640, 480)


def render_board(rvec, tvec, cols=9, rows=6, square=0.025):
    """Exact image of a checkerboard through K_TRUE/D_TRUE: each pixel's ray meets the board."""
    w, h = SIZE
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    norm = cv2.undistortPointsIter(np.column_stack([uu.ravel(), vv.ravel()]).reshape(-1, 1, 2),
                                   K_TRUE, D_TRUE, None, None,
                                   (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20,
                                    1e-10)).reshape(-1, 2)
    rot, _ = cv2.Rodrigues(np.asarray(rvec, float))
    # ray p = s * (x, y, 1) in camera; board plane: R^T (p - t) has z = 0
    rays = np.column_stack([norm, np.ones(len(norm))])
    n = rot[:, 2]
    s = (n @ np.asarray(tvec, float)) / (rays @ n)
    board = (rays * s[:, None] - np.asarray(tvec, float)) @ rot
    i = np.floor(board[:, 0] / square + 1)
    j = np.floor(board[:, 1] / square + 1)
    inside = (i >= 0) & (i <= cols) & (j >= 0) & (j <= rows)
    val = np.where(inside, np.where((i + j) % 2 == 0, 230, 25), 140)
    img = val.reshape(h, w).astype(np.uint8)
    return cv2.GaussianBlur(img, (3, 3), 0.6)


def test_checkerboard_recovers_the_camera(tmp_path):
    rng = np.random.default_rng(1)
    views = []
    for k in range(10):
        rvec = rng.uniform(-0.35, 0.35, 3)
        tvec = np.array([-0.1 + rng.uniform(-0.03, 0.03), -0.07 + rng.uniform(-0.03, 0.03),
                         rng.uniform(0.35, 0.5)])
        views.append(render_board(rvec, tvec))
    result = calibrate_checkerboard(views, (9, 6), 0.025)
    assert result.views_used >= 8
    assert result.rms_px < 0.3
    assert np.allclose(result.camera_matrix, K_TRUE, rtol=0.005, atol=2.5)
    # distortion: compare its effect at the image corner, not the raw coefficients
    corner = np.array([[[0.3, 0.2, 1.0]]])      # where the views put board corners
    a, _ = cv2.projectPoints(corner, np.zeros(3), np.zeros(3), K_TRUE, D_TRUE)
    b, _ = cv2.projectPoints(corner, np.zeros(3), np.zeros(3), result.camera_matrix,
                             result.distortion)
    assert np.linalg.norm(a - b) < 3.0      # binary-rendered board: ~0.3 px corner noise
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
