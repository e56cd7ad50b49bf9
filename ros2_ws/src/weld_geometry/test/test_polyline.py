"""Unit tests of weld_geometry.polyline."""

import numpy as np
import pytest

from weld_geometry.errors import GeometryError
from weld_geometry.polyline import (arc_length, as_polyline, cumulative_arc_length,
                                    distance_to_polyline, normals, project_to_polyline,
                                    resample_by_count, resample_by_spacing, segment_lengths,
                                    smooth, tangents)

L_SHAPE = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])


def test_lengths_of_an_l_shaped_polyline():
    assert np.allclose(segment_lengths(L_SHAPE), [3.0, 4.0])
    assert np.allclose(cumulative_arc_length(L_SHAPE), [0.0, 3.0, 7.0])
    assert arc_length(L_SHAPE) == pytest.approx(7.0)
    assert arc_length(L_SHAPE[:1]) == 0.0
    assert np.allclose(cumulative_arc_length(L_SHAPE[:1]), [0.0])


def test_as_polyline_names_the_bad_point_and_shape():
    with pytest.raises(GeometryError, match=r'point 1 \[inf, 0.0\]'):
        as_polyline([[0, 0], [np.inf, 0]])
    with pytest.raises(GeometryError, match='no points'):
        as_polyline(np.zeros((0, 3)))
    with pytest.raises(GeometryError, match=r'expected \(N, 3\)'):
        as_polyline(np.zeros((4, 2)), dim=3)
    assert as_polyline([1.0, 2.0, 3.0], dim=3).shape == (1, 3)


def test_resample_by_spacing_keeps_both_ends_and_the_spacing():
    pts = np.array([[0.0, 0.0, 0.0], [0.0105, 0.0, 0.0]])
    out = resample_by_spacing(pts, 0.001)
    assert out.shape == (12, 3)
    assert np.allclose(out[0], pts[0]) and np.array_equal(out[-1], pts[-1])
    gaps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert np.allclose(gaps[:-1], 0.001)
    assert gaps[-1] == pytest.approx(0.0005)


def test_resample_by_spacing_follows_corners_by_arc_length():
    out = resample_by_spacing(L_SHAPE, 1.0)
    assert len(out) == 8
    assert np.allclose(out[3], [3.0, 0.0]) and np.allclose(out[5], [3.0, 2.0])
    assert np.allclose(cumulative_arc_length(out), np.arange(8.0))


def test_resample_by_spacing_of_repeated_and_single_points():
    assert resample_by_spacing(L_SHAPE[:1], 0.5).shape == (1, 2)
    assert resample_by_spacing(np.zeros((3, 2)), 0.5).shape == (1, 2)
    doubled = np.repeat(L_SHAPE, 2, axis=0)
    assert np.allclose(resample_by_spacing(doubled, 1.0), resample_by_spacing(L_SHAPE, 1.0))


@pytest.mark.parametrize('spacing', [0, -1.0, float('nan'), float('inf'), '1'])
def test_resample_by_spacing_refuses_a_bad_spacing(spacing):
    with pytest.raises(GeometryError, match='spacing'):
        resample_by_spacing(L_SHAPE, spacing)


def test_resample_by_count_spaces_evenly():
    out = resample_by_count(np.array([[0.0, 0.0], [10.0, 0.0]]), 11)
    assert np.allclose(out[:, 0], np.arange(11.0)) and np.allclose(out[:, 1], 0.0)
    out = resample_by_count(L_SHAPE, 15)
    assert np.allclose(np.diff(cumulative_arc_length(out)), 0.5)
    assert np.array_equal(out[[0, -1]], L_SHAPE[[0, -1]])
    assert np.allclose(resample_by_count(L_SHAPE, 1), L_SHAPE[:1])
    assert np.allclose(resample_by_count(np.ones((2, 2)), 4), np.ones((4, 2)))


@pytest.mark.parametrize('count', [0, -3, 2.5, True])
def test_resample_by_count_refuses_a_bad_count(count):
    with pytest.raises(GeometryError, match='count'):
        resample_by_count(L_SHAPE, count)


def test_tangents_and_normals_of_a_circle():
    a = np.linspace(0.0, np.pi, 50)
    circle = np.column_stack([np.cos(a), np.sin(a)])
    t = tangents(circle)
    assert np.allclose(np.linalg.norm(t, axis=1), 1.0)
    n = normals(circle)
    # turning the counter-clockwise tangent by +90 deg points inwards, to the centre
    assert np.all(np.einsum('ij,ij->i', n[1:-1], -circle[1:-1]) > 0.999)
    assert np.allclose(normals(np.array([[0.0, 0.0], [2.0, 0.0]])), [[0.0, 1.0], [0.0, 1.0]])
    with pytest.raises(GeometryError, match=r'\(N, 2\)'):
        normals(np.zeros((3, 3)))


def test_tangents_in_3d_and_of_a_repeated_point():
    line = np.column_stack([np.zeros(5), np.zeros(5), np.arange(5.0)])
    assert np.allclose(tangents(line), [[0.0, 0.0, 1.0]] * 5)
    assert np.allclose(tangents(np.zeros((2, 3))), 0.0)


def test_smooth_keeps_ends_and_straight_lines_and_removes_a_spike():
    line = np.column_stack([np.arange(9.0), 2.0 * np.arange(9.0)])
    assert np.allclose(smooth(line, 5), line)
    spiky = line.copy()
    spiky[4, 1] += 10.0
    out = smooth(spiky, 5)
    assert np.array_equal(out[[0, -1]], spiky[[0, -1]])
    assert out[4, 1] - line[4, 1] == pytest.approx(2.0)
    assert np.array_equal(smooth(spiky[:2], 5), spiky[:2])
    assert np.array_equal(smooth(spiky, 1), spiky)


def test_smooth_in_3d():
    pts = np.random.default_rng(3).normal(size=(20, 3))
    out = smooth(pts, 3)
    assert np.allclose(out[5], pts[4:7].mean(axis=0))


def test_project_to_polyline_foot_distance_and_arc_length():
    pts = np.array([[1.0, -2.0], [5.0, 2.0], [4.0, 6.0], [-1.0, 0.0]])
    proj = project_to_polyline(pts, L_SHAPE)
    assert np.allclose(proj.distance, [2.0, 2.0, np.hypot(1.0, 2.0), 1.0])
    assert np.allclose(proj.foot, [[1.0, 0.0], [3.0, 2.0], [3.0, 4.0], [0.0, 0.0]])
    assert np.allclose(proj.arc_length, [1.0, 5.0, 7.0, 0.0])
    assert list(proj.segment) == [0, 1, 1, 0]
    assert proj.length == pytest.approx(7.0)
    assert np.allclose(proj.fraction, np.array([1.0, 5.0, 7.0, 0.0]) / 7.0)


def test_project_to_polyline_in_3d_matches_brute_force():
    rng = np.random.default_rng(0)
    line = np.cumsum(rng.normal(size=(30, 3)), axis=0)
    pts = rng.normal(size=(200, 3)) * 5
    dense = resample_by_spacing(line, 1e-3)
    brute = np.min(np.linalg.norm(pts[:, None] - dense[None], axis=2), axis=1)
    d = distance_to_polyline(pts, line)
    assert np.all(d <= brute + 1e-12) and np.allclose(d, brute, atol=1e-3)


def test_project_to_polyline_works_in_chunks(monkeypatch):
    import weld_geometry.polyline as polyline
    rng = np.random.default_rng(1)
    line = rng.normal(size=(7, 2))
    pts = rng.normal(size=(50, 2))
    whole = project_to_polyline(pts, line)
    monkeypatch.setattr(polyline, '_PAIRS_PER_CHUNK', 13)
    parts = project_to_polyline(pts, line)
    assert np.array_equal(whole.distance, parts.distance)
    assert np.array_equal(whole.arc_length, parts.arc_length)


def test_project_to_a_single_point_and_a_repeated_vertex():
    proj = project_to_polyline(np.array([[3.0, 4.0]]), np.array([[0.0, 0.0]]))
    assert proj.distance[0] == pytest.approx(5.0) and proj.fraction[0] == 0.0
    line = np.array([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0]])
    proj = project_to_polyline(np.array([[1.0, 1.0]]), line)
    assert proj.distance[0] == pytest.approx(1.0) and proj.arc_length[0] == pytest.approx(1.0)


def test_project_to_polyline_refuses_mismatched_or_bad_input():
    with pytest.raises(GeometryError, match='points has shape'):
        project_to_polyline(np.zeros((2, 3)), L_SHAPE)
    with pytest.raises(GeometryError, match='polyline point 0'):
        project_to_polyline(np.zeros((2, 2)), np.array([[np.nan, 0.0], [1.0, 1.0]]))


def test_resample_by_spacing_of_a_seam_with_a_repeated_corner():
    """The ANFIS seam case (weld_anfis solve_seam): 20.5 mm -> 21 intervals, 22 points."""
    pts = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.0105, 0.0]])
    out = resample_by_spacing(pts, 0.001)
    assert out.shape == (22, 3)
    assert np.array_equal(out[0], pts[0]) and np.array_equal(out[-1], pts[-1])
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert np.allclose(steps[:-1], 0.001) and steps[-1] == pytest.approx(0.0005)
