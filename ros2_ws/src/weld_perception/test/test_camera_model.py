"""camera_model: projection and back-projection onto the plate plane are inverse."""

import numpy as np
import pytest

from weld_perception.camera_model import CameraModelError, load_camera_model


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
