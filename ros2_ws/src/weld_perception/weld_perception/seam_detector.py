"""Find the weld seam (the joint line between two plates) in one camera image.

Pure module (OpenCV and numpy, no rclpy); the node, the CLI and the benchmark call it.

Two detectors with one result type, ``SeamResult`` (never raises on a bad scene: ``found`` is
False and ``reason`` says why):

- ``PaperPipeline``: the sequence of AL-Karkhi et al. 2022 as published, the baseline. Median
  filter, grayscale, top-hat (black for a dark gap, white for a bright bead), Otsu binarisation
  and morphology, Canny, the 3 x 3 convolution line filters (horizontal, vertical, +-45 deg) that
  pick the seam's orientation and suppress other edges, Hough lines; the seam is the centreline
  between the two strongest parallel lines (the plate edges).
- ``SeamDetector.detect``: the improved detector. A coarse search on a reduced image (illumination
  normalised black top-hat, elongated connected structures chained across tack welds into one
  joint, orientation free, curved allowed), then a refinement at full resolution only across the
  seam: at stations along it, a profile perpendicular to the joint is sampled and the two plate
  edges are located with sub-pixel accuracy (parabola through the gradient extrema); the
  centreline is their midpoint, the gap their distance. Stations where the gap is bridged (tack
  welds) or absent (past the plate ends) are rejected; the joint's start and end are where valid
  stations stop, not the image border.
- ``SeamDetector.track``: for a still scene, re-measures a known seam along itself only (no
  coarse search), falling back to ``detect`` when the seam is no longer confirmed.

Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel [px].
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

# Orientation and joint type codes: the same numbers as weld_msgs/SeamPath.
ORIENTATION_UNKNOWN, ORIENTATION_HORIZONTAL, ORIENTATION_VERTICAL = 0, 1, 2
ORIENTATION_OBLIQUE, ORIENTATION_CURVED = 3, 4
JOINT_UNKNOWN, JOINT_BUTT, JOINT_T = 0, 1, 2
ORIENTATION_NAMES = {0: 'unknown', 1: 'horizontal', 2: 'vertical', 3: 'oblique', 4: 'curved'}
JOINT_NAMES = {0: 'unknown', 1: 'butt', 2: 't_joint'}


@dataclasses.dataclass
class SeamResult:
    """What a detector found in one image (all image quantities in full-resolution pixels)."""

    found: bool
    reason: str = ''                          # why nothing was found, or a note
    polyline_px: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros((0, 2)))   # (N, 2) [px] centreline, start to end
    gap_px: float = 0.0                       # [px] mean gap width
    orientation: int = ORIENTATION_UNKNOWN
    joint_type: int = JOINT_UNKNOWN
    confidence: float = 0.0                   # [0..1]
    edges_px: tuple[np.ndarray, np.ndarray] | None = None   # the two plate edges (N, 2) [px]
    branches_px: list[np.ndarray] = dataclasses.field(default_factory=list)  # T-joint stems
    detector: str = ''

    @property
    def endpoints_px(self) -> np.ndarray:
        """[u1, v1, u2, v2] [px] where the joint starts and ends (empty when not found)."""
        if not self.found or len(self.polyline_px) < 2:
            return np.zeros(0)
        return np.concatenate([self.polyline_px[0], self.polyline_px[-1]])

    @property
    def length_px(self) -> float:
        """[px] length along the polyline."""
        if len(self.polyline_px) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.polyline_px, axis=0).T)))

    @property
    def angle_deg(self) -> float:
        """Direction of the chord start -> end [deg] in the image, in [0, 180)."""
        if len(self.polyline_px) < 2:
            return float('nan')
        d = self.polyline_px[-1] - self.polyline_px[0]
        return float(np.degrees(np.arctan2(d[1], d[0])) % 180.0)

    def to_dict(self) -> dict:
        """JSON-ready summary (pixels)."""
        return {
            'found': bool(self.found),
            'reason': self.reason,
            'endpoints_px': [round(float(v), 2) for v in self.endpoints_px],
            'polyline_px': [[round(float(u), 2), round(float(v), 2)] for u, v in
                            self.polyline_px],
            'gap_px': round(float(self.gap_px), 3),
            'orientation': ORIENTATION_NAMES[self.orientation],
            'joint_type': JOINT_NAMES[self.joint_type],
            'confidence': round(float(self.confidence), 3),
            'detector': self.detector,
        }


def no_seam(reason: str, detector: str) -> SeamResult:
    """A result that says nothing was found, and why."""
    return SeamResult(found=False, reason=reason, detector=detector)


def classify_orientation(polyline_px: np.ndarray, straight_tol_px: float = 2.0,
                         axis_tol_deg: float = 10.0) -> int:
    """ORIENTATION_* of a polyline: CURVED when it leaves its chord by more than straight_tol."""
    if len(polyline_px) < 2:
        return ORIENTATION_UNKNOWN
    p0, p1 = polyline_px[0], polyline_px[-1]
    d = p1 - p0
    length = float(np.hypot(*d))
    if length == 0:
        return ORIENTATION_UNKNOWN
    rel = polyline_px - p0
    dev = np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / length
    if dev.max() > straight_tol_px:
        return ORIENTATION_CURVED
    angle = math.degrees(math.atan2(abs(d[1]), abs(d[0])))
    if angle <= axis_tol_deg:
        return ORIENTATION_HORIZONTAL
    if angle >= 90.0 - axis_tol_deg:
        return ORIENTATION_VERTICAL
    return ORIENTATION_OBLIQUE


def to_gray(image: np.ndarray) -> np.ndarray:
    """A uint8 (H, W) image from mono or BGR input."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


# =============================================================================================
# The paper's pipeline, as published: the baseline.
@dataclasses.dataclass(frozen=True)
class PaperConfig:
    """Parameters of the paper's sequence (sizes in full-resolution pixels)."""

    median_ksize: int = 5             # [px] median filter against flash and spatter
    tophat_ksize: int = 31            # [px] top-hat structuring element
    polarity: str = 'dark'            # 'dark' gap (black top-hat) or 'bright' bead (white)
    morph_ksize: int = 3              # [px] opening/closing after binarisation
    canny_low: float = 50.0
    canny_high: float = 150.0
    hough_threshold: int = 120        # [votes]
    min_separation_px: float = 2.0    # [px] plate edges closer than this are one edge


# The classic 3 x 3 line detection masks (Gonzalez & Woods), one per orientation [deg].
LINE_MASKS = {
    0: np.array([[-1, -1, -1], [2, 2, 2], [-1, -1, -1]], np.float32),
    90: np.array([[-1, 2, -1], [-1, 2, -1], [-1, 2, -1]], np.float32),
    # image v points down: the main diagonal runs at +45 deg, the anti-diagonal at 135 deg
    45: np.array([[2, -1, -1], [-1, 2, -1], [-1, -1, 2]], np.float32),
    135: np.array([[-1, -1, 2], [-1, 2, -1], [2, -1, -1]], np.float32),
}


class PaperPipeline:
    """The seam detector of AL-Karkhi et al. 2022, step by step (the baseline)."""

    name = 'paper'

    def __init__(self, config: PaperConfig | None = None):
        self.config = config or PaperConfig()

    def detect(self, image: np.ndarray) -> SeamResult:
        """Run the paper's sequence on one image (mono or BGR) and return the seam."""
        cfg = self.config
        if image is None or np.size(image) == 0:
            return no_seam('empty image', self.name)
        filtered = cv2.medianBlur(np.ascontiguousarray(image), cfg.median_ksize)
        gray = to_gray(filtered)
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.tophat_ksize, cfg.tophat_ksize))
        op = cv2.MORPH_BLACKHAT if cfg.polarity == 'dark' else cv2.MORPH_TOPHAT
        tophat = cv2.morphologyEx(gray, op, kernel)
        _, binary = cv2.threshold(tophat, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        small = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.morph_ksize, cfg.morph_ksize))
        binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, small)
        binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, small)
        edges = cv2.Canny(binary, cfg.canny_low, cfg.canny_high)
        if not edges.any():
            return no_seam('no edges after top-hat and binarisation', self.name)
        # Line filter: the orientation whose mask responds most is the seam's; keep its edges.
        responses = {a: cv2.filter2D(edges.astype(np.float32) / 255.0, -1, m)
                     for a, m in LINE_MASKS.items()}
        energy = {a: float(np.maximum(r, 0).sum()) for a, r in responses.items()}
        best_angle = max(energy, key=energy.get)
        line_edges = ((responses[best_angle] > 0) & (edges > 0)).astype(np.uint8) * 255
        lines = cv2.HoughLines(line_edges, 1, np.pi / 180, cfg.hough_threshold)
        if lines is None:
            return no_seam(f'Hough found no line with {cfg.hough_threshold} votes', self.name)
        lines = lines.reshape(-1, 2)
        # Hough theta is the normal's angle: a line at image angle a has theta = a + 90 deg.
        normal = math.radians((best_angle + 90) % 180)
        dtheta = np.abs(((lines[:, 1] - normal) + np.pi / 2) % np.pi - np.pi / 2)
        lines = lines[dtheta < math.radians(25)]
        if len(lines) == 0:
            return no_seam(f'no Hough line along the line filter orientation {best_angle} deg',
                           self.name)
        first = lines[0]
        rho0, theta0 = float(first[0]), float(first[1])
        second = None
        for rho, theta in lines[1:]:
            # same direction: compare rho after aligning theta
            r = rho if abs(theta - theta0) < np.pi / 2 else -rho
            if abs(r - rho0) >= cfg.min_separation_px and abs(r - rho0) < cfg.tophat_ksize:
                second = (float(r), float(theta0))
                break
        h, w = gray.shape
        if second is None:
            centre_rho, gap = rho0, 0.0
        else:
            centre_rho, gap = 0.5 * (rho0 + second[0]), abs(second[0] - rho0)
        poly = _clip_line(centre_rho, theta0, w, h)
        if poly is None:
            return no_seam('Hough line lies outside the image', self.name)
        edges_px = None
        if second is not None:
            a, b = _clip_line(rho0, theta0, w, h), _clip_line(second[0], theta0, w, h)
            if a is not None and b is not None:
                edges_px = (a, b)
        return SeamResult(found=True, polyline_px=poly, gap_px=gap,
                          orientation=classify_orientation(poly), joint_type=JOINT_BUTT,
                          confidence=1.0 if second is not None else 0.5, edges_px=edges_px,
                          detector=self.name)


def _clip_line(rho: float, theta: float, width: int, height: int) -> np.ndarray | None:
    """The segment (2, 2) [px] of the Hough line (rho, theta) inside a width x height image."""
    c, s = math.cos(theta), math.sin(theta)
    pts = []
    if abs(s) > 1e-9:
        for u in (0.0, width - 1.0):
            v = (rho - u * c) / s
            if -1e-6 <= v <= height - 1 + 1e-6:
                pts.append((u, v))
    if abs(c) > 1e-9:
        for v in (0.0, height - 1.0):
            u = (rho - v * s) / c
            if -1e-6 <= u <= width - 1 + 1e-6:
                pts.append((u, v))
    pts = sorted(set((round(u, 6), round(v, 6)) for u, v in pts))
    if len(pts) < 2:
        return None
    return np.array([pts[0], pts[-1]], dtype=float)


# =============================================================================================
# The improved detector.
@dataclasses.dataclass(frozen=True)
class DetectorConfig:
    """Parameters of ``SeamDetector`` (lengths in full-resolution pixels unless named)."""

    polarity: str = 'dark'            # 'dark': the gap is darker than the plates; 'bright'
    coarse_size: int = 640            # [px] the coarse image's long side is at most this
    max_gap_px: float = 20.0          # [px] widest gap expected
    min_length_frac: float = 0.3      # [1] shortest joint, as a fraction of the image's short side
    min_contrast: float = 0.25        # [1] gap darker than the plates by at least this fraction
    coarse_contrast: float = 0.3      # [1] line-strength threshold in the coarse search
    station_step_px: float = 8.0      # [px] spacing of the full-resolution profiles
    bridge_frac: float = 0.12         # [1] longest bridged stretch (tack welds), of short side
    straight_tol_px: float = 1.2      # [px] a seam whose stations stay this close is straight
    min_valid_frac: float = 0.5       # [1] stations that must show the gap along the joint
    max_candidates: int = 3           # [1] candidate joints checked at full resolution
    seed_length_frac: float = 0.4     # [1] shortest coarse candidate, of the minimum length
    track_search_px: float = 4.0      # [px] search window across a known seam when tracking
    min_track_frac: float = 0.6       # [1] profiles that must still show the gap to track
    work_max_side: int = 1600         # [px] larger images are halved until they fit


@dataclasses.dataclass
class _Segment:
    points: np.ndarray     # (N, 2) coarse px (u, v)
    centre: np.ndarray     # (2,)
    direction: np.ndarray  # (2,) unit
    extent: float          # coarse px along direction
    width: float           # coarse px across
    contrast: float        # mean relative top-hat

    def ends(self) -> tuple[np.ndarray, np.ndarray]:
        return (self.centre - 0.5 * self.extent * self.direction,
                self.centre + 0.5 * self.extent * self.direction)


class SeamDetector:
    """The improved seam detector: coarse search, full-resolution sub-pixel refinement."""

    name = 'seam_detector'

    def __init__(self, config: DetectorConfig | None = None):
        self.config = config or DetectorConfig()

    # ------------------------------------------------------------------ public
    def detect(self, image: np.ndarray) -> SeamResult:
        """Find the seam in one image (mono8 (H, W) or bgr8 (H, W, 3), any size).

        Images larger than ``work_max_side`` (a phone photo) are first reduced by 2 x 2 area
        halvings, so that pixel parameters keep their meaning; the result is in the input
        image's pixels.
        """
        image = np.asarray(image)
        if image.size == 0 or image.ndim not in (2, 3):
            return no_seam(f'not an image: shape {image.shape}', self.name)
        if image.dtype != np.uint8:
            return no_seam(f'expected 8-bit pixels, got {image.dtype}', self.name)
        h, w = image.shape[:2]
        if min(h, w) < 32:
            return no_seam(f'image {w}x{h} is too small (at least 32 px a side)', self.name)
        work, factor = _work_image(image, self.config.work_max_side)
        result = self._detect_native(work)
        return _rescaled(result, factor)

    def _detect_native(self, image: np.ndarray) -> SeamResult:
        cfg = self.config
        h, w = image.shape[:2]
        small, scale = _coarse_gray(image, cfg.coarse_size)
        if float(small.std()) < 2.0:
            return no_seam(f'image is uniform (grey level std {small.std():.1f}): no plates or '
                           'no light', self.name)
        short_side = float(min(h, w))
        min_len = cfg.min_length_frac * short_side
        segments = self._segments(small, scale)
        if not segments:
            return no_seam('no dark line-like structure in the image', self.name)
        chains = self._chains(segments, cfg.bridge_frac * short_side / scale)
        # Screen the candidates cheaply at full resolution (every other station), then refine
        # the most convincing one; the next only if it fails.
        screened, reasons = [], []
        for chain in chains[:cfg.max_candidates]:
            chain_len = sum(s.extent for s in chain) * scale
            # The coarse chain is only a seed (tack welds and glare break it); the joint's
            # length is checked after it has been followed at full resolution.
            if chain_len < cfg.seed_length_frac * min_len:
                reasons.append(f'longest line-like structure is {chain_len:.0f} px, too short '
                               f'to seed a joint of at least {min_len:.0f} px')
                continue
            coarse = _chain_centreline(chain, step=max(2.0, cfg.station_step_px / scale))
            coarse_full = (coarse + 0.5) * scale - 0.5
            score = self._screen(image, coarse_full, scale)
            if score > 0:
                screened.append((score, coarse_full))
            else:
                reasons.append('candidate not confirmed at full resolution: no profile shows '
                               'two plate edges with a gap between')
        screened.sort(key=lambda c: -c[0])
        best = None
        for _, coarse_full in screened[:2]:
            result = self._refine(image, coarse_full, scale, min_len, short_side)
            if not result.found:
                reasons.insert(0, result.reason)
            elif best is None or result.length_px * result.confidence > \
                    best.length_px * best.confidence:
                best = result
        if best is not None:
            return best
        return no_seam(reasons[0] if reasons else 'no candidate joint', self.name)

    def _screen(self, image: np.ndarray, coarse: np.ndarray, scale: int) -> float:
        """Quick score of a candidate: valid profile length x mean contrast [px]."""
        step = 2.0 * self.config.station_step_px
        stations, normals = _resample(coarse, step)
        if len(stations) < 3:
            return 0.0
        measure = _ProfileMeasure(image, self.config, search=2.0 * scale + 2)
        _, _, contrast, valid, _ = measure(stations, normals)
        if valid.sum() < 3:
            return 0.0
        return float(valid.sum() * step * np.mean(contrast[valid]) * valid.mean())

    # ------------------------------------------------------------------ coarse search
    def line_strength(self, small: np.ndarray, scale: int) -> np.ndarray:
        """Relative top-hat of the coarse image averaged along the best of 4 directions [1].

        The black top-hat (closing - image) keeps only dark structures narrower than the
        widest gap; dividing by the closing makes it a fraction of the local plate brightness,
        the same in dim and bright light. Averaging along a short line (the paper's line
        filter, at the coarse scale) keeps long thin lines and weakens texture.
        """
        cfg = self.config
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

    def _segments(self, small: np.ndarray, scale: int) -> list[_Segment]:
        """Elongated connected structures of the thresholded line strength (coarse px)."""
        cfg = self.config
        strength = self.line_strength(small, scale)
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
            segments.append(_Segment(points=pts, centre=mid, direction=direction,
                                     extent=float(proj.max() - proj.min()) + 1.0,
                                     width=float(width), contrast=contrast))
        segments.sort(key=lambda seg: -seg.extent * seg.contrast)
        return segments[:16]

    def _chains(self, segments: list[_Segment], bridge: float) -> list[list[_Segment]]:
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
                    direction = _chain_direction([segments[i] for i in members], forward)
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

    # ------------------------------------------------------------------ refinement
    def _refine(self, image: np.ndarray, coarse: np.ndarray, scale: int, min_len: float,
                short_side: float) -> SeamResult:
        cfg = self.config
        step = cfg.station_step_px
        stations, normals = _resample(coarse, step)
        if len(stations) < 3:
            return no_seam('candidate too short to measure', self.name)
        measure = _ProfileMeasure(image, cfg, search=2.0 * scale + 2)
        centres, gap, contrast, valid, sides = measure(stations, normals)
        n_valid = int(valid.sum())
        if n_valid < 3:
            return no_seam(f'candidate not confirmed at full resolution: {n_valid} of '
                           f'{len(stations)} profiles show two plate edges with a gap between',
                           self.name)
        max_break = int(cfg.bridge_frac * short_side / step)
        lo, hi = _longest_run(valid, max_break=max_break)
        sel = np.arange(lo, hi + 1)
        frac = float(valid[sel].mean())
        if frac < cfg.min_valid_frac:
            return no_seam(f'gap seen at only {frac:.0%} of the stations along the candidate',
                           self.name)
        keep = sel[valid[sel]]
        # The joint keeps its width and has plate on both sides all along: stations that
        # differ from the run's median (a plate edge running on past the joint with the table
        # beside it, a shadow) are not the joint.
        w_med = float(np.median(gap[keep]))
        s_med = np.median(sides[keep], axis=0)
        same = (np.abs(gap[keep] - w_med) <= max(2.0, 0.4 * w_med)) & \
            np.all(sides[keep] >= 0.6 * s_med[None, :], axis=1)
        if same.sum() >= 3:
            keep = keep[same]
        pts, gaps, cons = centres[keep], gap[keep], contrast[keep]
        # Orient each side level along the candidate's own station order.
        side_levels = sides[keep]
        # Follow the joint past the coarse candidate's ends (parts the coarse search missed,
        # or a curve), then locate each end to a pixel.
        n_checked = len(sel)
        for forward in (False, True):
            ref = side_levels[-8:] if forward else side_levels[:8]
            ref_gap = float(np.median(gaps[-8:] if forward else gaps[:8]))
            ext = _extend(measure, pts if forward else pts[::-1], step, max_break, image.shape,
                          np.median(ref, axis=0) if forward else np.median(ref, axis=0)[::-1],
                          ref_gap)
            e_pts, e_gap, e_con, checked = ext
            n_checked += checked
            if len(e_pts):
                if forward:
                    pts = np.vstack([pts, e_pts])
                    gaps, cons = np.concatenate([gaps, e_gap]), np.concatenate([cons, e_con])
                else:
                    pts = np.vstack([e_pts[::-1], pts])
                    gaps = np.concatenate([e_gap[::-1], gaps])
                    cons = np.concatenate([e_con[::-1], cons])
        return self._finish(pts, gaps, cons, image.shape, min_len,
                            lambda poly, gap_px: _joint_type(measure, poly, gap_px))

    def _finish(self, pts, gaps, cons, shape, min_len: float, joint_of) -> SeamResult:
        """The result from measured centres: outliers out, straight or polyline fit, scores."""
        cfg = self.config
        step = cfg.station_step_px
        pts, gaps, cons, resid = _reject_outliers(pts, gaps, cons)
        if len(pts) < 3:
            return no_seam('too few profiles show the gap', self.name)
        length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
        if length < min_len:
            return no_seam(f'gap confirmed over {length:.0f} px only (minimum joint length '
                           f'{min_len:.0f} px)', self.name)
        frac = min(1.0, len(pts) * step / max(length + step, 1.0))
        centre = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
        direction = vt[0]
        dev = (pts - centre) @ np.array([-direction[1], direction[0]])
        if np.percentile(np.abs(dev), 95) <= cfg.straight_tol_px:
            poly = _fit_line(pts)
        else:
            poly = _smooth_polyline(pts, window=5)
        poly = _order(poly)
        poly[:, 0] = np.clip(poly[:, 0], 0.0, shape[1] - 1.0)
        poly[:, 1] = np.clip(poly[:, 1], 0.0, shape[0] - 1.0)
        mean_contrast = float(np.mean(cons))
        rms_resid = float(np.sqrt(np.mean(resid ** 2)))
        confidence = float(np.clip(frac, 0, 1) * np.clip(mean_contrast / 0.4, 0, 1)
                           * np.clip(1.25 - rms_resid / 2.0, 0, 1))
        orientation = classify_orientation(poly, straight_tol_px=max(2.0, cfg.straight_tol_px))
        gap_px = float(np.median(gaps))
        pn = _normals_of(poly)
        edges = (poly - pn * gap_px / 2, poly + pn * gap_px / 2)
        joint = joint_of(poly, gap_px)
        if joint == JOINT_UNKNOWN:
            return no_seam('a dark line that ends inside the plate at both ends (plate on both '
                           'sides past its ends): a marker or scratch line, not a joint',
                           self.name)
        note = '' if frac > 0.95 else f'gap bridged or hidden at {1 - frac:.0%} of the joint'
        return SeamResult(found=True, reason=note, polyline_px=poly, gap_px=gap_px,
                          orientation=orientation, joint_type=joint,
                          confidence=min(1.0, confidence), edges_px=edges, detector=self.name)

    def track(self, image: np.ndarray, prior: SeamResult) -> SeamResult:
        """Re-measure a known seam in a new frame of the same still scene (no coarse search).

        Profiles are taken only along the prior seam, at full resolution, with a narrow search
        window. When fewer than ``min_track_frac`` of them still show the gap (the plates were
        moved, a hand covers them, the light changed) this falls back to ``detect``.
        """
        image = np.asarray(image)
        if not prior.found or len(prior.polyline_px) < 2 or image.ndim not in (2, 3) or \
                image.dtype != np.uint8 or min(image.shape[:2]) < 32:
            return self.detect(image)
        work, factor = _work_image(image, self.config.work_max_side)
        if factor == 1:
            return self._track_native(image, prior)
        tracked = self._track_native(work, _rescaled(prior, 1.0 / factor))
        return _rescaled(tracked, factor)

    def _track_native(self, image: np.ndarray, prior: SeamResult) -> SeamResult:
        cfg = self.config
        stations, normals = _resample(np.asarray(prior.polyline_px, float),
                                      cfg.station_step_px)
        if len(stations) < 3:
            return self._detect_native(image)
        measure = _ProfileMeasure(image, cfg, search=cfg.track_search_px)
        centres, gap, contrast, valid, _ = measure(stations, normals)
        if valid.mean() < cfg.min_track_frac:
            return self._detect_native(image)
        # keep the prior's end points: the ends of a still joint do not move
        keep = np.nonzero(valid)[0]
        pts = centres[keep]
        ends = np.array([stations[0], stations[-1]])
        moved = centres[keep[[0, -1]]] - stations[keep[[0, -1]]]
        pts = np.vstack([ends[0] + moved[0], pts, ends[1] + moved[1]])
        gaps = np.concatenate([gap[keep[:1]], gap[keep], gap[keep[-1:]]])
        cons = np.concatenate([contrast[keep[:1]], contrast[keep], contrast[keep[-1:]]])
        min_len = cfg.min_length_frac * float(min(image.shape[:2]))
        result = self._finish(pts, gaps, cons, image.shape, min_len,
                              lambda poly, gap_px: prior.joint_type)
        return result if result.found else self._detect_native(image)


def _work_image(image: np.ndarray, max_side: int) -> tuple[np.ndarray, int]:
    """The image reduced by 2 x 2 area halvings until its long side is <= max_side."""
    factor = 1
    while max(image.shape[:2]) > max_side:
        h, w = image.shape[:2]
        image = cv2.resize(image[:h - h % 2, :w - w % 2], (w // 2, h // 2),
                           interpolation=cv2.INTER_AREA)
        factor *= 2
    return image, factor


def _rescaled(result: SeamResult, factor: float) -> SeamResult:
    """A result in pixels of an image ``factor`` times larger (pixel centres kept)."""
    if factor == 1 or not result.found:
        return result

    def up(p):
        return (np.asarray(p, float) + 0.5) * factor - 0.5
    edges = None if result.edges_px is None else (up(result.edges_px[0]),
                                                  up(result.edges_px[1]))
    return dataclasses.replace(result, polyline_px=up(result.polyline_px),
                               gap_px=result.gap_px * factor, edges_px=edges)


class _ProfileMeasure:
    """Measures gap centre, width and contrast at stations of one full-resolution image."""

    def __init__(self, image: np.ndarray, cfg: DetectorConfig, search: float):
        self.image = image
        self.cfg = cfg
        self.search = search
        self.half = int(math.ceil(max(cfg.max_gap_px * 0.75, search) + 8))

    def __call__(self, stations: np.ndarray, normals: np.ndarray):
        """Centres (K, 2) [px], gap (K,) [px], contrast (K,), valid (K,), sides (K, 2) [grey].

        sides: the grey level of the plate left and right of the gap (along the normal).
        """
        prof = _sample_profiles(self.image, stations, normals, self.half)
        off, width, contrast, valid, sides = _measure_profiles(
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
            vals = vals[..., :3] @ _GRAY_WEIGHTS
        return vals.mean(axis=1)


_CHUNK = 16        # stations measured per step when following the joint


def _extend(measure: _ProfileMeasure, pts: np.ndarray, step: float, max_break: int,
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


def _reject_outliers(pts, gaps, cons):
    """Drop stations far from a smooth curve through their neighbours (spatter, scratches).

    The residual is measured across the joint only: stations are unevenly spaced where tack
    welds hide the gap, which shifts a moving average along the joint but not across it.
    """
    def across(p):
        smooth = _smooth_polyline(p, window=7)
        return np.abs(np.sum((p - smooth) * _normals_of(smooth), axis=1))
    for _ in range(2):
        if len(pts) < 5:
            break
        resid = across(pts)
        ok = resid < max(1.5, 4.0 * float(np.median(resid)) + 0.3)
        pts, gaps, cons = pts[ok], gaps[ok], cons[ok]
    return pts, gaps, cons, across(pts) if len(pts) >= 3 else np.zeros(len(pts))


def _fit_line(pts: np.ndarray) -> np.ndarray:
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


def _joint_type(measure: _ProfileMeasure, poly: np.ndarray, gap_px: float) -> int:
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


# ---------------------------------------------------------------------------------------------
# helpers of the improved detector
def _coarse_gray(image: np.ndarray, coarse_size: int) -> tuple[np.ndarray, int]:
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


def _chain_direction(chain: list[_Segment], forward: bool) -> np.ndarray:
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


def _chain_centreline(chain: list[_Segment], step: float) -> np.ndarray:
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
    return _smooth_polyline(line, window=3)


def _smooth_polyline(pts: np.ndarray, window: int) -> np.ndarray:
    """Moving-average smoothing (window points), ends kept by shrinking the window."""
    n = len(pts)
    if n < 3 or window < 2:
        return pts.copy()
    half = window // 2
    csum = np.vstack([np.zeros((1, 2)), np.cumsum(pts, axis=0)])
    idx = np.arange(n)
    lo = np.maximum(0, idx - half)
    hi = np.minimum(n, idx + half + 1)
    width = np.minimum(idx - lo, hi - 1 - idx)        # symmetric window keeps the ends
    lo, hi = idx - width, idx + width + 1
    return (csum[hi] - csum[lo]) / (hi - lo)[:, None]


def _normals_of(poly: np.ndarray) -> np.ndarray:
    tang = np.gradient(poly, axis=0) if len(poly) > 2 else np.repeat(
        (poly[-1:] - poly[:1]), len(poly), axis=0)
    tang /= np.maximum(np.hypot(*tang.T), 1e-9)[:, None]
    return np.column_stack([-tang[:, 1], tang[:, 0]])


def _resample(poly: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Stations every step [px] along a polyline, and the unit normal at each."""
    seg = np.hypot(*np.diff(poly, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < step:
        return poly[:0], poly[:0]
    n = int(s[-1] // step) + 1
    targets = np.linspace(0.0, s[-1], n)
    u = np.interp(targets, s, poly[:, 0])
    v = np.interp(targets, s, poly[:, 1])
    stations = np.column_stack([u, v])
    return stations, _normals_of(_smooth_polyline(stations, 5))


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
_GRAY_WEIGHTS = np.array([0.114, 0.587, 0.299], np.float32)   # B, G, R


def _sample_profiles(image: np.ndarray, stations: np.ndarray, normals: np.ndarray,
                     half: int) -> np.ndarray:
    """Grey profiles (K, 2 half + 1) [0..255] across the seam, averaged over 3 parallel lines."""
    offs = np.arange(-half, half + 1, dtype=np.float32)
    tang = np.column_stack([normals[:, 1], -normals[:, 0]]).astype(np.float32)
    base = stations.astype(np.float32)[:, None, :] + normals.astype(np.float32)[:, None, :] * \
        offs[None, :, None]
    maps = np.concatenate([base + tang[:, None, :] * d for d in (-2.0, 0.0, 2.0)], axis=0)
    sampled = cv2.remap(image, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
    if sampled.ndim == 3:
        sampled = sampled[..., :3] @ _GRAY_WEIGHTS
    k = len(stations)
    return (sampled[:k] + sampled[k:2 * k] + sampled[2 * k:]) / 3.0


def _measure_profiles(prof: np.ndarray, half: int, min_contrast: float, search: float,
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


def _longest_run(valid: np.ndarray, max_break: int) -> tuple[int, int] | None:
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


def _order(poly: np.ndarray) -> np.ndarray:
    """Start to end: left to right, or bottom to top for a seam within 45 deg of vertical."""
    d = poly[-1] - poly[0]
    if abs(d[0]) >= abs(d[1]):
        return poly if d[0] >= 0 else poly[::-1].copy()
    return poly if d[1] <= 0 else poly[::-1].copy()


def seam_in_base(result: SeamResult, camera) -> tuple[np.ndarray, float]:
    """The seam on the plate plane in base_link: points (N, 3) [m] and gap width [m].

    :param camera: a weld_perception.camera_model.CameraModel; pixels are undistorted and
        intersected with the plate plane, so lens distortion and a tilted camera are handled
    """
    if not result.found or len(result.polyline_px) == 0:
        return np.zeros((0, 3)), 0.0
    points = camera.pixel_to_plate(result.polyline_px)
    mid = len(result.polyline_px) // 2
    normal = _normals_of(result.polyline_px)[mid]
    centre = result.polyline_px[mid]
    across = camera.pixel_to_plate(np.array([centre - normal * result.gap_px / 2,
                                             centre + normal * result.gap_px / 2]))
    return points, float(np.linalg.norm(across[1] - across[0]))
