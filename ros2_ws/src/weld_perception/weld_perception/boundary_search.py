"""The seam of touching plates and fillet joints: a straight boundary between two surfaces (pure).

Where two plates touch there is no gap to see: the joint is the line where one surface (its
brightness, its texture) gives way to another. At a fillet or T joint seen in perspective it is
the corner where the upright plate's face meets the base plate, lit differently because it
faces another way. Neither is a dark valley, so ``gap_search`` and ``line_search`` see nothing
or the wrong line there. What this module looks for instead is a *long, straight, sharp step*
of the log grey level or of the local texture, the same sign all along:

1. *Work image*: true grey, area-reduced to a long side of ``line_work_size`` px (every length
   below is a fraction of the image's short side, whatever the camera's resolution); the log
   image lightly smoothed (``_SMOOTH_FRAC``) and a texture image (the log of the local spread
   of the log grey level in a window of ``_TEXTURE_FRAC`` of the short side).
2. *Proposals*: a Hough transform over the oriented gradient of both (``line_search``'s
   ``hough_peaks``: each pixel votes only for lines within a few degrees of its own edge
   direction), a few peaks of each.
3. *Verification* by profiles across each proposed line every ``short / 160`` px: a profile
   confirms a boundary when the step between its two sides (from ``_NEAR_FRAC`` to
   ``_FAR_FRAC`` of the short side) is at least ``boundary_min_step`` (log units), has the
   line's sign, and is sharp (most of it is reached within ``2 _NEAR_FRAC`` of the edge: lamp
   fall-off and vignetting are soft). The edge itself is located in each profile to a sub-pixel
   (the steepest point of the smoothed profile, a parabola through it), the boundary is the
   longest run of confirming profiles, a Huber line through their edges is verified again.
4. *What is not a joint*: a plate's outer edge against the table is also a straight sharp
   step. It is told apart by the caller (``SeamDetector``), from the evidence of the table
   beside it (``confidence.seam_evidence``: dark holes of a perforated table on one side, the
   likeness of the two sides, where the ends lie) together with this module's own measures
   (``boundary_features``), by a logistic model fitted on scenes of seed 1013 (not the hard
   set); a boundary below its ``min_boundary_evidence`` is not reported.

Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel [px].
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from weld_perception.line_search import clip_to_image, distinct_lines, hough_peaks, work_gray
from weld_perception.seam_profiles import longest_run
from weld_perception.seam_result import (JOINT_UNKNOWN, SeamResult, classify_orientation,
                                         no_seam, order_start_to_end, rescaled)

NAME = 'seam_detector/boundary_search'
_LOG_OFFSET = 12.0          # [grey] added before the log (as line_search)
_SMOOTH_FRAC = 1.0 / 400.0  # [1 of the short side] Gaussian smoothing of the log image
_TEXTURE_FRAC = 1.0 / 60.0  # [1 of the short side] window of the local spread (texture)
_NEAR_FRAC = 0.008          # [1 of the short side] side bands start this far from the edge
_FAR_FRAC = 0.035           # [1 of the short side] ... and end this far
_SEARCH_FRAC = 0.008        # [1 of the short side] edge searched this far across the line
_ALONG = 3                  # [work px] each profile averages 2 * _ALONG + 1 parallel lines
_PEAKS = 16                 # Hough peaks per channel
_VERIFIED = 14              # best screened proposals verified and refitted
# refits of a proposal at most (a Hough line can be a few deg off, and each refit sees the
# edge only within the search window)
_ITERATIONS = 8
_MIN_SHARPNESS = 0.55       # [1] share of the step reached within 2 x _NEAR_FRAC of the edge
_PARALLEL_DEG = 2.5         # [deg] two boundaries this parallel may be the edges of two plates
_PARALLEL_MIN_FRAC = 0.06   # [1 of the short side] ... when at least this far apart


@dataclasses.dataclass
class Boundary:
    """A verified straight boundary in work-image pixels."""

    p0: np.ndarray          # (2,) start of the confirmed run [work px]
    p1: np.ndarray          # (2,) end of the confirmed run [work px]
    frac: float             # [1] confirming profiles in the run
    step: float             # [log] median |step| of the grey level across it
    tex_step: float         # [log] median |step| of the texture across it
    sharpness: float        # [1] median share of the step reached near the edge
    dip: float              # [log] median depth of a crease at the edge below the darker side
    rms: float              # [work px] RMS distance of the edges from the line
    channel: str            # which evidence proposed it: 'level' or 'texture'

    @property
    def length(self) -> float:
        return float(np.hypot(*(self.p1 - self.p0)))

    @property
    def score(self) -> float:
        return self.length * self.frac * (self.step + 0.5 * self.tex_step)


class BoundarySearch:
    """The boundary search on one work image; cfg is the detector's DetectorConfig."""

    def __init__(self, gray: np.ndarray, cfg):
        self.cfg = cfg
        self.h, self.w = gray.shape
        self.short = float(min(self.h, self.w))
        logi = np.log(gray.astype(np.float32) + _LOG_OFFSET)
        self.level = cv2.GaussianBlur(logi, (0, 0), max(0.7, _SMOOTH_FRAC * self.short))
        win = max(3.0, _TEXTURE_FRAC * self.short)
        mean = cv2.blur(logi, (int(win) | 1, int(win) | 1))
        sq = cv2.blur(logi * logi, (int(win) | 1, int(win) | 1))
        self.texture = 0.5 * np.log(np.maximum(sq - mean * mean, 0.0) + 1e-4)
        self.step = max(2.0, self.short / 160.0)
        self.max_break = int(cfg.bridge_frac * self.short / self.step)
        self.near = max(2.0, _NEAR_FRAC * self.short)
        self.far = max(self.near + 3.0, _FAR_FRAC * self.short)
        self.search = max(2.0, _SEARCH_FRAC * self.short)

    # ------------------------------------------------------------------ profiles
    def _sample(self, img: np.ndarray, stations: np.ndarray, d: np.ndarray, n: np.ndarray,
                offs: np.ndarray) -> np.ndarray:
        """Profiles of img across the line at each station (K, M), each the mean of
        2 _ALONG + 1 parallel lines 1 px apart."""
        along = np.arange(-_ALONG, _ALONG + 1, dtype=np.float32)
        st = stations.astype(np.float32)
        offs = offs.astype(np.float32)
        maps = [(st[None, :, None, k] + np.float32(n[k]) * offs[None, None, :]
                 + np.float32(d[k]) * along[:, None, None]).reshape(-1, len(offs))
                for k in (0, 1)]
        sampled = cv2.remap(img, maps[0], maps[1], cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REFLECT)
        return sampled.reshape(len(along), len(stations), len(offs)).mean(axis=0)

    def profiles(self, p0: np.ndarray, p1: np.ndarray, step: float | None = None,
                 texture: bool = True):
        """Step measurement at stations every step along p0 -> p1 (work px).

        :param texture: measure the texture step too (else it is returned as zeros)
        :return: stations (K, 2), edge points (K, 2), level step (K,) [log] (the side at +n
            less the side at -n), texture step (K,) [log], sharpness (K,) [1], inside (K,)
            (both side bands inside the image)
        """
        step = self.step if step is None else step
        length = float(np.hypot(*(p1 - p0)))
        d = (p1 - p0) / max(length, 1e-9)
        n = np.array([-d[1], d[0]])
        k = np.arange(0.0, length + 1e-6, step)
        stations = p0 + k[:, None] * d
        half = int(math.ceil(self.search + self.far + 1))
        offs = np.arange(-half, half + 1, dtype=np.float32)
        prof = self._sample(self.level, stations, d, n, offs)
        rows = np.arange(len(stations))
        # the edge: the steepest point within the search window, either sign for now
        grad = np.gradient(prof, axis=1)
        near = np.abs(offs) <= self.search
        total = np.mean(prof[:, offs >= self.search + self.near], axis=1) \
            - np.mean(prof[:, offs <= -self.search - self.near], axis=1)
        signed = grad * np.sign(total)[:, None]
        m = np.argmax(np.where(near[None, :], signed, -np.inf), axis=1)
        last = len(offs) - 1
        y0 = signed[rows, np.clip(m - 1, 0, last)]
        y1 = signed[rows, m]
        y2 = signed[rows, np.clip(m + 1, 0, last)]
        den = y0 - 2.0 * y1 + y2
        sub = np.clip(np.where(den < -1e-9, 0.5 * (y0 - y2) / np.minimum(den, -1e-9), 0.0),
                      -0.5, 0.5)
        pos = offs[m] + sub
        edges = stations + n[None, :] * pos[:, None]
        # side levels relative to the located edge
        rel = offs[None, :] - pos[:, None]
        band_r = (rel >= self.near) & (rel <= self.far)
        band_l = (rel <= -self.near) & (rel >= -self.far)
        close_r = (rel >= self.near) & (rel <= 2.0 * self.near)
        close_l = (rel <= -self.near) & (rel >= -2.0 * self.near)

        def band_mean(p, band):
            return np.sum(p * band, axis=1) / np.maximum(band.sum(axis=1), 1)
        level_step = band_mean(prof, band_r) - band_mean(prof, band_l)
        close_step = band_mean(prof, close_r) - band_mean(prof, close_l)
        sharp = np.clip(close_step / np.where(np.abs(level_step) > 1e-6, level_step, 1e-6),
                        -1.0, 2.0)
        if texture:
            tex = self._sample(self.texture, stations, d, n, offs)
            tex_step = band_mean(tex, band_r) - band_mean(tex, band_l)
        else:
            tex_step = np.zeros(len(stations))
        # a crease at the edge: the lowest level within near of it below the darker side
        # (a concave corner is shaded, two touching plates leave a dark line; a plate's
        # outer edge against the table is a clean step)
        at_edge = np.where(np.abs(rel) <= self.near, prof, np.inf).min(axis=1)
        dip = np.minimum(band_mean(prof, close_l), band_mean(prof, close_r)) - at_edge
        reach = self.far + self.search
        # an edge at the limit of the search window is the line's error, not the edge
        inside = (np.abs(offs[m]) < self.search - 0.5) & np.all(
            [(stations[:, 0] + s * n[0] * reach >= 0)
             & (stations[:, 0] + s * n[0] * reach <= self.w - 1)
             & (stations[:, 1] + s * n[1] * reach >= 0)
             & (stations[:, 1] + s * n[1] * reach <= self.h - 1) for s in (-1, 1)], axis=0)
        self.last_dip = dip
        return stations, edges, level_step, tex_step, sharp, inside

    def confirms(self, level_step: np.ndarray, tex_step: np.ndarray, sharp: np.ndarray,
                 inside: np.ndarray, sign: float, min_step: float | None = None) -> np.ndarray:
        """Profiles that show the boundary: a sharp step of the line's sign (level) of at least
        min_step [log] (default boundary_min_step), inside the image."""
        min_step = self.cfg.boundary_min_step if min_step is None else min_step
        return inside & (level_step * sign >= min_step) & (sharp >= _MIN_SHARPNESS)

    # ------------------------------------------------------------------ candidates
    def verify(self, point: np.ndarray, direction: np.ndarray, channel: str,
               min_step: float | None = None) -> Boundary | None:
        """Verify the line through point along direction; refit it on its own edges until it
        stays (at most _ITERATIONS times)."""
        cand = None
        for _ in range(_ITERATIONS):
            seg = clip_to_image(point, direction, self.w, self.h, 2.0)
            if seg is None:
                return cand
            stations, edges, lstep, tstep, sharp, inside = self.profiles(seg[0], seg[1])
            usable = inside & (np.abs(lstep) > 1e-6)
            if usable.sum() < 3:
                return cand
            sign = float(np.sign(np.median(lstep[usable])))
            ok = self.confirms(lstep, tstep, sharp, inside, sign, min_step)
            if ok.sum() < 3:
                return cand
            lo, hi = longest_run(ok, self.max_break)
            sel = np.arange(lo, hi + 1)
            good = sel[ok[sel]]
            if len(good) < 3:
                return cand
            new_point, new_dir = _robust_line(edges[good])
            if new_dir @ direction < 0:
                new_dir = -new_dir
            t = (edges[good] - new_point) @ new_dir
            resid = (edges[good] - new_point) @ np.array([-new_dir[1], new_dir[0]])
            cand = Boundary(p0=new_point + t.min() * new_dir, p1=new_point + t.max() * new_dir,
                            frac=float(ok[sel].mean()), dip=float(np.median(self.last_dip[good])),
                            step=float(np.median(np.abs(lstep[good]))),
                            tex_step=float(np.median(np.abs(tstep[good]))),
                            sharpness=float(np.median(sharp[good])),
                            rms=float(np.sqrt(np.mean(resid ** 2))), channel=channel)
            moved = abs((point - new_point) @ np.array([-new_dir[1], new_dir[0]]))
            converged = moved < 0.3 and abs(new_dir @ direction) > math.cos(math.radians(0.3))
            point, direction = new_point, new_dir
            if converged:
                break
        return cand

    def screen(self, point: np.ndarray, direction: np.ndarray) -> float:
        """Quick evidence of a proposed line: confirmed length x median step, from profiles
        at twice the verification spacing along the whole line [work px x log]."""
        seg = clip_to_image(point, direction, self.w, self.h, 2.0)
        if seg is None:
            return 0.0
        _, _, lstep, tstep, sharp, inside = self.profiles(seg[0], seg[1], 2.0 * self.step,
                                                          texture=False)
        usable = inside & (np.abs(lstep) > 1e-6)
        if usable.sum() < 3:
            return 0.0
        sign = float(np.sign(np.median(lstep[usable])))
        ok = self.confirms(lstep, tstep, sharp, inside, sign)
        if ok.sum() < 3:
            return 0.0
        return float(ok.sum() * 2.0 * self.step * np.median(np.abs(lstep[ok])))

    def _oriented(self, img: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gradient magnitude, cos 2 theta, sin 2 theta) in hough_peaks' terms: its
        'normal angle' 0.5 atan2(sin 2 theta, cos 2 theta) is the gradient's direction."""
        gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3) * 0.125
        gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3) * 0.125
        mag = cv2.magnitude(gx, gy)
        # no votes from the border band (reflections of the border are not edges)
        b = int(max(2, self.near))
        mag[:b], mag[-b:], mag[:, :b], mag[:, -b:] = 0, 0, 0, 0
        return mag * self.short / 160.0, gx * gx - gy * gy, 2.0 * gx * gy

    def candidates(self) -> list[Boundary]:
        """Verified, distinct boundaries, best evidence first."""
        proposals = []
        for channel, img in (('level', self.level), ('texture', self.texture)):
            evidence = self._oriented(img)
            threshold = float(np.percentile(evidence[0], 90))
            for theta, rho in hough_peaks(evidence, threshold, _PEAKS):
                normal = np.array([math.cos(theta), math.sin(theta)])
                point, direction = rho * normal, np.array([-normal[1], normal[0]])
                quick = self.screen(point, direction)
                if quick > 0:
                    proposals.append((quick, point, direction, channel))
        proposals.sort(key=lambda p: -p[0])
        out = []
        for _, point, direction, channel in proposals[:_VERIFIED]:
            # a line both channels proposed converges to the same boundary: verified once
            if any(_on_line(c, point, direction) for c in out):
                continue
            cand = self.verify(point, direction, channel)
            if cand is not None:
                out.append(cand)
        return distinct_lines(out)


def _robust_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit direction) of a Huber line through pts, refitted without the points more
    than 3 median deviations (at least 1 px) off it."""
    vx, vy, x0, y0 = cv2.fitLine(pts.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
    d, p = np.array([vx, vy], float), np.array([x0, y0], float)
    resid = np.abs((pts - p) @ np.array([-d[1], d[0]]))
    keep = resid <= max(1.0, 3.0 * float(np.median(resid)))
    if 3 <= keep.sum() < len(pts):
        vx, vy, x0, y0 = cv2.fitLine(pts[keep].astype(np.float32), cv2.DIST_HUBER, 0, 0.01,
                                     0.01).ravel()
        d, p = np.array([vx, vy], float), np.array([x0, y0], float)
    return p, d


def _on_line(cand: Boundary, point: np.ndarray, direction: np.ndarray) -> bool:
    """The boundary lies along the line (point, unit direction): within 3 deg, and its middle
    within 3 px of it."""
    d = (cand.p1 - cand.p0) / max(cand.length, 1e-9)
    if abs(d @ direction) < math.cos(math.radians(3.0)):
        return False
    mid = 0.5 * (cand.p0 + cand.p1)
    return abs((mid - point) @ np.array([-direction[1], direction[0]])) <= 3.0


def raw_confidence(cand: Boundary, min_len: float) -> float:
    """[0..1] from the boundary's own evidence: confirming fraction (0.5 -> 0, 0.9 -> 1), step
    (1 at 3 x the minimum), length (1 at 1.5 x the minimum joint), straightness."""
    f_confirm = np.clip((cand.frac - 0.5) / 0.4, 0.0, 1.0)
    f_length = np.clip(cand.length / (1.5 * min_len), 0.0, 1.0)
    f_straight = np.clip(1.5 - cand.rms / 1.5, 0.0, 1.0)
    f_step = np.clip(cand.step / 0.3, 0.0, 1.0)
    return float(f_confirm * f_length * f_straight * f_step)


def parallel_sides(cand: Boundary, others: list[Boundary], short_side: float) -> int:
    """[0..2] The sides of cand on which another boundary runs parallel to it (within
    _PARALLEL_DEG, at least _PARALLEL_MIN_FRAC of the short side away): the two outer edges
    of two plates that meet lie on both sides of their joint, a plate's own other edge on one
    side of its outer edge only."""
    d = (cand.p1 - cand.p0) / max(cand.length, 1e-9)
    n = np.array([-d[1], d[0]])
    mid = 0.5 * (cand.p0 + cand.p1)
    sides = set()
    for other in others:
        if other is cand:
            continue
        do = (other.p1 - other.p0) / max(other.length, 1e-9)
        if abs(do @ d) < math.cos(math.radians(_PARALLEL_DEG)):
            continue
        off = float((0.5 * (other.p0 + other.p1) - mid) @ n)
        if abs(off) >= _PARALLEL_MIN_FRAC * short_side:
            sides.add(off > 0)
    return len(sides)


def boundary_features(cand: Boundary, short_side: float, parallel: int = 0
                      ) -> dict[str, float]:
    """This module's measures of a boundary, for the evidence model (``confidence``):
    b_step, b_tex_step [log], b_sharp [1], b_frac [1], b_rms [1 of the short side x 100],
    b_texture [0/1] (proposed by the texture channel), b_parallel [0..2] (``parallel_sides``),
    b_dip [log] the crease at the edge, b_dip_rel [1] the same over the step."""
    return {'b_step': cand.step, 'b_tex_step': cand.tex_step, 'b_sharp': cand.sharpness,
            'b_frac': cand.frac, 'b_rms': 100.0 * cand.rms / max(short_side, 1.0),
            'b_texture': float(cand.channel == 'texture'),
            'b_parallel': float(parallel),
            'b_dip': cand.dip, 'b_dip_rel': cand.dip / max(cand.step, 0.02)}


@dataclasses.dataclass
class Found:
    """A boundary as a SeamResult in the input image's pixels, with its own features."""

    result: SeamResult
    features: dict[str, float]


def find_boundaries(image: np.ndarray, cfg) -> tuple[list[Found], str]:
    """The candidate boundaries of one image (mono8 or bgr8), best evidence first, each long and
    confirmed enough to be a joint, as found SeamResults in the image's pixels; and the reason
    when there is none. The caller decides which (if any) is a joint."""
    gray, factor = work_gray(image, cfg.line_work_size)
    search = BoundarySearch(gray, cfg)
    min_len = cfg.min_length_frac * search.short
    cands = search.candidates()
    if not cands:
        return [], 'no long straight boundary between two surfaces'
    found, reasons = [], []
    for cand in cands:
        if cand.length < min_len:
            reasons.append(f'longest straight boundary confirmed over '
                           f'{cand.length * factor:.0f} px, shorter than the minimum joint '
                           f'({min_len * factor:.0f} px)')
            continue
        if cand.frac < cfg.line_min_confirm:
            reasons.append(f'boundary confirmed by only {cand.frac:.0%} of the profiles along '
                           f'it (at least {cfg.line_min_confirm:.0%})')
            continue
        poly = order_start_to_end(np.array([cand.p0, cand.p1]))
        width = 1.0                         # [work px] a boundary has no gap
        chord = poly[1] - poly[0]
        n = np.array([-chord[1], chord[0]]) / max(cand.length, 1e-9)
        result = SeamResult(
            found=True, polyline_px=poly, gap_px=width,
            orientation=classify_orientation(poly), joint_type=JOINT_UNKNOWN,
            confidence=raw_confidence(cand, min_len),
            edges_px=(poly - n * width / 2, poly + n * width / 2), detector=NAME,
            reason=f'boundary between two surfaces (step {cand.step:.2f} log) confirmed by '
                   f'{cand.frac:.0%} of the profiles along it; touching plates or a fillet '
                   'corner, joint type not determined')
        parallel = parallel_sides(cand, cands, search.short)
        found.append(Found(rescaled(result, factor),
                           boundary_features(cand, search.short, parallel)))
    return found, (reasons[0] if reasons else '')


def track_boundary(image: np.ndarray, prior: SeamResult, cfg) -> SeamResult:
    """Re-verify a boundary this search found, along itself only (a still scene).

    Profiles along the prior segment; when at least ``min_track_frac`` of them still show a
    sharp step of the prior's sign, the line is refitted on their edges and the prior's extent
    kept (the ends of a still joint do not move). Otherwise found is False (search again).
    """
    gray, factor = work_gray(image, cfg.line_work_size)
    prior_w = rescaled(prior, 1.0 / factor)
    search = BoundarySearch(gray, cfg)
    p0, p1 = (np.asarray(p, float) for p in prior_w.polyline_px[[0, -1]])
    _, edges, lstep, tstep, sharp, inside = search.profiles(p0, p1)
    usable = inside & (np.abs(lstep) > 1e-6)
    if usable.sum() < 3:
        return no_seam('boundary no longer inside the image', NAME)
    sign = float(np.sign(np.median(lstep[usable])))
    ok = search.confirms(lstep, tstep, sharp, inside, sign)
    if ok.mean() < cfg.min_track_frac:
        return no_seam(f'boundary no longer confirmed ({ok.mean():.0%} of the profiles along '
                       'it)', NAME)
    origin, d = _robust_line(edges[np.nonzero(ok)[0]])
    ends = origin + ((np.array([p0, p1]) - origin) @ d)[:, None] * d
    poly = order_start_to_end(ends)
    n = np.array([-d[1], d[0]])
    result = dataclasses.replace(
        prior_w, polyline_px=poly, orientation=classify_orientation(poly),
        edges_px=(poly - n * prior_w.gap_px / 2, poly + n * prior_w.gap_px / 2))
    return rescaled(result, factor)
