"""rotations: matrix <-> quaternion (x, y, z, w), product, axis-angle."""

import numpy as np
import pytest

from weld_geometry.errors import GeometryError
from weld_geometry.rotations import (axis_angle_to_quaternion, matrix_to_quaternion,
                                     quaternion_multiply, quaternion_to_matrix)


def random_quaternions(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_matrix_of_a_quaternion_is_a_rotation_and_round_trips():
    q = random_quaternions(500)
    rot = quaternion_to_matrix(q)
    assert np.allclose(rot @ np.swapaxes(rot, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    back = matrix_to_quaternion(rot)
    assert np.all(back[:, 3] >= 0)
    assert np.allclose(back, q * np.sign(q[:, 3:]), atol=1e-12)   # q and -q: one rotation


def test_known_rotations():
    assert np.allclose(matrix_to_quaternion(np.eye(3)), [0, 0, 0, 1])
    assert np.allclose(matrix_to_quaternion(rot_z(np.pi / 2)),
                       [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    # the base_link <- camera_optical_frame rotation of a camera looking straight down
    down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    q = matrix_to_quaternion(down)
    assert np.allclose(quaternion_to_matrix(q), down, atol=1e-12)


@pytest.mark.parametrize('axis', [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 1]])
def test_half_turns_keep_their_axis(axis):
    """Near 180 deg the trace-based formula loses the signs; Shepperd's method does not."""
    axis = np.array(axis, float) / np.linalg.norm(axis)
    for angle in (np.pi, np.pi - 1e-7):
        rot = quaternion_to_matrix(axis_angle_to_quaternion(axis, angle))
        assert np.allclose(quaternion_to_matrix(matrix_to_quaternion(rot)), rot, atol=1e-9)


def test_product_composes_rotations():
    a, b = random_quaternions(50, 1), random_quaternions(50, 2)
    assert np.allclose(quaternion_to_matrix(quaternion_multiply(a, b)),
                       quaternion_to_matrix(a) @ quaternion_to_matrix(b), atol=1e-12)
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    assert np.allclose(quaternion_multiply(a, ident), a)


def test_axis_angle_matches_rot_z():
    q = axis_angle_to_quaternion([0.0, 0.0, 2.0], np.array([0.3, -1.2]))
    assert np.allclose(quaternion_to_matrix(q), [rot_z(0.3), rot_z(-1.2)])


def test_bad_input_is_refused():
    with pytest.raises(GeometryError, match=r'\(\.\.\., 3, 3\)'):
        matrix_to_quaternion(np.eye(4))
    with pytest.raises(GeometryError, match='NaN'):
        matrix_to_quaternion(np.full((3, 3), np.nan))
    with pytest.raises(GeometryError, match='no length'):
        quaternion_to_matrix(np.zeros(4))
    with pytest.raises(GeometryError, match='no length'):
        axis_angle_to_quaternion([0.0, 0.0, 0.0], 1.0)
