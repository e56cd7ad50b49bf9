"""camera_model: projection and back-projection onto the plate plane are inverse; intrinsics
checked against the image; a calibration file that is missing or incomplete is an error."""

import dataclasses
import os
import re

import numpy as np
import pytest
import yaml

from weld_perception.camera_model import (CameraModelError, camera_disagreement_px,
                                          fit_camera_to_image, intrinsics_problem,
                                          load_calibration, load_camera_model, with_intrinsics)
from weld_perception.errors import PerceptionError


def test_project_then_back_project_is_identity_over_the_image():
    cam = load_camera_model()
    rng = np.random.default_rng(0)
    px = np.column_stack([rng.uniform(0, cam.width, 500), rng.uniform(0, cam.height, 500)])
    plate = cam.pixel_to_plate(px)
    assert np.allclose(plate[:, 2], cam.plate_surface_z)
    assert np.max(np.abs(cam.project(plate) - px)) < 1e-6


def test_image_axes_follow_the_documented_extrinsics():
    cam = load_camera_model()
    centre, right, up = cam.project([[0.25, 0.0, 0.0], [0.25, -0.01, 0.0], [0.26, 0.0, 0.0]])
    assert np.allclose(centre, [640, 512], atol=1e-6)
    assert right[0] > centre[0] and abs(right[1] - centre[1]) < 1e-6   # -y is image right
    assert up[1] < centre[1] and abs(up[0] - centre[0]) < 1e-6         # +x is image up
    assert cam.metres_per_pixel() == pytest.approx(0.0002)


def test_bad_file_names_the_problem(tmp_path):
    bad = tmp_path / 'info.yaml'
    bad.write_text('image_width: 1280\nimage_height: 1024\ncamera_matrix: {data: [1, 2]}\n')
    with pytest.raises(CameraModelError, match='camera_matrix.data has 2 values'):
        load_camera_model(camera_info=bad)


# ---------------------------------------------------------------------------------------------
# Intrinsics against the image; the calibration file never falls back to the defaults
def _with_k(cam, **changes):
    k = cam.camera_matrix.copy()
    for key, value in changes.items():
        k[{'fx': (0, 0), 'fy': (1, 1), 'cx': (0, 2), 'cy': (1, 2)}[key]] = value
    return dataclasses.replace(cam, camera_matrix=k)


def test_same_size_fits_and_a_binning_is_scaled_with_a_note():
    cam = load_camera_model()
    fit = fit_camera_to_image(cam, 1280, 1024)
    assert fit.ok and fit.camera is cam and fit.note == '' and fit.reason == ''
    fit = fit_camera_to_image(cam, 640, 512)
    assert fit.ok and 'binned 2x2' in fit.note
    assert fit.camera.fx == pytest.approx(cam.fx / 2)
    # the binned camera sees a plate point at half the pixel coordinates (pixel centres)
    point = np.array([[0.27, -0.03, 0.0]])
    full, half = cam.project(point)[0], fit.camera.project(point)[0]
    assert np.allclose(half, (full + 0.5) / 2 - 0.5, atol=1e-9)


@pytest.mark.parametrize('width, height', [(1920, 1080), (1024, 768), (960, 768), (2560, 2048),
                                           (640, 1024), (427, 341)])
def test_other_sizes_are_refused_with_the_reason(width, height):
    fit = fit_camera_to_image(load_camera_model(), width, height)
    assert not fit.ok and fit.camera is None
    assert f'image {width}x{height} px does not fit the calibration 1280x1024' in fit.reason


@pytest.mark.parametrize('change, match', [
    (dict(cx=0.0, cy=0.0), r'principal point \(0.0, 0.0\) px is 50 % / 50 %'),
    (dict(cx=1279.0), 'principal point'),
    (dict(cy=900.0), r'principal point \(640.0, 900.0\)'),
    (dict(fx=0.0), 'focal length fx 0 px'), (dict(fy=-2500.0), 'fy -2500 px'),
    (dict(fx=float('nan')), 'NaN or infinite')])
def test_implausible_intrinsics_are_refused(change, match):
    cam = _with_k(load_camera_model(), **change)
    fit = fit_camera_to_image(cam, 1280, 1024)
    assert not fit.ok and re.search(match, fit.reason)
    assert re.search(match, intrinsics_problem(cam.width, cam.height, cam.camera_matrix))


def test_principal_point_rule_allows_a_real_lens_offset():
    cam = load_camera_model()
    assert intrinsics_problem(1280, 1024, _with_k(cam, cx=640 + 0.2 * 1280).camera_matrix) == ''
    assert intrinsics_problem(1280, 1024, _with_k(cam, cx=640 + 0.26 * 1280).camera_matrix)
    assert 'NaN' in intrinsics_problem(1280, 1024, cam.camera_matrix, [0, float('nan'), 0, 0, 0])


def test_disagreement_between_two_cameras_in_pixels():
    cam = load_camera_model()
    assert camera_disagreement_px(cam, cam) < 1e-6
    assert camera_disagreement_px(cam, _with_k(cam, cx=643.0)) == pytest.approx(3.0, abs=1e-6)
    # 1 % longer focal length: the image corners move by 1 % of their distance from the centre
    moved = camera_disagreement_px(cam, _with_k(cam, fx=cam.fx * 1.01, fy=cam.fx * 1.01))
    assert moved == pytest.approx(0.01 * np.hypot(639.5, 511.5), rel=0.01)
    assert camera_disagreement_px(cam, dataclasses.replace(cam, width=640)) == float('inf')


def test_with_intrinsics_from_a_camera_info_message():
    cam = load_camera_model()
    k = cam.camera_matrix.ravel().tolist()
    other = with_intrinsics(cam, 1280, 1024, k, [], '')
    assert np.allclose(other.distortion, 0) and np.allclose(other.translation, cam.translation)
    with pytest.raises(CameraModelError, match="model 'equidistant'"):
        with_intrinsics(cam, 1280, 1024, k, [0.0] * 4, 'equidistant')
    with pytest.raises(CameraModelError, match='3 distortion coefficients'):
        with_intrinsics(cam, 1280, 1024, k, [0.0] * 3)
    with pytest.raises(CameraModelError, match='principal point'):
        with_intrinsics(cam, 640, 512, k, [0.0] * 5)        # K of 1280x1024: cx 640 = the edge


def _calibration_text(cam, drop_extrinsics=(), drop=()):
    path_data = cam.camera_info_dict()
    path_data['extrinsics'] = {'translation': [0.25, 0.0, 0.5],
                               'rotation': [0, -1, 0, -1, 0, 0, 0, 0, -1],
                               'plate_surface_z': 0.0}
    for key in drop_extrinsics:
        del path_data['extrinsics'][key]
    for key in drop:
        del path_data[key]
    return yaml.safe_dump(path_data)


@pytest.mark.parametrize('content, match', [
    (None, 'does not exist'),
    ('', 'the file is empty'),
    ('image_width: [1280\n', 'is not valid YAML'),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('drop:camera_matrix', 'missing camera_matrix'),
    ('drop:distortion_coefficients', 'missing distortion_coefficients'),
    ('drop:extrinsics', 'no extrinsics mapping'),
    ('dropext:plate_surface_z', 'extrinsics lack plate_surface_z'),
    ('dropext:rotation', 'extrinsics lack rotation')])
def test_a_bad_calibration_file_is_an_error_naming_the_file(tmp_path, content, match):
    path = tmp_path / 'calibration.yaml'
    cam = load_camera_model()
    if content is not None:
        if content.startswith('drop:'):
            content = _calibration_text(cam, drop=[content[5:]])
        elif content.startswith('dropext:'):
            content = _calibration_text(cam, drop_extrinsics=[content[8:]])
        path.write_text(content)
    with pytest.raises(PerceptionError, match=match) as info:
        load_calibration(path)
    assert str(path) in str(info.value)


def test_an_unreadable_calibration_file_is_named(tmp_path):
    path = tmp_path / 'calibration.yaml'
    path.write_text(_calibration_text(load_camera_model()))
    assert load_calibration(path).width == 1280
    with pytest.raises(CameraModelError, match='is a folder'):
        load_calibration(tmp_path)
    path.chmod(0)
    try:
        if os.access(path, os.R_OK):
            pytest.skip('running as a user who can read anything (root)')
        with pytest.raises(CameraModelError, match=f'cannot read calibration file {path}'):
            load_calibration(path)
    finally:
        path.chmod(0o600)


def test_a_principal_point_in_the_corner_is_refused_at_load(tmp_path):
    cam = _with_k(load_camera_model(), cx=5.0, cy=5.0)
    path = tmp_path / 'corner.yaml'
    path.write_text(_calibration_text(cam))
    with pytest.raises(CameraModelError, match=r'corner.yaml: principal point \(5.0, 5.0\)'):
        load_calibration(path)


def test_camera_info_message_and_yaml_come_from_one_layout():
    from sensor_msgs.msg import CameraInfo
    from weld_perception.camera_model import camera_info_layout, fill_camera_info_msg
    cam = load_camera_model()
    msg = fill_camera_info_msg(CameraInfo(), cam, 'camera_optical_frame')
    info = cam.camera_info_dict()
    assert info == camera_info_layout(cam.width, cam.height, cam.camera_matrix, cam.distortion,
                                      cam.camera_name)
    assert (msg.width, msg.height) == (cam.width, cam.height)
    assert msg.header.frame_id == 'camera_optical_frame' and msg.distortion_model == 'plumb_bob'
    assert np.allclose(np.reshape(msg.k, (3, 3)), cam.camera_matrix)
    assert np.allclose(msg.d, cam.distortion) and np.allclose(np.reshape(msg.r, (3, 3)), np.eye(3))
    assert np.allclose(np.reshape(msg.p, (3, 4)), np.hstack([cam.camera_matrix, np.zeros((3, 1))]))
    assert list(msg.k) == info['camera_matrix']['data']
