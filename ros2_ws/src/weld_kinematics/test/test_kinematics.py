"""weld_kinematics core: closed-form IK (both branches), Jacobian, DLS refinement.

The arm file and the forward kinematics are weld_geometry's, tested there.
"""

import numpy as np
import pytest

from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import elbow_height, forward_position, reach_margin
from weld_kinematics.kinematics import (inverse_position, jacobian, manipulability,
                                        near_singularity, refine_dls)


@pytest.fixture(scope='module')
def arm():
    return load_arm()


def workspace_points(arm, n=2000, seed=0):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(*arm.workspace_x, n), rng.uniform(*arm.workspace_y, n),
                     np.full(n, arm.torch_z)], axis=-1)


@pytest.mark.parametrize('elbow', ['up', 'down'])
def test_fk_of_ik_returns_the_target(arm, elbow):
    rng = np.random.default_rng(1)
    # Targets over the reachable shell above the table, not only the workspace.
    q_true = np.stack([rng.uniform(-1.2, 1.2, 3000), rng.uniform(0.0, 1.5, 3000),
                       rng.uniform(-2.5, -0.2, 3000)], axis=-1)
    p = forward_position(arm, q_true)
    result = inverse_position(arm, p, elbow=elbow)
    ok = ~np.isnan(result.q[:, 0])
    assert ok.mean() > 0.99
    assert np.max(np.linalg.norm(forward_position(arm, result.q[ok]) - p[ok], axis=1)) < 1e-12
    if elbow == 'up':
        assert np.all(result.q[ok, 2] <= 0)
        assert np.allclose(result.q[ok], q_true[ok], atol=1e-9)
    else:
        assert np.all(result.q[ok, 2] >= 0)


def test_elbow_up_keeps_the_elbow_above_the_plates_over_the_workspace(arm):
    result = inverse_position(arm, workspace_points(arm))
    assert result.all_ok, result.first_failure()
    assert np.all(elbow_height(arm, result.q) > arm.plate_surface_z + 0.05)
    assert np.max(result.residual) < 1e-12


def test_corrected_eq22_against_the_printed_one(arm):
    p = workspace_points(arm, 200)
    q = inverse_position(arm, p).q
    rho, h = np.hypot(p[:, 0], p[:, 1]), p[:, 2] - arm.d1
    t3 = q[:, 2]
    printed = np.arctan2(h, rho) - np.arctan2(arm.a2 + arm.a3 * np.cos(t3), arm.a3 * np.sin(t3))
    wrong = forward_position(arm, np.stack([q[:, 0], printed, t3], axis=-1))
    assert np.min(np.linalg.norm(wrong - p, axis=1)) > 0.3   # 0.34..0.74 m off
    assert np.allclose(forward_position(arm, q), p, atol=1e-12)


def test_jacobian_matches_finite_differences(arm):
    q = inverse_position(arm, workspace_points(arm, 100)).q
    eps = 1e-6
    numeric = np.stack([(forward_position(arm, q + eps * e) - forward_position(arm, q - eps * e))
                        / (2 * eps) for e in np.eye(3)], axis=-1)
    assert np.max(np.abs(jacobian(arm, q) - numeric)) < 1e-8
    assert np.allclose(np.abs(np.linalg.det(jacobian(arm, q))), manipulability(arm, q))


def test_unreachable_singular_and_limit_points_are_refused_with_coordinates(arm):
    result = inverse_position(arm, [[1.0, 0.0, 0.0],          # beyond reach
                                    [0.44, 0.0, arm.d1],      # fully stretched
                                    [-0.25, 0.0, 0.015],      # behind: base yaw out of limits
                                    [np.nan, 0.0, 0.0],
                                    [0.25, 0.0, 0.015]])
    assert list(result.success) == [False, False, False, False, True]
    assert 'out of reach' in result.reason[0] and '(1.0000, 0.0000, 0.0000)' in result.reason[0]
    assert 'singularity' in result.reason[1]
    assert 'base_yaw' in result.reason[2]
    assert 'finite' in result.reason[3]
    assert result.reason[4] == ''


def test_dls_refinement_converges(arm):
    p = workspace_points(arm, 500)
    q = inverse_position(arm, p).q
    start = q + np.random.default_rng(3).normal(0, 0.01, q.shape)
    refined = refine_dls(arm, start, p, steps=4)
    assert np.max(np.linalg.norm(forward_position(arm, refined) - p, axis=1)) < 1e-12
    assert np.array_equal(refine_dls(arm, start, p, steps=0), start)


def test_the_two_branches_mirror_each_other_and_up_has_the_higher_elbow(arm):
    p = workspace_points(arm, 1000, seed=4)
    up = inverse_position(arm, p, elbow='up')
    down = inverse_position(arm, p, elbow='down')
    assert np.allclose(down.q[:, 2], -up.q[:, 2])
    assert np.allclose(forward_position(arm, down.q), p, atol=1e-12)
    assert np.all(elbow_height(arm, up.q) > elbow_height(arm, down.q))
    # On this arm the elbow-down solutions of the plate area are outside the elbow limits (or
    # put the elbow into the plate): only the configured branch is usable, and IK says why.
    assert not down.success.any()
    assert all(('outside joint limits' in r) or ('elbow below' in r) for r in down.reason)


def test_singularities_are_found_and_refused(arm):
    stretched = np.array([0.3, 0.4, 0.0])
    folded = np.array([0.0, 0.5, -np.pi])
    over_base = inverse_position(arm, [[0.0, 0.0, 0.25]])
    assert near_singularity(arm, np.stack([stretched, folded])).all()
    assert not near_singularity(arm, inverse_position(arm, workspace_points(arm, 500)).q).any()
    assert np.allclose(manipulability(arm, np.stack([stretched, folded])), 0.0, atol=1e-12)
    assert not over_base.success[0] and 'singularity' in over_base.reason[0]
    assert reach_margin(arm, forward_position(arm, stretched)) == pytest.approx(0.0, abs=1e-12)
    assert np.all(reach_margin(arm, workspace_points(arm, 500)) > 0.03)


def test_default_arm_reaches_the_whole_workspace_and_home_is_clear(arm):
    corners = np.array([[x, y, arm.torch_z] for x in arm.workspace_x for y in arm.workspace_y])
    assert inverse_position(arm, corners).all_ok
    home = forward_position(arm, arm.home_position)
    assert home[2] > arm.torch_z + 0.1
    assert elbow_height(arm, arm.home_position) > arm.plate_surface_z
