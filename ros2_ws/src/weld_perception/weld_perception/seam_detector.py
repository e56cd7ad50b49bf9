"""Find the weld seam (the joint line between two plates) in one camera image.

Pure module (OpenCV and numpy, no rclpy); the node, the CLI and the benchmark call it.

Two detectors with one result type, ``SeamResult`` (never raises on a bad scene: ``found`` is
False and ``reason`` says why):

- ``PaperPipeline``: the sequence of AL-Karkhi et al. 2022 as published, the baseline. Median
  filter, grayscale, top-hat (black for a dark gap, white for a bright bead), Otsu binarisation
  and morphology, Canny, the 3 x 3 convolution line filters (horizontal, vertical, +-45 deg) that
  pick the seam's orientation and suppress other edges, Hough lines; the seam is the centreline
  between the two strongest parallel lines (the plate edges).
- ``SeamDetector``: the improved detector. A coarse search on a reduced image (illumination
  normalised black top-hat, elongated connected structures chained across tack welds into one
  joint, orientation free, curved allowed), then a refinement at full resolution only across the
  seam: at stations along it, a profile perpendicular to the joint is sampled and the two plate
  edges are located with sub-pixel accuracy (parabola through the gradient extrema); the
  centreline is their midpoint, the gap their distance. Stations where the gap is bridged (tack
  welds) or absent (past the plate ends) are rejected; the joint's start and end are where valid
  stations stop, not the image border.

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
    dev = np.abs(np.cross(d, polyline_px - p0)) / length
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
    coarse_size: int = 320            # [px] the coarse image's long side is at most this
    max_gap_px: float = 30.0          # [px] widest gap expected
    min_length_frac: float = 0.2      # [1] shortest joint, as a fraction of the image's short side
    min_contrast: float = 0.18        # [1] gap darker than the plates by at least this fraction
    coarse_contrast: float = 0.15     # [1] relative top-hat threshold in the coarse search
    station_step_px: float = 8.0      # [px] spacing of the full-resolution profiles
    bridge_frac: float = 0.12         # [1] longest bridged stretch (tack welds), of short side
    straight_tol_px: float = 1.2      # [px] a seam whose stations stay this close is straight
    min_valid_frac: float = 0.5       # [1] stations that must show the gap along the joint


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
        """Find the seam in one image (mono8 (H, W) or bgr8 (H, W, 3), any size)."""
        cfg = self.config
        image = np.asarray(image)
        if image.size == 0 or image.ndim not in (2, 3):
            return no_seam(f'not an image: shape {image.shape}', self.name)
        if image.dtype != np.uint8:
            return no_seam(f'expected 8-bit pixels, got {image.dtype}', self.name)
        h, w = image.shape[:2]
        if min(h, w) < 32:
            return no_seam(f'image {w}x{h} is too small (at least 32 px a side)', self.name)
        small, scale = _coarse_gray(image, cfg.coarse_size)
        if float(small.std()) < 2.0:
            return no_seam(f'image is uniform (grey level std {small.std():.1f}): no plates or '
                           'no light', self.name)
        short_side = float(min(h, w))
        min_len = cfg.min_length_frac * short_side
        segments = self._segments(small, scale)
        if not segments:
            return no_seam('no dark line-like structure in the image', self.name)
        chain = self._best_chain(segments, cfg.bridge_frac * short_side / scale)
        chain_len = sum(s.extent for s in chain) * scale
        if chain_len < min_len:
            return no_seam(f'longest line-like structure is {chain_len:.0f} px, shorter than '
                           f'the minimum joint length {min_len:.0f} px', self.name)
        coarse = _chain_centreline(chain, step=max(2.0, cfg.station_step_px / scale))
        coarse_full = (coarse + 0.5) * scale - 0.5
        return self._refine(image, coarse_full, scale, min_len, short_side)

    # ------------------------------------------------------------------ coarse search
    def _segments(self, small: np.ndarray, scale: int) -> list[_Segment]:
        cfg = self.config
        radius = max(2, int(math.ceil(cfg.max_gap_px / scale / 2.0)) + 1)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        if cfg.polarity == 'dark':
            ref = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel)
            hat = cv2.subtract(ref, small)
        else:
            ref = cv2.morphologyEx(small, cv2.MORPH_OPEN, kernel)
            hat = cv2.subtract(small, ref)
            ref = small
        # Relative darkness: the same gap reads the same in dim and in bright light.
        rel = hat.astype(np.float32) / np.maximum(ref, 12).astype(np.float32)
        binary = (rel > cfg.coarse_contrast).astype(np.uint8)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
        if count <= 1:
            return []
        span = np.hypot(stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT])
        keep = np.nonzero(span >= 6.0)[0] + 1
        if len(keep) == 0:
            return []
        vs, us = np.nonzero(np.isin(labels, keep)) if len(keep) < count - 1 else \
            np.nonzero(labels)
        labs = labels[vs, us]
        order = np.argsort(labs, kind='stable')
        vs, us, labs = vs[order], us[order], labs[order]
        weights = rel[vs, us]
        bounds = np.searchsorted(labs, keep)
        ends = np.searchsorted(labs, keep, side='right')
        segments = []
        for start, stop in zip(bounds, ends):
            pts = np.column_stack([us[start:stop], vs[start:stop]]).astype(float)
            if len(pts) < 4:
                continue
            centre = pts.mean(axis=0)
            cov = np.cov((pts - centre).T)
            evals, evecs = np.linalg.eigh(cov)
            direction = evecs[:, 1]
            proj = (pts - centre) @ direction
            extent = float(proj.max() - proj.min()) + 1.0
            width = float(len(pts)) / extent
            if extent < 6.0 or width > max(3.0, 0.35 * extent):
                continue
            mid = centre + 0.5 * (proj.max() + proj.min()) * direction
            segments.append(_Segment(points=pts, centre=mid, direction=direction,
                                     extent=extent, width=width,
                                     contrast=float(weights[start:stop].mean())))
        return segments

    def _best_chain(self, segments: list[_Segment], bridge: float) -> list[_Segment]:
        """The joint: segments chained end to end across short breaks, best scoring chain."""
        ranked = sorted(segments, key=lambda s: s.extent * s.contrast, reverse=True)
        best, best_score = [ranked[0]], -1.0
        for seed in ranked[:6]:
            chain = [seed]
            used = {id(seed)}
            for forward in (True, False):
                while True:
                    tip_seg = chain[-1] if forward else chain[0]
                    a, b = tip_seg.ends()
                    # the chain's outward direction at this tip
                    direction = _chain_direction(chain, forward)
                    tip = b if np.dot(b - a, direction) > 0 else a
                    nxt = None
                    nxt_cost = float('inf')
                    for seg in segments:
                        if id(seg) in used:
                            continue
                        if abs(float(np.dot(seg.direction, direction))) < math.cos(
                                math.radians(25)):
                            continue
                        e1, e2 = seg.ends()
                        near = e1 if np.linalg.norm(e1 - tip) < np.linalg.norm(e2 - tip) else e2
                        gap_vec = near - tip
                        along = float(np.dot(gap_vec, direction))
                        lateral = abs(float(np.cross(direction, gap_vec)))
                        if along < -2.0 or along > bridge or lateral > 2.0 + 0.15 * along:
                            continue
                        cost = along + 4.0 * lateral
                        if cost < nxt_cost:
                            nxt, nxt_cost = seg, cost
                    if nxt is None:
                        break
                    used.add(id(nxt))
                    if forward:
                        chain.append(nxt)
                    else:
                        chain.insert(0, nxt)
            score = sum(s.extent * s.contrast for s in chain)
            if score > best_score:
                best, best_score = chain, score
        return best

    # ------------------------------------------------------------------ refinement
    def _refine(self, image: np.ndarray, coarse: np.ndarray, scale: int, min_len: float,
                short_side: float) -> SeamResult:
        cfg = self.config
        stations, normals = _resample(coarse, cfg.station_step_px)
        if len(stations) < 3:
            return no_seam('candidate too short to measure', self.name)
        half = int(math.ceil(max(cfg.max_gap_px * 0.75, 2.5 * scale) + 6))
        prof = _sample_profiles(image, stations, normals, half)
        centre_off, gap, contrast, valid = _measure_profiles(prof, half, cfg.min_contrast,
                                                             search=2.0 * scale + 2)
        n_valid = int(valid.sum())
        if n_valid < 3:
            return no_seam(f'candidate not confirmed at full resolution: {n_valid} of '
                           f'{len(stations)} profiles show two plate edges with a gap between',
                           self.name)
        centres = stations + normals * centre_off[:, None]
        run = _longest_run(valid, max_break=int(cfg.bridge_frac * short_side /
                                                cfg.station_step_px))
        if run is None:
            return no_seam('no continuous stretch of gap', self.name)
        lo, hi = run
        sel = np.arange(lo, hi + 1)
        sel_valid = sel[valid[sel]]
        length = float(np.sum(np.hypot(*np.diff(centres[sel_valid], axis=0).T)))
        if length < min_len:
            return no_seam(f'gap confirmed over {length:.0f} px only (minimum joint length '
                           f'{min_len:.0f} px)', self.name)
        frac = len(sel_valid) / float(len(sel))
        if frac < cfg.min_valid_frac:
            return no_seam(f'gap seen at only {frac:.0%} of the stations along the candidate',
                           self.name)
        pts = centres[sel_valid]
        # Outliers (spatter on the edge, a scratch crossing): far from a smooth curve.
        smooth = _smooth_polyline(pts, window=5)
        resid = np.hypot(*(pts - smooth).T)
        inlier = resid < max(2.0, 4.0 * float(np.median(resid)) + 0.5)
        pts = pts[inlier]
        gaps = gap[sel_valid][inlier]
        # Straight or not: the largest distance of stations from their best line.
        centre = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
        direction = vt[0]
        normal = np.array([-direction[1], direction[0]])
        dev = (pts - centre) @ normal
        if np.percentile(np.abs(dev), 95) <= cfg.straight_tol_px:
            t = (pts - centre) @ direction
            n_out = max(2, int(round((t.max() - t.min()) / 50.0)) + 1)
            ts = np.linspace(t.min(), t.max(), n_out)
            poly = centre + ts[:, None] * direction
        else:
            poly = _smooth_polyline(pts, window=7)
        poly = _order(poly)
        poly[:, 0] = np.clip(poly[:, 0], 0.0, image.shape[1] - 1.0)
        poly[:, 1] = np.clip(poly[:, 1], 0.0, image.shape[0] - 1.0)
        mean_contrast = float(np.mean(contrast[sel_valid]))
        confidence = float(np.clip(frac, 0, 1) * np.clip(mean_contrast / 0.4, 0, 1)
                           * np.clip(1.5 - float(np.std(dev)) / 2.0, 0, 1) ** 0.5)
        orientation = classify_orientation(poly, straight_tol_px=max(2.0, cfg.straight_tol_px))
        half_gap = 0.5 * float(np.median(gaps))
        pn = _normals_of(poly)
        edges = (poly - pn * half_gap, poly + pn * half_gap)
        note = '' if frac > 0.95 else f'gap bridged or hidden at {1 - frac:.0%} of the joint'
        return SeamResult(found=True, reason=note, polyline_px=poly,
                          gap_px=float(np.median(gaps)), orientation=orientation,
                          joint_type=JOINT_BUTT, confidence=min(1.0, confidence),
                          edges_px=edges, detector=self.name)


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
    if len(chain) == 1 or True:
        _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
        direction = vt[0]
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


def _measure_profiles(prof: np.ndarray, half: int, min_contrast: float,
                      search: float) -> tuple[np.ndarray, ...]:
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
    plate = np.minimum(lo_side, hi_side)
    contrast = (plate - gap_level) / np.maximum(plate, 12.0)
    steep = np.minimum(-grad[rows, il], grad[rows, ir])
    valid = ((contrast >= min_contrast) & (steep >= 0.15 * (plate - gap_level))
             & (il > 0) & (ir < n - 2) & (width > 0.3))
    return centre, width, contrast, valid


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
