"""forward_kinematics: DH transforms, tool position and orientation, limits, reach."""

import numpy as np
import pytest

from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import (dh_transform, elbow_height, forward_position,
                                              forward_transform, reach_margin, tool_quaternion,
                                              within_limits)
from weld_geometry.rotations import quaternion_to_matrix


@pytest.fixture(scope='module')
def arm():
    return load_arm()


def random_q(n, seed=0):
    return np.random.default_rng(seed).uniform(-1.5, 1.5, (n, 3))


def test_dh_transform_by_hand():
    t = dh_transform(np.pi / 2, 0.1, 0.2, np.pi / 2)
    # Rz(90) Tz(0.1) Tx(0.2) Rx(90): x' = y, y' = z, z' = x; origin at (0, 0.2, 0.1)
    assert np.allclose(t, [[0, 0, 1, 0], [1, 0, 0, 0.2], [0, 1, 0, 0.1], [0, 0, 0, 1]],
                       atol=1e-15)


def test_forward_position_by_hand(arm):
    assert np.allclose(forward_position(arm, [0.0, 0.0, 0.0]), [arm.a2 + arm.a3, 0.0, arm.d1])
    assert np.allclose(forward_position(arm, [np.pi / 2, np.pi / 2, 0.0]),
                       [0.0, 0.0, arm.d1 + arm.a2 + arm.a3], atol=1e-15)
    assert np.allclose(forward_position(arm, [0.0, 0.0, -np.pi / 2]),
                       [arm.a2, 0.0, arm.d1 - arm.a3])


def test_transform_matches_position_and_is_rigid(arm):
    q = random_q(50)
    t = forward_transform(arm, q)
    assert np.allclose(t[:, :3, 3], forward_position(arm, q), atol=1e-14)
    rot = t[:, :3, :3]
    assert np.allclose(rot @ np.swapaxes(rot, 1, 2), np.eye(3), atol=1e-12)


def test_tool_quaternion_is_the_rotation_of_forward_transform(arm):
    q = random_q(200, 5)
    quat = tool_quaternion(arm, q)
    assert np.allclose(quaternion_to_matrix(quat), forward_transform(arm, q)[:, :3, :3],
                       atol=1e-12)
    assert np.allclose(np.linalg.norm(quat, axis=-1), 1.0)


def test_elbow_height_and_home_is_clear(arm):
    assert elbow_height(arm, [0.3, 0.0, -1.0]) == pytest.approx(arm.d1)
    assert elbow_height(arm, [0.0, np.pi / 2, 0.0]) == pytest.approx(arm.d1 + arm.a2)
    assert elbow_height(arm, arm.home_position) > arm.plate_surface_z
    assert forward_position(arm, arm.home_position)[2] > arm.torch_z + 0.1


def test_within_limits_checks_every_joint(arm):
    inside = arm.home_position
    assert within_limits(arm, inside)
    for k in range(3):
        q = inside.copy()
        q[k] = arm.upper_limits[k] + 0.01
        assert not within_limits(arm, q)
        q[k] = arm.lower_limits[k] - 0.01
        assert not within_limits(arm, q)


def test_reach_margin(arm):
    stretched = forward_position(arm, [0.3, 0.4, 0.0])
    assert reach_margin(arm, stretched) == pytest.approx(0.0, abs=1e-12)
    assert reach_margin(arm, [1.0, 0.0, arm.d1]) == pytest.approx(arm.a2 + arm.a3 - 1.0)
    corners = np.array([[x, y, arm.torch_z] for x in arm.workspace_x for y in arm.workspace_y])
    assert np.all(reach_margin(arm, corners) > 0.03)
