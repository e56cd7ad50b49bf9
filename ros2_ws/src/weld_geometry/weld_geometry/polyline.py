"""Polylines: arc length, resampling by arc length, tangents and normals, smoothing, and the
distance of points to a polyline (with the foot point and its arc-length coordinate).

Pure numpy. A polyline is an (N, D) array of vertices in order, D = 2 (pixels) or 3 (metres);
every length comes back in the unit of the coordinates. Repeated consecutive vertices are
allowed: they add no length and are skipped where they would divide by zero.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from weld_geometry.errors import GeometryError

# the point x segment block of distance_to_polyline is computed in chunks of at most this many
# point-segment pairs, so that memory stays bounded for long polylines and many points
_PAIRS_PER_CHUNK = 1 << 20


def as_polyline(points: np.ndarray, dim: int | None = None, name: str = 'polyline') -> np.ndarray:
    """The vertices as a float (N, D) array, checked: at least one point, all finite.

    :param points: (N, D) vertices, or (D,) for a single point
    :param dim: required D, or None for any
    :param name: what the points are, for the error message
    :raises GeometryError: for no points, a wrong D, or a non-finite coordinate (named)
    """
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and dim is not None and p.shape[0] == dim:
        p = p[None]
    if p.ndim != 2 or (dim is not None and p.shape[1] != dim):
        want = f'(N, {dim})' if dim is not None else '(N, D)'
        raise GeometryError(f'{name} has shape {p.shape}: expected {want}')
    if p.shape[0] == 0:
        raise GeometryError(f'{name} has no points')
    if not np.isfinite(p).all():
        bad = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        raise GeometryError(f'{name} point {bad} {p[bad].tolist()} is not finite')
    return p


def segment_lengths(points: np.ndarray) -> np.ndarray:
    """Lengths (N - 1,) of the segments between consecutive vertices (N, D)."""
    p = np.asarray(points, dtype=float)
    return np.linalg.norm(np.diff(p, axis=0), axis=1) if len(p) > 1 else np.zeros(0)


def cumulative_arc_length(points: np.ndarray) -> np.ndarray:
    """Arc length (N,) from the first vertex to each vertex of a polyline (N, D); s[0] = 0."""
    return np.concatenate([[0.0], np.cumsum(segment_lengths(points))])


def arc_length(points: np.ndarray) -> float:
    """Length of a polyline (N, D); 0 for fewer than two points."""
    return float(np.sum(segment_lengths(points)))


def _interpolate(p: np.ndarray, seg: np.ndarray, s_new: np.ndarray) -> np.ndarray:
    """Points at arc lengths s_new along p with segment lengths seg (repeated vertices dropped:
    interp needs s rising)."""
    if not seg.all():
        p = p[np.concatenate([[True], seg > 0])]
        seg = seg[seg > 0]
    if len(p) == 1:
        return np.repeat(p, len(s_new), axis=0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return np.column_stack([np.interp(s_new, s, p[:, k]) for k in range(p.shape[1])])


def resample_by_spacing(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` of arc length from the first vertex, and the last vertex.

    :param points: (N, D) polyline, ordered start to end
    :param spacing: arc length between output points, finite and > 0 (unit of the points); the
        last interval is shorter when the length is not a multiple of it, so that both ends are
        kept exactly
    :return: (M, D) points, M = ceil(length / spacing) + 1 (1 for a polyline of no length)
    :raises GeometryError: for a bad spacing, no points, or a non-finite coordinate
    """
    if not (isinstance(spacing, (int, float, np.floating, np.integer))
            and math.isfinite(spacing) and spacing > 0):
        raise GeometryError(f'spacing = {spacing!r}: must be a finite number > 0')
    p = as_polyline(points)
    seg = segment_lengths(p)
    length = float(seg.sum())
    if length == 0.0:
        return p[:1].copy()
    n = int(math.ceil(length / spacing - 1e-9))
    s_new = np.minimum(np.arange(n + 1) * float(spacing), length)
    s_new[-1] = length
    out = _interpolate(p, seg, s_new)
    out[-1] = p[-1]
    return out


def resample_by_count(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` points evenly spaced by arc length, the first and last vertex included.

    :param points: (N, D) polyline
    :param count: number of output points, >= 1 (1: the first vertex)
    :return: (count, D); a polyline of no length gives its first vertex ``count`` times
    :raises GeometryError: for a count < 1, no points, or a non-finite coordinate
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise GeometryError(f'count = {count!r}: must be an integer >= 1')
    p = as_polyline(points)
    seg = segment_lengths(p)
    out = _interpolate(p, seg, np.linspace(0.0, float(seg.sum()), int(count)))
    if count > 1:
        out[[0, -1]] = p[[0, -1]]
    return out


def tangents(points: np.ndarray) -> np.ndarray:
    """Unit tangents (N, D) of a polyline (N, D), by central differences (one-sided at the ends).

    With two points (or fewer than three) every tangent is the chord's direction; a tangent of
    no length (repeated points) stays zero.
    """
    p = np.asarray(points, dtype=float)
    if len(p) > 2:      # what np.gradient(p, axis=0) gives, without its per-call overhead
        t = np.empty_like(p)
        t[1:-1] = (p[2:] - p[:-2]) / 2.0
        t[0], t[-1] = p[1] - p[0], p[-1] - p[-2]
    else:
        t = np.repeat(p[-1:] - p[:1], len(p), axis=0)
    return t / np.maximum(np.linalg.norm(t, axis=1), 1e-12)[:, None]


def normals(points: np.ndarray) -> np.ndarray:
    """Unit normals (N, 2) of a plane polyline (N, 2): the tangent turned +90 deg, (-t_y, t_x).

    In image pixels (u right, v down) that is to the right of the direction of travel; in
    base_link x, y (z up), to the left.
    :raises GeometryError: for a polyline that is not 2-D
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise GeometryError(f'normals need a plane polyline (N, 2), got shape {p.shape}')
    t = tangents(p)
    return np.column_stack([-t[:, 1], t[:, 0]])


def smooth(points: np.ndarray, window: int) -> np.ndarray:
    """Moving average over ``window`` vertices (N, D); near the ends the window shrinks
    symmetrically, so the first and last vertex stay where they are.

    A window < 2 or fewer than three points returns a copy.
    """
    p = np.asarray(points, dtype=float)
    n = len(p)
    if n < 3 or window < 2:
        return p.copy()
    half = int(window) // 2
    csum = np.vstack([np.zeros((1, p.shape[1])), np.cumsum(p, axis=0)])
    idx = np.arange(n)
    width = np.minimum(np.minimum(idx, n - 1 - idx), half)
    lo, hi = idx - width, idx + width + 1
    return (csum[hi] - csum[lo]) / (hi - lo)[:, None]


@dataclasses.dataclass(frozen=True)
class Projection:
    """The nearest points of a polyline to some query points (P of them)."""

    distance: np.ndarray     # (P,) distance to the polyline (unit of the points)
    foot: np.ndarray         # (P, D) nearest point on the polyline
    arc_length: np.ndarray   # (P,) arc length from the polyline's first vertex to the foot
    segment: np.ndarray      # (P,) index of the segment holding the foot (0 for one vertex)
    length: float            # the polyline's total length

    @property
    def fraction(self) -> np.ndarray:
        """(P,) arc_length / length, in [0, 1] (0 for a polyline of no length)."""
        return self.arc_length / self.length if self.length > 0 else np.zeros_like(
            self.arc_length)


def project_to_polyline(points: np.ndarray, polyline: np.ndarray) -> Projection:
    """Nearest point of the polyline (M, D) to each of points (P, D): distance, foot, arc length.

    Exact (every segment is tried), vectorised over points and segments in chunks of bounded
    memory. A tie between two segments goes to the first.
    :raises GeometryError: for an empty or non-finite polyline or points, or unequal D
    """
    line = as_polyline(polyline, name='polyline')
    p = as_polyline(points, dim=line.shape[1], name='points')
    cum = cumulative_arc_length(line)
    if len(line) == 1:
        foot = np.repeat(line, len(p), axis=0)
        return Projection(np.linalg.norm(p - foot, axis=1), foot, np.zeros(len(p)),
                          np.zeros(len(p), dtype=int), 0.0)
    a, ab = line[:-1], np.diff(line, axis=0)
    seg_len2 = np.einsum('ij,ij->i', ab, ab)
    denom = np.maximum(seg_len2, 1e-300)
    chunk = max(1, _PAIRS_PER_CHUNK // len(a))
    dist = np.empty(len(p))
    foot = np.empty_like(p)
    arc = np.empty(len(p))
    seg = np.empty(len(p), dtype=int)
    for lo in range(0, len(p), chunk):
        q = p[lo:lo + chunk]
        t = np.clip(np.einsum('nij,ij->ni', q[:, None, :] - a[None], ab) / denom, 0.0, 1.0)
        closest = a[None] + t[..., None] * ab[None]
        d2 = np.einsum('nij,nij->ni', q[:, None, :] - closest, q[:, None, :] - closest)
        k = np.argmin(d2, axis=1)
        rows = np.arange(len(q))
        dist[lo:lo + chunk] = np.sqrt(d2[rows, k])
        foot[lo:lo + chunk] = closest[rows, k]
        arc[lo:lo + chunk] = cum[k] + t[rows, k] * np.sqrt(seg_len2[k])
        seg[lo:lo + chunk] = k
    return Projection(dist, foot, arc, seg, float(cum[-1]))


def distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Shortest distance (P,) from each of points (P, D) to the polyline (M, D)."""
    return project_to_polyline(points, polyline).distance
