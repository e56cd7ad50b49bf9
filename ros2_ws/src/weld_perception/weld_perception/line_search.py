"""The general seam search for photographs: a long thin valley between two plates (pure).

What holds across real scenes (dim, uneven or over-exposed lamp light; rust, mill scale and
scratches; plates that touch; fillet joints seen in perspective; a perforated table, clamps or
a torch in view) is that the joint is a *long, straight, thin line darker than the surface on
both sides of it*: the gap, the shadow in the root of a fillet, or the dark crease where two
touching plates meet. Its brightness is not: it is the contrast relative to the surroundings
that stays, so everything here works on the log of the grey level (a dark line in dim light and
the same line in bright light give the same log contrast).

1. *Work image*: true grey, area-reduced to a long side of ``line_work_size`` px, so every
   length below is a fraction of the image, whatever the camera's resolution.
2. *Evidence*: at a few scales, the scale-normalised Hessian of the log image; a valley (the
   largest eigenvalue positive, much larger than the other) votes with its strength and its
   direction.
3. *Proposals*: a Hough transform over the oriented evidence (each pixel votes only for lines
   within a few degrees of its own direction), peaks per scale.
4. *Verification* along each proposed line, by profiles across it every few pixels: a profile
   confirms the joint when its minimum near the line is darker than *both* sides by
   ``line_min_depth`` (log units) and the two sides are of like brightness (plate and plate, not
   plate and table or shadow); a step edge, a soft shading boundary or a glare blob has no such
   dip. The joint is the longest run of confirming profiles (breaks up to ``bridge_frac`` of the
   short side: tack welds, glare); a Huber line through their dip centres is re-verified twice.
5. *Choice by evidence*: length x fraction of confirming profiles x median depth; a candidate
   that is too short, confirmed by too few profiles, or a line drawn on one plate (plate on
   both sides past both ends) is rejected with a reason. Confidence combines the confirming
   fraction, depth, straightness, length and the margin over the next distinct candidate.

Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel [px].
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from weld_perception.seam_profiles import line_maps, longest_run
from weld_perception.seam_result import (JOINT_UNKNOWN, SeamResult, classify_orientation,
                                         no_seam, order_start_to_end, rescaled, to_gray)

NAME = 'seam_detector/line_search'
_LOG_OFFSET = 12.0         # [grey] added before the log: a dip in the black is noise
_ALONG = 3                 # [work px] each profile averages 2 * _ALONG + 1 parallel lines
_SPREAD_DEG = 2            # [deg] a pixel votes for lines within this of its own direction
_PEAKS_PER_SCALE = 6       # Hough peaks verified per scale
_MAX_VOTERS = 30000        # strongest evidence pixels that vote
_VERIFIED = 5              # best screened proposals that are verified and refitted
# [1 of the short side] a line this long has the full length factor of the raw confidence.
# Fixed, not a multiple of min_length_frac: the evidence models are fitted on the raw
# confidence, and a shorter minimum joint must not raise the confidence of every longer line.
CLEAR_JOINT_FRAC = 0.45


@dataclasses.dataclass
class _Candidate:
    """A verified line in work-image pixels."""

    p0: np.ndarray          # (2,) start of the confirmed run
    p1: np.ndarray          # (2,) end of the confirmed run
    centres: np.ndarray     # (K, 2) dip centres of the confirming profiles
    frac: float             # [1] confirming profiles in the run
    depth: float            # [log] median depth of the dip below the lower side
    width: float            # [work px] median width of the dip at half depth
    rms: float              # [work px] RMS distance of the centres from the line
    flank: float            # [1] median ratio of the gentler to the steeper flank of the dip
    sigma: float            # [work px] scale of the evidence that proposed it

    @property
    def length(self) -> float:
        return float(np.hypot(*(self.p1 - self.p0)))

    @property
    def score(self) -> float:
        return self.length * self.frac * self.depth


def line_candidate(p0: np.ndarray, p1: np.ndarray, sigma: float) -> _Candidate:
    """A candidate that is only a line (p0 -> p1, work px, at scale sigma), for the checks
    along a line found otherwise (``LineSearch.drawn_on_one_plate``)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    return _Candidate(p0=p0, p1=p1, centres=np.array([p0, p1]), frac=1.0, depth=0.0,
                      width=0.0, rms=0.0, flank=1.0, sigma=sigma)


def work_gray(image: np.ndarray, work_size: int) -> tuple[np.ndarray, float]:
    """Grey work image (long side <= work_size, area reduction) and its factor (full / work)."""
    gray = to_gray(image)
    h, w = gray.shape
    factor = max(h, w) / float(work_size)
    if factor <= 1.0:
        return gray, 1.0
    size = (max(1, int(round(w / factor))), max(1, int(round(h / factor))))
    small = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
    return small, 0.5 * (w / size[0] + h / size[1])


def log_image(gray: np.ndarray) -> np.ndarray:
    """log(grey + offset) as float32: contrasts become ratios, the same in dim and bright light."""
    return np.log(gray.astype(np.float32) + _LOG_OFFSET)


def valley_evidence(logi: np.ndarray, sigma: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Strength [log] of dark lines at one scale sigma [px], and what gives their direction.

    Strength is sigma^2 times the Hessian's large eigenvalue (positive across a valley) less
    1.5 x the other's magnitude, so blobs (holes, glare) and flat shading score low. The
    normal across the valley is at 0.5 atan2(2 dxy, dxx - dyy), computed by ``hough_peaks``
    only where it is needed: (strength, dxx - dyy, 2 dxy).
    """
    b = cv2.GaussianBlur(logi, (0, 0), sigma)
    # ksize 3 second derivatives are 4 x the Hessian; the factor is folded into the strength
    dxx = cv2.Sobel(b, cv2.CV_32F, 2, 0, ksize=3)
    dyy = cv2.Sobel(b, cv2.CV_32F, 0, 2, ksize=3)
    dxy2 = cv2.Sobel(b, cv2.CV_32F, 1, 1, ksize=3) * 2.0
    diff = dxx - dyy
    disc = cv2.magnitude(diff, dxy2)                       # 2 x (large - small)
    trace = dxx + dyy                                      # large + small
    large, small = trace + disc, trace - disc              # 2 x each
    np.abs(small, out=small)
    large -= 1.5 * small
    np.maximum(large, 0.0, out=large)
    large *= sigma * sigma / 8.0
    return large, diff, dxy2


def hough_peaks(evidence: tuple[np.ndarray, np.ndarray, np.ndarray], threshold: float,
                count: int) -> list[tuple[float, float]]:
    """The count strongest lines (theta [rad], rho [px]) of the oriented evidence.

    Line: u cos(theta) + v sin(theta) = rho. Each pixel votes with its strength for the lines
    within _SPREAD_DEG of its own normal direction only (a tapered vote), 1 deg x 1 px bins.
    """
    strength, diff, dxy2 = evidence
    h, w = strength.shape
    vs, us = np.nonzero(strength > threshold)
    if len(vs) == 0:
        return []
    weights = strength[vs, us]
    if len(vs) > _MAX_VOTERS:
        keep = np.argpartition(-weights, _MAX_VOTERS)[:_MAX_VOTERS]
        vs, us, weights = vs[keep], us[keep], weights[keep]
    n_theta = 180
    diag = math.hypot(h, w)
    n_rho = int(2 * diag) + 2
    normal_angle = 0.5 * np.arctan2(dxy2[vs, us], diff[vs, us])
    t_bin = np.round((normal_angle % np.pi) * (n_theta / np.pi)).astype(np.int64)
    table = np.arange(n_theta) * (np.pi / n_theta)
    cos_t, sin_t = np.cos(table), np.sin(table)
    spreads = np.arange(-_SPREAD_DEG, _SPREAD_DEG + 1)
    t = (t_bin[None, :] + spreads[:, None]) % n_theta                  # (S, P)
    r = np.round(us[None, :] * cos_t[t] + vs[None, :] * sin_t[t] + diag).astype(np.int64)
    taper = 1.0 - np.abs(spreads) / (_SPREAD_DEG + 1.0)
    acc = np.bincount((t * n_rho + r).ravel(), weights=(taper[:, None] * weights).ravel(),
                      minlength=n_theta * n_rho)
    acc = cv2.GaussianBlur(acc.reshape(n_theta, n_rho).astype(np.float32), (5, 3), 0)
    local_max = acc >= cv2.dilate(acc, np.ones((9, 9), np.uint8))
    peaks = np.argwhere(local_max & (acc > 0))
    values = acc[peaks[:, 0], peaks[:, 1]]
    order = np.argsort(-values)[:count]
    return [(float(peaks[i, 0] * np.pi / n_theta), float(peaks[i, 1] - diag)) for i in order]


def clip_to_image(point: np.ndarray, direction: np.ndarray, width: int, height: int,
                  margin: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The segment of the line (point, unit direction) inside the image less a margin [px]."""
    lo = np.array([margin, margin])
    hi = np.array([width - 1.0 - margin, height - 1.0 - margin])
    t0, t1 = -np.inf, np.inf
    for k in range(2):
        if abs(direction[k]) < 1e-12:
            if not lo[k] <= point[k] <= hi[k]:
                return None
            continue
        a, b = (lo[k] - point[k]) / direction[k], (hi[k] - point[k]) / direction[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    if t1 - t0 < 2.0:
        return None
    return point + t0 * direction, point + t1 * direction


class LineSearch:
    """The general search on one work image; cfg is the detector's DetectorConfig."""

    def __init__(self, gray: np.ndarray, cfg):
        self.cfg = cfg
        self.logi = log_image(gray)
        self.h, self.w = gray.shape
        self.short = float(min(self.h, self.w))
        self.step = max(2.0, self.short / 160.0)            # [work px] profile spacing
        self.max_break = int(cfg.bridge_frac * self.short / self.step)

    # ------------------------------------------------------------------ profiles
    def profiles(self, p0: np.ndarray, p1: np.ndarray, sigma: float):
        """Dip measurement at stations every self.step along p0 -> p1 (work px).

        :return: stations (K, 2), dip centres (K, 2), depth (K,) [log], side difference
            (K,) [log], dip width at half depth (K,) [px], side levels (K, 2) [log], ratio of
            the gentler to the steeper flank of the dip (K,) [1]
        """
        d = (p1 - p0) / max(float(np.hypot(*(p1 - p0))), 1e-9)
        n = np.array([-d[1], d[0]])
        k = np.arange(0.0, float(np.hypot(*(p1 - p0))) + 1e-6, self.step)
        stations = p0 + k[:, None] * d
        core = max(1.5, 1.2 * sigma)                        # half width of the dip core
        inner, outer = int(round(2.0 * core)) + 1, int(round(4.5 * core)) + 2
        search = max(2.0, sigma)
        half = int(math.ceil(search + outer + 1))
        offs = np.arange(-half, half + 1, dtype=np.float32)
        along = np.arange(-_ALONG, _ALONG + 1, dtype=np.float32)
        sampled = cv2.remap(self.logi, *line_maps(stations, n, offs, d, along),
                            cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        prof = sampled.reshape(len(along), len(stations), len(offs)).mean(axis=0)
        rows = np.arange(len(stations))
        near = np.abs(offs) <= search
        m = np.argmin(np.where(near[None, :], prof, np.inf), axis=1)
        centre_level = prof[rows, m]
        idx = np.arange(inner, outer + 1)
        last = len(offs) - 1
        left = prof[rows[:, None], np.clip(m[:, None] - idx[None, :], 0, last)].mean(axis=1)
        right = prof[rows[:, None], np.clip(m[:, None] + idx[None, :], 0, last)].mean(axis=1)
        depth = np.minimum(left, right) - centre_level
        # sub-sample dip position: parabola through the minimum and its neighbours
        y0 = prof[rows, np.clip(m - 1, 0, last)]
        y2 = prof[rows, np.clip(m + 1, 0, last)]
        den = y0 - 2.0 * centre_level + y2
        sub = np.clip(np.where(den > 1e-6, 0.5 * (y0 - y2) / np.maximum(den, 1e-6), 0.0),
                      -0.5, 0.5)
        centres = stations + n[None, :] * (offs[m] + sub)[:, None]
        rel = offs[None, :] - offs[m][:, None]
        band = np.abs(rel) <= outer
        width = np.sum(band & (prof < (centre_level + 0.5 * depth)[:, None]), axis=1)
        # steepest descent into the dip from either side [log / px]
        grad = np.diff(prof, axis=1)                         # grad[i] between i and i + 1
        rel_g = rel[:, :-1] + 0.5
        fall = np.max(np.where((rel_g < 0) & (rel_g >= -outer), -grad, 0.0), axis=1)
        rise = np.max(np.where((rel_g > 0) & (rel_g <= outer), grad, 0.0), axis=1)
        flank_ratio = np.minimum(fall, rise) / np.maximum(np.maximum(fall, rise), 1e-6)
        return (stations, centres, depth, np.abs(left - right), width.astype(float),
                np.column_stack([left, right]), flank_ratio)

    def confirms(self, depth: np.ndarray, side_diff: np.ndarray,
                 flank_ratio: np.ndarray) -> np.ndarray:
        """Profiles that show the joint: a dip below both sides, sides of like brightness, and
        flanks of like steepness (the two plate edges; a shadow cast beside one plate's edge
        has a sharp flank at the edge and a soft one where it fades into the table)."""
        return ((depth >= self.cfg.line_min_depth)
                & (side_diff <= math.log(self.cfg.line_max_side_ratio))
                & (flank_ratio >= self.cfg.line_min_flank_ratio))

    # ------------------------------------------------------------------ candidates
    def verify(self, point: np.ndarray, direction: np.ndarray, sigma: float
               ) -> _Candidate | None:
        """Verify the line through point along direction; refit it twice on its own dips."""
        margin = 2.0
        cand = None
        for _ in range(3):
            seg = clip_to_image(point, direction, self.w, self.h, margin)
            if seg is None:
                return cand
            stations, centres, depth, side_diff, width, _, flanks = self.profiles(
                seg[0], seg[1], sigma)
            ok = self.confirms(depth, side_diff, flanks)
            if ok.sum() < 3:
                return cand
            lo, hi = longest_run(ok, self.max_break)
            sel = np.arange(lo, hi + 1)
            good = sel[ok[sel]]
            if len(good) < 3:
                return cand
            pts = centres[good].astype(np.float32)
            vx, vy, x0, y0 = cv2.fitLine(pts, cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
            new_dir = np.array([vx, vy], float)
            if new_dir @ direction < 0:
                new_dir = -new_dir
            new_point = np.array([x0, y0], float)
            t = (centres[good] - new_point) @ new_dir
            resid = (centres[good] - new_point) @ np.array([-new_dir[1], new_dir[0]])
            cand = _Candidate(p0=new_point + t.min() * new_dir, p1=new_point + t.max() * new_dir,
                              centres=centres[good], frac=float(ok[sel].mean()),
                              depth=float(np.median(depth[good])),
                              width=float(np.median(width[good])),
                              rms=float(np.sqrt(np.mean(resid ** 2))),
                              flank=float(np.median(flanks[good])), sigma=sigma)
            moved = abs((point - new_point) @ np.array([-new_dir[1], new_dir[0]]))
            converged = moved < 0.3 and abs(new_dir @ direction) > math.cos(math.radians(0.3))
            point, direction = new_point, new_dir
            if converged:
                break
        return cand

    def drawn_on_one_plate(self, cand: _Candidate) -> bool:
        """True when the surface beside the line runs on unchanged past both of its ends.

        A line drawn or scratched on a plate ends inside it; a joint ends where a plate ends
        or at the image border."""
        return self.ends_on_plate(cand) == 2

    def ends_on_plate(self, cand: _Candidate) -> int:
        """How many of the line's ends (0, 1, 2) lie inside a plate: the surface beside the
        line runs on unchanged past that end. An end at the image border gives no evidence
        (0 for it). Compared: the side levels of profiles beyond each end (from 2 to 10 % of
        the short side out) with those just inside, within 25 % (log 0.22).
        """
        d = (cand.p1 - cand.p0) / max(cand.length, 1e-9)
        reach = 0.1 * self.short
        ends_inside = 0
        for end, sign in ((cand.p0, -1.0), (cand.p1, 1.0)):
            out_a, out_b = end + sign * 0.02 * self.short * d, end + sign * reach * d
            in_a, in_b = end - sign * reach * d, end - sign * 0.02 * self.short * d
            seg_out = clip_to_image(out_a, sign * d, self.w, self.h, 2.0)
            if seg_out is None or float(np.hypot(*(seg_out[1] - seg_out[0]))) < 0.5 * (
                    reach - 0.02 * self.short) or not self._inside(out_b):
                continue                        # this end is at the border: no evidence
            sides_out = self.profiles(out_a, out_b, cand.sigma)[5]
            sides_in = self.profiles(in_a, in_b, cand.sigma)[5]
            diff = np.abs(np.median(sides_out, axis=0) - np.median(sides_in, axis=0))
            ends_inside += bool(np.all(diff <= 0.22))
        return ends_inside

    def clutter(self, cand: _Candidate) -> float:
        """[1] The largest fraction of confirming profiles along four lines parallel to the
        candidate, 3 and 6 % of the short side to either side: near 0 beside a joint on plain
        plates, high in a texture of parallel lines (brushing, streaks, a grating)."""
        d = (cand.p1 - cand.p0) / max(cand.length, 1e-9)
        n = np.array([-d[1], d[0]])
        worst = 0.0
        for k in (-2, -1, 1, 2):
            off = k * 0.03 * self.short * n
            seg = clip_to_image(0.5 * (cand.p0 + cand.p1) + off, d, self.w, self.h, 2.0)
            if seg is None:
                continue
            t = (np.array(seg) - cand.p0 - off) @ d
            a = cand.p0 + off + max(t.min(), 0.0) * d
            b = cand.p0 + off + min(t.max(), cand.length) * d
            if float(np.hypot(*(b - a))) < 0.5 * cand.length:
                continue
            _, _, depth, side_diff, _, _, flanks = self.profiles(a, b, cand.sigma)
            worst = max(worst, float(self.confirms(depth, side_diff, flanks).mean()))
        return worst

    def _inside(self, p: np.ndarray) -> bool:
        return 2.0 <= p[0] <= self.w - 3.0 and 2.0 <= p[1] <= self.h - 3.0

    def screen(self, point: np.ndarray, direction: np.ndarray, sigma: float) -> float:
        """Quick evidence of a proposed line: confirmed length x median depth, from profiles
        at twice the verification spacing along the whole line [work px x log]."""
        seg = clip_to_image(point, direction, self.w, self.h, 2.0)
        if seg is None:
            return 0.0
        step, self.step = self.step, 2.0 * self.step
        try:
            _, _, depth, side_diff, _, _, flanks = self.profiles(seg[0], seg[1], sigma)
        finally:
            self.step = step
        ok = self.confirms(depth, side_diff, flanks)
        return float(ok.sum() * 2.0 * step * np.median(depth[ok])) if ok.sum() >= 3 else 0.0

    def candidates(self) -> list[_Candidate]:
        """Verified, distinct candidate lines, best evidence first.

        Every Hough peak is screened (profiles at twice the spacing); the _VERIFIED best are
        verified and refitted."""
        proposals = []
        for sigma in self.cfg.line_sigmas:
            evidence = valley_evidence(self.logi, sigma)
            for theta, rho in hough_peaks(evidence, self.cfg.line_evidence, _PEAKS_PER_SCALE):
                normal = np.array([math.cos(theta), math.sin(theta)])
                point, direction = rho * normal, np.array([-normal[1], normal[0]])
                quick = self.screen(point, direction, sigma)
                if quick > 0:
                    proposals.append((quick, point, direction, sigma))
        proposals.sort(key=lambda p: -p[0])
        out = []
        for _, point, direction, sigma in proposals[:_VERIFIED]:
            cand = self.verify(point, direction, sigma)
            if cand is not None:
                out.append(cand)
        return distinct_lines(out)


def distinct_lines(candidates: list) -> list:
    """The candidates (anything with p0, p1 [px], length [px] and score) best score first,
    without those that are nearly the same line as a better one (same_line)."""
    distinct = []
    for cand in sorted(candidates, key=lambda c: -c.score):
        if not any(same_line(cand, other) for other in distinct):
            distinct.append(cand)
    return distinct


def same_line(a, b) -> bool:
    """Nearly the same line: within 3 deg, and a's middle within 3 px of b's line."""
    da = (a.p1 - a.p0) / max(a.length, 1e-9)
    db = (b.p1 - b.p0) / max(b.length, 1e-9)
    if abs(da @ db) < math.cos(math.radians(3.0)):
        return False
    mid = 0.5 * (a.p0 + a.p1)
    return abs((mid - b.p0) @ np.array([-db[1], db[0]])) <= 3.0


def confidence_of(cand: _Candidate, runner_up: _Candidate | None, clear_len: float,
                  clutter: float = 0.0) -> float:
    """[0..1] from the evidence: each factor is 1 for a clear joint and falls to 0.

    Fraction of confirming profiles (0.5 -> 0, 0.9 -> 1), median depth (1 at twice the
    minimum, ~ 30 % darker than the darker side), length (1 at clear_len: CLEAR_JOINT_FRAC of
    the short side), straightness (RMS of the dip centres about the line, against the dip's
    scale), symmetry of the two flanks (0.35 -> 0, 0.65 -> 1) and the margin over the next
    distinct candidate line, accepted or not (a second line with as much evidence halves it),
    and the clutter of lines parallel to it (``LineSearch.clutter``: 0.2 -> 1, 0.6 -> 0).
    """
    f_confirm = np.clip((cand.frac - 0.5) / 0.4, 0.0, 1.0)
    f_depth = np.clip(cand.depth / 0.3, 0.0, 1.0)
    f_length = np.clip(cand.length / clear_len, 0.0, 1.0)
    f_straight = np.clip(1.5 - cand.rms / (1.0 + 0.5 * cand.sigma), 0.0, 1.0)
    f_flank = np.clip((cand.flank - 0.35) / 0.3, 0.0, 1.0)
    ratio = runner_up.score / cand.score if runner_up is not None and cand.score > 0 else 0.0
    f_margin = np.clip(1.5 - ratio, 0.5, 1.0)
    f_clutter = np.clip((0.6 - clutter) / 0.4, 0.0, 1.0)
    return float(f_confirm * f_depth * f_length * f_straight * f_flank * f_margin * f_clutter)


def find_seam(image: np.ndarray, cfg) -> SeamResult:
    """The general search on one image (mono8 or bgr8); the result in the image's pixels."""
    gray, factor = work_gray(image, cfg.line_work_size)
    search = LineSearch(gray, cfg)
    min_len = cfg.min_length_frac * search.short
    cands = search.candidates()
    if not cands:
        return no_seam('no long thin line darker than both of its sides', NAME)
    reasons = []
    accepted = []
    for cand in cands:
        if cand.length < min_len:
            reasons.append(f'longest dark line confirmed over {cand.length * factor:.0f} px, '
                           f'shorter than the minimum joint ({min_len * factor:.0f} px)')
        elif cand.frac < cfg.line_min_confirm:
            reasons.append(f'dark line confirmed by only {cand.frac:.0%} of the profiles '
                           f'along it (at least {cfg.line_min_confirm:.0%})')
        elif cand.flank < cfg.line_min_flank_median:
            reasons.append(f'dark line with one sharp and one soft flank (steepness ratio '
                           f'{cand.flank:.2f}): a shadow beside one plate\'s edge, not a joint')
        elif search.drawn_on_one_plate(cand):
            reasons.append('a dark line with the same surface on both sides past both ends: '
                           'a marker or scratch line on one plate, not a joint')
        else:
            accepted.append(cand)
            break
    if not accepted:
        return no_seam(reasons[0], NAME)
    best = accepted[0]
    # the next distinct line with the most evidence, accepted or not: texture of parallel
    # lines (brushing, streaks) or a shadow beside the joint make the choice less certain
    others = [c for c in cands if c is not best]
    runner_up = others[0] if others else None
    poly = order_start_to_end(np.array([best.p0, best.p1]))
    n = np.array([-(poly[1] - poly[0])[1], (poly[1] - poly[0])[0]]) / max(best.length, 1e-9)
    gap = best.width
    result = SeamResult(
        found=True, polyline_px=poly, gap_px=gap,
        orientation=classify_orientation(poly), joint_type=JOINT_UNKNOWN,
        confidence=confidence_of(best, runner_up, CLEAR_JOINT_FRAC * search.short,
                                 search.clutter(best)),
        edges_px=(poly - n * gap / 2, poly + n * gap / 2), detector=NAME,
        reason=f'dark line confirmed by {best.frac:.0%} of the profiles along it; joint type '
               'not determined')
    return rescaled(result, factor)


def track_seam(image: np.ndarray, prior: SeamResult, cfg) -> SeamResult:
    """Re-verify a seam the line search found, along itself only (a still scene).

    Profiles along the prior segment at the scale nearest its dip width; when at least
    ``min_track_frac`` of them confirm it, the line is refitted on their dips and the prior's
    extent kept (the ends of a still joint do not move). Otherwise found is False, and the
    caller searches again.
    """
    gray, factor = work_gray(image, cfg.line_work_size)
    prior_w = rescaled(prior, 1.0 / factor)
    search = LineSearch(gray, cfg)
    p0, p1 = (np.asarray(p, float) for p in prior_w.polyline_px[[0, -1]])
    sigma = min(cfg.line_sigmas, key=lambda s: abs(s - prior_w.gap_px / 3.0))
    stations, centres, depth, side_diff, width, _, flanks = search.profiles(p0, p1, sigma)
    ok = search.confirms(depth, side_diff, flanks)
    if len(ok) < 3 or ok.mean() < cfg.min_track_frac:
        return no_seam(f'seam no longer confirmed ({ok.mean() if len(ok) else 0:.0%} of the '
                       'profiles along it)', NAME)
    good = np.nonzero(ok)[0]
    vx, vy, x0, y0 = cv2.fitLine(centres[good].astype(np.float32), cv2.DIST_HUBER, 0, 0.01,
                                 0.01).ravel()
    d, origin = np.array([vx, vy], float), np.array([x0, y0], float)
    ends = origin + ((np.array([p0, p1]) - origin) @ d)[:, None] * d
    resid = (centres[good] - origin) @ np.array([-d[1], d[0]])
    cand = _Candidate(p0=ends[0], p1=ends[1], centres=centres[good], frac=float(ok.mean()),
                      depth=float(np.median(depth[good])), width=float(np.median(width[good])),
                      rms=float(np.sqrt(np.mean(resid ** 2))),
                      flank=float(np.median(flanks[good])), sigma=sigma)
    poly = order_start_to_end(ends)
    n = np.array([-(poly[1] - poly[0])[1], (poly[1] - poly[0])[0]]) / max(cand.length, 1e-9)
    result = dataclasses.replace(
        prior_w, polyline_px=poly, gap_px=cand.width, orientation=classify_orientation(poly),
        confidence=min(prior.confidence, confidence_of(cand, None,
                                                       CLEAR_JOINT_FRAC * search.short)),
        edges_px=(poly - n * cand.width / 2, poly + n * cand.width / 2))
    return rescaled(result, factor)
