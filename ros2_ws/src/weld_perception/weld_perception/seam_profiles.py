"""Profiles across a joint: the sub-pixel measurement of the gap (pure: OpenCV, numpy).

At stations along a candidate seam, a grey profile perpendicular to it is sampled at full
resolution (3 parallel lines averaged, 1 px samples by ``cv2.remap``); the two plate edges are
the steepest fall and rise around the dark dip, located to sub-pixel by a parabola through the
gradient; the centreline is their midpoint, the gap their distance. ``extend_joint`` follows a
joint past its known ends while both sides stay plates; ``reject_outliers``, ``fit_line`` and
``joint_type_of`` turn measured centres into the seam. Used by ``SeamDetector`` for the
refinement and for tracking.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from weld_geometry import polyline

from weld_perception.seam_result import JOINT_BUTT, JOINT_T, JOINT_UNKNOWN

GRAY_WEIGHTS = np.array([0.114, 0.587, 0.299], np.float32)   # B, G, R
_CHUNK = 16        # stations measured per step when following the joint


def stations_along(poly: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Stations evenly spaced along a polyline, about step [px] apart (at least step, both ends
    kept), and the unit normal at each (of the stations smoothed over 5)."""
    length = polyline.arc_length(poly)
    if length < step:
        return poly[:0], poly[:0]
    stations = polyline.resample_by_count(poly, int(length // step) + 1)
    return stations, polyline.normals(polyline.smooth(stations, 5))


class ProfileMeasure:
    """Measures gap centre, width and contrast at stations of one full-resolution image."""

    def __init__(self, image: np.ndarray, cfg, search: float):
        self.image = image
        self.cfg = cfg
        self.search = search
        self.half = int(math.ceil(max(cfg.max_gap_px * 0.75, search) + 8))

    def __call__(self, stations: np.ndarray, normals: np.ndarray):
        """Centres (K, 2) [px], gap (K,) [px], contrast (K,), valid (K,), sides (K, 2) [grey].

        sides: the grey level of the plate left and right of the gap (along the normal).
        """
        prof = sample_profiles(self.image, stations, normals, self.half)
        off, width, contrast, valid, sides = measure_profiles(
            prof, self.half, self.cfg.min_contrast, search=self.search,
            max_width=self.cfg.max_gap_px)
        h, w = self.image.shape[:2]
        inside = ((stations[:, 0] >= 1) & (stations[:, 0] <= w - 2) & (stations[:, 1] >= 1)
                  & (stations[:, 1] <= h - 2))
        return stations + normals * off[:, None], width, contrast, valid & inside, sides

    def level(self, points: np.ndarray) -> np.ndarray:
        """Mean grey level of 5 x 5 px patches around points (K, 2) [px]."""
        offs = np.stack(np.meshgrid(np.arange(-2, 3), np.arange(-2, 3)), -1).reshape(-1, 2)
        grid = (points[:, None, :] + offs[None]).astype(np.float32)
        vals = cv2.remap(self.image, grid[..., 0], grid[..., 1], cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0).astype(np.float32)
        if vals.ndim == 3:
            vals = vals[..., :3] @ GRAY_WEIGHTS
        return vals.mean(axis=1)


def extend_joint(measure: ProfileMeasure, pts: np.ndarray, step: float, max_break: int,
                 shape: tuple, ref_sides: np.ndarray, ref_gap: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Follow the joint beyond pts[-1] in chunks, re-aiming along the last stations.

    A station counts only when both sides still look like the plates beside the last confirmed
    stations (at least 60 % of their grey level, a running reference, so slow changes of light
    pass), and the gap keeps its width (within 40 % or 2 px): past a plate's end, the table
    edge, a shadow or a hole is not the joint.

    :return: new centres (M, 2), their gaps and contrasts, and how many stations were checked
    """
    h, w = shape[:2]
    out_pts, out_gap, out_con = [], [], []
    track = list(pts[-8:])
    recent_sides = [np.asarray(ref_sides, float)] * 4
    recent_gaps = [float(ref_gap)] * 4
    misses, checked = 0, 0
    while misses <= max_break:
        recent = np.array(track[-8:])
        if len(recent) >= 2:
            d = recent[-1] - recent[0]
        else:
            break
        d = d / max(float(np.hypot(*d)), 1e-9)
        start = recent[-1]
        k = np.arange(1, _CHUNK + 1)[:, None]
        stations = start + k * step * d
        inside = ((stations[:, 0] >= 0) & (stations[:, 0] <= w - 1) & (stations[:, 1] >= 0)
                  & (stations[:, 1] <= h - 1))
        if not inside[0]:
            break
        stations = stations[inside]
        normals = np.repeat(np.array([[-d[1], d[0]]]), len(stations), axis=0)
        c, g, con, ok, sides = measure(stations, normals)
        checked += len(stations)
        progressed = False
        ref = np.median(recent_sides[-8:], axis=0)
        w_ref = float(np.median(recent_gaps[-8:]))
        for i in range(len(stations)):
            same_gap = abs(g[i] - w_ref) <= max(2.0, 0.4 * w_ref)
            if ok[i] and np.hypot(*(c[i] - stations[i])) < 0.75 * step and \
                    np.all(sides[i] >= 0.6 * ref) and same_gap:
                recent_sides.append(sides[i])
                recent_gaps.append(g[i])
                out_pts.append(c[i])
                out_gap.append(g[i])
                out_con.append(con[i])
                track.append(c[i])
                misses = 0
                progressed = True
            else:
                misses += 1
                if misses > max_break:
                    break
        if not progressed:
            # no valid station in this chunk: keep aiming straight from the last known point
            track.append(stations[-1] if len(stations) else start)
            if len(stations) < _CHUNK:
                break
    # the misses at the end were not part of the joint; nothing to undo since only valid
    # centres were kept. Pin the end to a pixel: probe 1 px steps past the last centre.
    if out_pts or len(pts):
        last = np.array(out_pts[-1] if out_pts else pts[-1])
        ref = np.array(track[:-1][-8:] if len(track) > 2 else track)
        d = ref[-1] - ref[0]
        if np.hypot(*d) > 0:
            d = d / np.hypot(*d)
            probes = last + np.arange(1, int(step) + 1)[:, None] * d
            inside = ((probes[:, 0] >= 0) & (probes[:, 0] <= w - 1) & (probes[:, 1] >= 0)
                      & (probes[:, 1] <= h - 1))
            probes = probes[inside]
            if len(probes):
                normals = np.repeat(np.array([[-d[1], d[0]]]), len(probes), axis=0)
                c, g, con, ok, sides = measure(probes, normals)
                ok &= np.all(sides >= 0.6 * np.median(recent_sides[-8:], axis=0)[None, :],
                             axis=1)
                run = np.argmin(ok) if not ok.all() else len(ok)
                if run > 0:
                    out_pts.append(c[run - 1])
                    out_gap.append(g[run - 1])
                    out_con.append(con[run - 1])
    if not out_pts:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0), checked
    return np.array(out_pts), np.array(out_gap), np.array(out_con), checked


def reject_outliers(pts, gaps, cons):
    """Drop stations far from a smooth curve through their neighbours (spatter, scratches).

    The residual is measured across the joint only: stations are unevenly spaced where tack
    welds hide the gap, which shifts a moving average along the joint but not across it.
    """
    def across(p):
        smooth = polyline.smooth(p, window=7)
        return np.abs(np.sum((p - smooth) * polyline.normals(smooth), axis=1))
    for _ in range(2):
        if len(pts) < 5:
            break
        resid = across(pts)
        ok = resid < max(1.5, 4.0 * float(np.median(resid)) + 0.3)
        pts, gaps, cons = pts[ok], gaps[ok], cons[ok]
    return pts, gaps, cons, across(pts) if len(pts) >= 3 else np.zeros(len(pts))


def fit_line(pts: np.ndarray) -> np.ndarray:
    """A straight centreline through pts: Huber line fit, sampled every ~50 px, ends kept."""
    vx, vy, x0, y0 = cv2.fitLine(pts.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
    d = np.array([vx, vy], float)
    p0 = np.array([x0, y0], float)
    t = (pts - p0) @ d
    n_out = max(2, int(round((t.max() - t.min()) / 50.0)) + 1)
    ts = np.linspace(t.min(), t.max(), n_out)
    if t[0] > t[-1]:
        ts = ts[::-1]
    return p0 + ts[:, None] * d


def joint_type_of(measure: ProfileMeasure, poly: np.ndarray, gap_px: float) -> int:
    """JOINT_T when the same plate runs on past both ends of the joint (the bar of a T).

    JOINT_UNKNOWN when plate continues on both sides past both ends: not a joint at all.

    Beyond each end (15 to 45 px out along the joint, 20 px to either side) the grey level is
    compared with the level beside the joint just inside the end: at least 75 % means the plate
    continues, under 60 % that it ends. A T needs one side continuing and the other ending, the
    same side at both ends; anything else is a butt joint.
    """
    if len(poly) < 2:
        return JOINT_UNKNOWN
    side_off = gap_px / 2 + 20.0
    points = []
    # n flips with d between the two ends; sign keeps 'side' fixed to the start -> end direction
    for end, nxt, sign in ((poly[0], poly[1], -1.0), (poly[-1], poly[-2], 1.0)):
        d = end - nxt
        d = d / max(float(np.hypot(*d)), 1e-9)
        n = np.array([-d[1], d[0]])
        for side in (1.0, -1.0):
            off = n * side_off * side * sign
            points += [end - k * d + off for k in (20, 35, 50)]     # inside, beside the joint
            points += [end + k * d + off for k in (15, 30, 45)]     # beyond the end
    levels = measure.level(np.array(points)).reshape(2, 2, 2, 3)   # end, side, in/out, k
    med = np.median(levels, axis=3)
    ratios = (med[:, :, 1] / np.maximum(med[:, :, 0], 1.0)).tolist()
    (a0, b0), (a1, b1) = ratios
    if min(a0, a1) >= 0.75 and max(b0, b1) < 0.6 or min(b0, b1) >= 0.75 and max(a0, a1) < 0.6:
        return JOINT_T
    if min(a0, b0) >= 0.75 and min(a1, b1) >= 0.75:
        # plate on both sides past both ends: a line drawn or scratched on one plate
        return JOINT_UNKNOWN
    return JOINT_BUTT


def sample_profiles(image: np.ndarray, stations: np.ndarray, normals: np.ndarray,
                     half: int) -> np.ndarray:
    """Grey profiles (K, 2 half + 1) [0..255] across the seam, averaged over 3 parallel lines."""
    offs = np.arange(-half, half + 1, dtype=np.float32)
    s, n = stations.astype(np.float32), normals.astype(np.float32)
    # x and y maps apart, each (3 K, 2 half + 1): numpy broadcasts over a last axis of 2 about
    # 5x slower (this was most of a tracked frame's sampling)
    maps = []
    for c, along in ((0, n[:, 1, None]), (1, -n[:, 0, None])):      # x, y; along the joint
        base = s[:, c, None] + n[:, c, None] * offs[None, :]
        maps.append(np.concatenate([base + along * d for d in (-2.0, 0.0, 2.0)], axis=0))
    sampled = cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
    if sampled.ndim == 3:
        sampled = sampled[..., :3] @ GRAY_WEIGHTS
    k = len(stations)
    return (sampled[:k] + sampled[k:2 * k] + sampled[2 * k:]) / 3.0


def measure_profiles(prof: np.ndarray, half: int, min_contrast: float, search: float,
                      max_width: float) -> tuple[np.ndarray, ...]:
    """Sub-pixel gap centre offset, width, contrast and validity of each profile.

    The gap is the dark dip nearest the middle; its two edges are the steepest fall before and
    the steepest rise after the dip, located to sub-pixel by a parabola through the gradient.
    """
    k, n = prof.shape
    offs = np.arange(n, dtype=float) - half
    # slight smoothing along the profile against sensor noise
    p = cv2.GaussianBlur(prof.astype(np.float32), (5, 1), 0.8)
    grad = np.diff(p, axis=1)                                   # grad[i] between i and i+1
    mid = np.abs(offs) <= search
    masked = np.where(mid[None, :], p, np.inf)
    dip = np.argmin(masked, axis=1)
    idx = np.arange(n - 1)[None, :]
    left_mask = idx < dip[:, None]
    right_mask = idx >= dip[:, None]
    g_left = np.where(left_mask, grad, np.inf)
    g_right = np.where(right_mask, grad, -np.inf)
    il = np.argmin(g_left, axis=1)
    ir = np.argmax(g_right, axis=1)
    rows = np.arange(k)
    fl = _parabola(grad, il, rows)
    fr = _parabola(grad, ir, rows)
    left = offs[0] + il + 0.5 + fl
    right = offs[0] + ir + 0.5 + fr
    centre = 0.5 * (left + right)
    width = right - left
    # plate level on both sides, just outside the edges
    lo_side = _side_level(p, il - 3, rows, towards=-1)
    hi_side = _side_level(p, ir + 4, rows, towards=1)
    gap_level = p[rows, dip]
    dl, dr = lo_side - gap_level, hi_side - gap_level
    contrast = np.minimum(dl / np.maximum(lo_side, 12.0), dr / np.maximum(hi_side, 12.0))
    # Both edges must be sharp steps (plate edges), not a soft shadow or a shading ramp.
    # Both sides are plates: of like brightness (within a factor 2.2), not plate and shadow.
    alike = np.minimum(lo_side, hi_side) >= 0.45 * np.maximum(lo_side, hi_side)
    valid = (alike & (contrast >= min_contrast) & (-grad[rows, il] >= 0.2 * dl)
             & (grad[rows, ir] >= 0.2 * dr) & (il > 0) & (ir < n - 2) & (width > 0.3)
             & (width <= max_width))
    return centre, width, contrast, valid, np.column_stack([lo_side, hi_side])


def _parabola(values: np.ndarray, index: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Sub-sample offset of the extremum at index by a parabola through three samples."""
    n = values.shape[1]
    i = np.clip(index, 1, n - 2)
    y0, y1, y2 = values[rows, i - 1], values[rows, i], values[rows, i + 1]
    den = y0 - 2 * y1 + y2
    off = np.where(np.abs(den) > 1e-9, 0.5 * (y0 - y2) / np.where(den == 0, 1, den), 0.0)
    off = np.clip(off, -0.5, 0.5) + (i - index)
    return off


def _side_level(p: np.ndarray, start: np.ndarray, rows: np.ndarray, towards: int) -> np.ndarray:
    """Mean of 4 samples going outward from start (clipped to the profile)."""
    n = p.shape[1]
    idx = np.clip(start[:, None] + towards * np.arange(4)[None, :], 0, n - 1)
    return p[rows[:, None], idx].mean(axis=1)


def line_maps(stations: np.ndarray, normal: np.ndarray, offs: np.ndarray,
              direction: np.ndarray | None = None, along: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.remap`` maps (x, y) of profiles across a straight line: stations (K, 2) [px] +
    offs (M,) [px] along the line's normal (2,), each line repeated at along (A,) [px] along
    its direction (2,); float32 (A K, M) each (K, M without along), computed in float64.

    Made one axis at a time: numpy broadcasts over a last axis of 2 several times slower.
    """
    maps = []
    for c in (0, 1):
        axis = stations[:, c, None] + offs[None, :] * normal[c]
        if along is not None:
            axis = (axis[None] + along[:, None, None] * direction[c]).reshape(-1, len(offs))
        maps.append(axis.astype(np.float32))
    return maps[0], maps[1]


def longest_run(valid: np.ndarray, max_break: int) -> tuple[int, int] | None:
    """(first, last) station of the longest run of valid stations with breaks <= max_break."""
    idx = np.nonzero(valid)[0]
    if len(idx) == 0:
        return None
    splits = np.nonzero(np.diff(idx) > max_break + 1)[0]
    starts = np.concatenate([[0], splits + 1])
    stops = np.concatenate([splits, [len(idx) - 1]])
    counts = stops - starts
    best = int(np.argmax(counts))
    return int(idx[starts[best]]), int(idx[stops[best]])
