"""The coarse search for a dark gap between plates of like brightness (pure: OpenCV, numpy).

On a reduced image (2 x 2 area halvings until the long side is <= ``coarse_size``; the green
channel of a colour image): black top-hat with a square element wider than the widest gap,
divided by the local closing, so the gap reads as a *fraction* of the local plate brightness; a
short line filter in four directions; threshold; connected components with their second moments
give elongated segments; segments are chained end to end across breaks (tack welds, glare) when
they are collinear. Chains are candidate joints for the profile refinement (seam_profiles).
This is the model of a clean scene with a visible gap (the rendered scenes and bags, a lit
cell); ``line_search`` is the general model for photographs.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
from weld_geometry import polyline


@dataclasses.dataclass
class Segment:
    """An elongated dark structure of the coarse image."""

    points: np.ndarray     # (N, 2) coarse px (u, v)
    centre: np.ndarray     # (2,)
    direction: np.ndarray  # (2,) unit
    extent: float          # coarse px along direction
    width: float           # coarse px across
    contrast: float        # mean relative top-hat

    def ends(self) -> tuple[np.ndarray, np.ndarray]:
        return (self.centre - 0.5 * self.extent * self.direction,
                self.centre + 0.5 * self.extent * self.direction)


def line_strength(cfg, small: np.ndarray, scale: int) -> np.ndarray:
    """Relative top-hat of the coarse image averaged along the best of 4 directions [1].

    The black top-hat (closing - image) keeps only dark structures narrower than the
    widest gap; dividing by the closing makes it a fraction of the local plate brightness,
    the same in dim and bright light. Averaging along a short line (the paper's line
    filter, at the coarse scale) keeps long thin lines and weakens texture.
    """
    radius = max(2, int(math.ceil(cfg.max_gap_px / scale / 2.0)) + 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * radius + 1, 2 * radius + 1))
    if cfg.polarity == 'dark':
        ref = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel)
        hat = cv2.subtract(ref, small)
    else:
        hat = cv2.subtract(small, cv2.morphologyEx(small, cv2.MORPH_OPEN, kernel))
        ref = cv2.dilate(small, kernel)
    rel = hat.astype(np.float32) / np.maximum(ref, 12).astype(np.float32)
    best = None
    for line_kernel in _LINE_KERNELS:
        resp = cv2.filter2D(rel, -1, line_kernel, borderType=cv2.BORDER_REPLICATE)
        best = resp if best is None else np.maximum(best, resp)
    return best


def segments(cfg, small: np.ndarray, scale: int) -> list[Segment]:
    """Elongated connected structures of the thresholded line strength (coarse px)."""
    strength = line_strength(cfg, small, scale)
    # Where texture is contrasty too (hard light, a steep camera gamma), the threshold
    # rises with the strongest structures so that the joint does not merge with it.
    top = float(np.percentile(strength[::2, ::2], 99.8))
    binary = (strength > max(cfg.coarse_contrast, 0.5 * top)).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
        binary, 8, cv2.CV_32S, cv2.CCL_GRANA)
    if count <= 1:
        return []
    # Pre-select by bounding box (no per-pixel work): long enough, and not a blob.
    bw = stats[1:, cv2.CC_STAT_WIDTH].astype(float)
    bh = stats[1:, cv2.CC_STAT_HEIGHT].astype(float)
    area = stats[1:, cv2.CC_STAT_AREA].astype(float)
    span = np.hypot(bw, bh)
    max_width = cfg.max_gap_px / scale + 3.0
    ok = (span >= 6.0) & (area <= span * max_width * 1.5)
    cand = np.nonzero(ok)[0]
    cand = cand[np.argsort(-span[cand])][:14] + 1
    segments = []
    for lab in cand:
        x0, y0 = stats[lab, cv2.CC_STAT_LEFT], stats[lab, cv2.CC_STAT_TOP]
        x1, y1 = x0 + stats[lab, cv2.CC_STAT_WIDTH], y0 + stats[lab, cv2.CC_STAT_HEIGHT]
        vs, us = np.nonzero(labels[y0:y1, x0:x1] == lab)
        pts = np.column_stack([us + x0, vs + y0]).astype(float)
        centre = pts.mean(axis=0)
        d = pts - centre
        cuu, cvv, cuv = float(d[:, 0] @ d[:, 0]), float(d[:, 1] @ d[:, 1]), \
            float(d[:, 0] @ d[:, 1])
        n_pts = float(len(pts))
        theta = 0.5 * math.atan2(2 * cuv, cuu - cvv)
        direction = np.array([math.cos(theta), math.sin(theta)])
        l1 = 0.5 * (cuu + cvv + math.hypot(cuu - cvv, 2 * cuv)) / n_pts
        extent = math.sqrt(12 * l1) + 1.0                # a uniform bar this long
        width = len(pts) / extent
        if extent < 6.0 or width > max_width or extent < 3.0 * width:
            continue
        proj = (pts - centre) @ direction
        mid = centre + 0.5 * (proj.max() + proj.min()) * direction
        contrast = float(strength[vs + y0, us + x0].mean())
        segments.append(Segment(points=pts, centre=mid, direction=direction,
                                 extent=float(proj.max() - proj.min()) + 1.0,
                                 width=float(width), contrast=contrast))
    segments.sort(key=lambda seg: -seg.extent * seg.contrast)
    return segments[:16]


def chains(segments: list[Segment], bridge: float) -> list[list[Segment]]:
    """Candidate joints: segments chained end to end across short breaks (tack welds).

    Seeded from the strongest segments; returned best scoring (length x contrast) first,
    each set of segments once.
    """
    n = len(segments)
    dirs = np.array([s.direction for s in segments])
    ends = np.array([s.ends() for s in segments])               # (n, 2 ends, 2)
    score = np.array([s.extent * s.contrast for s in segments])
    cos_max = math.cos(math.radians(25))
    chains, seen = [], set()
    for seed in np.argsort(-score)[:8]:
        members = [int(seed)]
        used = np.zeros(n, bool)
        used[seed] = True
        for forward in (True, False):
            while True:
                tip_index = members[-1] if forward else members[0]
                direction = chain_direction([segments[i] for i in members], forward)
                a, b = ends[tip_index]
                tip = b if np.dot(b - a, direction) > 0 else a
                gap_vec = ends - tip                                 # (n, 2, 2)
                dist = np.hypot(gap_vec[..., 0], gap_vec[..., 1])
                near = np.argmin(dist, axis=1)
                vec = gap_vec[np.arange(n), near]
                along = vec @ direction
                lateral = np.abs(vec[:, 0] * direction[1] - vec[:, 1] * direction[0])
                ok = (~used & (np.abs(dirs @ direction) >= cos_max) & (along >= -2.0)
                      & (along <= bridge) & (lateral <= 2.0 + 0.15 * np.abs(along)))
                if not ok.any():
                    break
                cost = np.where(ok, along + 4.0 * lateral, np.inf)
                nxt = int(np.argmin(cost))
                used[nxt] = True
                if forward:
                    members.append(nxt)
                else:
                    members.insert(0, nxt)
        key = frozenset(members)
        if key in seen:
            continue
        seen.add(key)
        chains.append((float(score[members].sum()), [segments[i] for i in members]))
    chains.sort(key=lambda c: -c[0])
    return [c[1] for c in chains]


def coarse_gray(image: np.ndarray, coarse_size: int) -> tuple[np.ndarray, int]:
    """A reduced grey image (long side <= coarse_size) by 2x2 area halvings, and its scale."""
    if image.ndim == 3:
        # The green channel carries most of a steel scene's luminance and costs a third of a
        # full colour conversion; the refinement uses true grey at full resolution.
        gray = cv2.extractChannel(image, 1) if image.shape[2] >= 3 else image[:, :, 0].copy()
    else:
        gray = image
    scale = 1
    while max(gray.shape) > coarse_size and min(gray.shape) >= 64:
        h, w = gray.shape
        gray = cv2.resize(gray[:h - h % 2, :w - w % 2], (w // 2, h // 2),
                          interpolation=cv2.INTER_AREA)
        scale *= 2
    return gray, scale


def chain_direction(chain: list[Segment], forward: bool) -> np.ndarray:
    """Unit direction pointing out of the chain at its forward (or backward) end."""
    if len(chain) >= 2:
        a = chain[0].centre
        b = chain[-1].centre
        d = b - a if forward else a - b
        if np.linalg.norm(d) > 1e-6:
            seg = chain[-1] if forward else chain[0]
            sd = seg.direction if np.dot(seg.direction, d) > 0 else -seg.direction
            return sd
    d = chain[0].direction
    return d if forward else -d


def chain_centreline(chain: list[Segment], step: float) -> np.ndarray:
    """An ordered coarse centreline (N, 2) through a chain of segments."""
    pts = np.vstack([s.points for s in chain])
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    direction = vt[0]                                   # the chain's principal direction
    normal = np.array([-direction[1], direction[0]])
    t = (pts - centre) @ direction
    s = (pts - centre) @ normal
    bins = np.floor((t - t.min()) / step).astype(int)
    nb = int(bins.max()) + 1
    counts = np.bincount(bins, minlength=nb)
    sum_t = np.bincount(bins, weights=t, minlength=nb)
    sum_s = np.bincount(bins, weights=s, minlength=nb)
    ok = counts > 0
    tt = sum_t[ok] / counts[ok]
    ss = sum_s[ok] / counts[ok]
    line = centre + tt[:, None] * direction + ss[:, None] * normal
    # extend by half a coarse pixel past the extreme pixels
    if len(line) >= 2:
        line[0] -= 0.5 * direction
        line[-1] += 0.5 * direction
    return polyline.smooth(line, window=3)


def _line_kernels(length: int = 9) -> list[np.ndarray]:
    """Normalised line kernels along 0, 45, 90 and 135 deg (the paper's line filter idea)."""
    kernels = []
    c = length // 2
    for k in range(4):
        kern = np.zeros((length, length), np.float32)
        for i in range(length):
            off = i - c
            u, v = [(c + off, c), (c + off, c + off), (c, c + off), (c + off, c - off)][k]
            kern[v, u] = 1.0
        kernels.append(kern / kern.sum())
    return kernels


_LINE_KERNELS = _line_kernels()
