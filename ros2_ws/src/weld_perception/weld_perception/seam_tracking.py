"""Seam tracking during the weld: the seam ahead of the torch, measured in each frame (pure).

While the arm welds, the fixed camera keeps seeing the plates, the torch and the arc. The seam of
the plan (the reference, base_link metres, in weld order) says where to look; ``SeamTracker``
measures where the joint is *now*, ahead of the torch only:

1. *Flash frames*: the grey level of a sparse grid of pixels outside the arc glare around the
   torch tip (median, mean, saturated share) is compared with the running median of the last
   ``flash_history`` frames; a frame brighter by ``flash_ratio`` (or with a saturated share
   beyond ``flash_saturation``) is rejected whole (``flash`` True, found False). The glare at the
   tip is normal and is left out of the statistics.
2. *Stations*: every ``station_spacing`` [m] along the reference, from the torch's place along it
   (the tip's projection onto the reference) plus ``torch_mask_radius`` to the seam's end (or
   ``lookahead`` [m] ahead). Stations within ``torch_mask_radius`` of where the tip is (its foot
   on the plate and the plate point the tip hides from the camera) or within
   ``torch_body_radius`` of where the torch body hides the plate are skipped.
3. *Profiles*: at each station a grey profile across the reference, over +/- ``window`` [m] on
   the plate (converted to pixels through the calibration at that station), measured by
   ``seam_profiles.measure_profiles`` (the dark dip between two sharp plate edges, sub-pixel,
   with plate of like brightness on both sides). A profile whose sides do not look like the
   plates of the other stations (a torch, its shadow, glare) or whose gap is not the joint's
   width is rejected.
4. *Along the seam*: the lateral offsets [m] of the stations from the reference are fitted by a
   polynomial of ``fit_degree`` in arc length, robustly (a seeded RANSAC line, then trimmed
   least squares: stations more than ``outlier`` [m] off are dropped); every station is then
   measured again with a narrow window around the fit (a marker line or a shadow that was
   darker than the gap in the wide window no longer competes), and fitted again.
5. *Result*: the fitted seam at the kept stations, on the plate plane in base_link [m], in the
   reference's order (weld direction), only between the first and last measured station; their
   pixels; the gap width [m]; a confidence.

Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel [px].
Never raises on a bad frame: ``found`` is False and ``reason`` says why; a flash frame's reason
starts with 'flash frame rejected: ', and the last stretch of the seam, where fewer than
``min_stations`` stations are left past the torch mask, with 'end of the seam: ' (nothing is
lost there: nothing is left to measure).
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from weld_geometry import polyline
from weld_geometry.arm_model import ArmModel
from weld_geometry.forward_kinematics import dh_transform, forward_position
# The reasons of a flash frame and of the last stretch (nothing left ahead of the torch): the
# words are the message package's, so the driver and the report read the same ones.
from weld_msgs.tracking import END_OF_SEAM_PREFIX as END_OF_SEAM
from weld_msgs.tracking import FLASH_PREFIX

from weld_perception.camera_model import CameraModel
from weld_perception.seam_profiles import measure_profiles, sample_profiles

FLASH_GRID_STEP = 8          # [px] spacing of the pixels whose grey level the flash check uses
SATURATED = 250              # [grey] a pixel at least this bright is saturated
_RANSAC_TRIALS = 64          # line hypotheses tried for the robust start of the fit


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
    """Parameters of ``SeamTracker`` (SI units; pixels only where named)."""

    station_spacing: float = 2.0e-3    # [m] between stations along the reference
    window: float = 6.0e-3             # [m] half width of the search across the reference
    lookahead: float = 0.0             # [m] how far ahead of the torch to measure; 0 = to the end
    torch_mask_radius: float = 10.0e-3  # [m] no station this close to the torch tip
    torch_body_radius: float = 8.0e-3  # [m] no station this close to the torch body's shadow
    glare_radius: float = 30.0e-3      # [m] around the tip: left out of the flash check
    flash_ratio: float = 1.12          # [1] median or mean grey this much above recent: flash
    flash_saturation: float = 0.02     # [1] saturated share of the image (glare left out)
    flash_history: int = 15            # [frames] recent frames the flash check compares with
    min_contrast: float = 0.2          # [1] the gap darker than both plates by this fraction
    max_gap_px: float = 20.0           # [px] widest gap expected
    polarity: str = 'dark'             # 'dark' gap, or 'bright' (a bright line)
    fit_degree: int = 2                # [1] polynomial degree of the offset along the seam
    outlier: float = 0.3e-3            # [m] a station this far from the fit is an outlier
    temporal_frames: int = 5           # [frames] a station's offset is checked against its
    temporal_tolerance: float = 0.1e-3  # [m]  median over the last frames: this far off, out
    min_stations: int = 3              # [1] fewest measured stations for a found seam
    min_fraction: float = 0.3          # [1] fewest measured of the stations tried
    seed: int = 0                      # seed of the robust fit's random line hypotheses

    def problems(self) -> list[str]:
        """What is wrong with these values ([] when they are usable)."""
        out = []
        for name in ('station_spacing', 'window', 'outlier', 'max_gap_px',
                     'temporal_tolerance'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                out.append(f'{name} {value!r} must be a positive number')
        for name in ('lookahead', 'torch_mask_radius', 'torch_body_radius', 'glare_radius',
                     'flash_saturation', 'min_contrast', 'min_fraction'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                out.append(f'{name} {value!r} must be a number >= 0')
        if not self.flash_ratio > 1.0:
            out.append(f'flash_ratio {self.flash_ratio!r} must be above 1')
        if self.polarity not in ('dark', 'bright'):
            out.append(f"polarity {self.polarity!r}: expected 'dark' or 'bright'")
        if not 0 <= self.fit_degree <= 3:
            out.append(f'fit_degree {self.fit_degree!r} must be 0..3')
        if self.temporal_frames < 1:
            out.append(f'temporal_frames {self.temporal_frames!r} must be >= 1')
        if self.min_stations < 2 or self.flash_history < 1:
            out.append(f'min_stations {self.min_stations!r} must be >= 2 and flash_history '
                       f'{self.flash_history!r} >= 1')
        return out


@dataclasses.dataclass
class TrackResult:
    """The seam measured ahead of the torch in one frame."""

    found: bool
    reason: str = ''                     # why not found (flash: 'flash frame rejected: ...')
    points_m: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros((0, 3)))     # (M, 3) [m] base_link, weld order
    image_points_px: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros((0, 2)))     # (M, 2) [px] parallel to points_m
    confidence: float = 0.0              # [0..1]
    gap_width_m: float = 0.0             # [m] median gap width of the kept stations
    gap_width_px: float = 0.0            # [px] the same in the image
    flash: bool = False                  # the frame was rejected as a flash frame
    torch_s_m: float = float('nan')      # [m] the torch's place along the reference (nan: none)
    stations_tried: int = 0              # [1] stations ahead of the torch, outside the masks
    stations_used: int = 0               # [1] stations kept (== len(points_m))
    # [m] lateral offset from the reference at the first kept station (left of the weld
    # direction +)
    offset_m: float = 0.0
    residual_rms_m: float = 0.0          # [m] RMS of the kept stations about the fit


def _lost(reason: str, **kw) -> TrackResult:
    return TrackResult(found=False, reason=reason, **kw)


class SeamTracker:
    """Measures the seam ahead of the torch, frame by frame, against the plan's seam."""

    def __init__(self, camera: CameraModel, config: TrackerConfig | None = None):
        self.camera = camera
        self.config = config or TrackerConfig()
        problems = self.config.problems()
        if problems:
            raise ValueError('tracker config: ' + '; '.join(problems))
        self._history: collections.deque = collections.deque(
            maxlen=self.config.flash_history)
        self._offsets: collections.deque = collections.deque(
            maxlen=max(1, self.config.temporal_frames - 1))
        self._temporal_ref = None
        self.flash_frames = 0            # frames rejected as flash frames since reset()

    def reset(self) -> None:
        """Forget the recent frames (brightness, offsets): a new weld, another scene."""
        self._history.clear()
        self._offsets.clear()
        self.flash_frames = 0

    # ------------------------------------------------------------------ the frame
    def measure(self, image: np.ndarray, reference_seam_m: np.ndarray,
                torch_tip_m: np.ndarray | None, torch_body_m: np.ndarray | None = None,
                camera: CameraModel | None = None) -> TrackResult:
        """The seam ahead of the torch in one frame.

        :param image: mono8 (H, W) or bgr8 (H, W, 3), the camera's size
        :param reference_seam_m: (N, 3) [m] base_link, the plan's seam, weld start to end
        :param torch_tip_m: (3,) [m] base_link, the contact tip (forward kinematics); None when
            unknown (the whole reference is measured, only the profile checks reject the torch)
        :param torch_body_m: (K, 3) [m] base_link, points along the torch body / forearm from
            the tip up (optional); the plate they hide from the camera is skipped
        :param camera: the camera for this image (default: the tracker's)
        """
        cfg = self.config
        camera = camera or self.camera
        image = np.asarray(image)
        if image.ndim not in (2, 3) or image.dtype != np.uint8 or min(image.shape[:2]) < 32:
            return _lost(f'not an 8-bit image: shape {image.shape}, {image.dtype}')
        if image.shape[:2] != (camera.height, camera.width):
            return _lost(f'image {image.shape[1]}x{image.shape[0]} px is not the camera\'s '
                         f'{camera.width}x{camera.height} px')
        ref = np.asarray(reference_seam_m, dtype=float)
        tip = None if torch_tip_m is None else np.asarray(torch_tip_m, float).reshape(3)
        if tip is not None and not np.all(np.isfinite(tip)):
            tip = None
        flash = self._flash_check(image, camera, tip)
        if flash:
            self.flash_frames += 1
            return _lost(f'{FLASH_PREFIX}{flash}', flash=True)
        if ref.ndim != 2 or ref.shape[1] != 3 or len(ref) < 2 or not np.all(np.isfinite(ref)):
            return _lost(f'no reference seam to track: points of shape {ref.shape} (at least '
                         '2 finite (x, y, z) needed)')
        xy = ref[:, :2]
        cum = polyline.cumulative_arc_length(xy)
        length = float(cum[-1])
        if length < 2 * cfg.station_spacing:
            return _lost(f'reference seam is {length * 1e3:.1f} mm long: too short to track')
        z = camera.plate_surface_z
        torch_s = float('nan')
        start = 0.0
        hidden = np.zeros((0, 2))
        if tip is not None:
            torch_s = float(polyline.project_to_polyline(tip[None, :2], xy).arc_length[0])
            start = torch_s + cfg.torch_mask_radius
            hidden = self._hidden_by(camera, tip[None])
        stop = length if cfg.lookahead <= 0 else min(length, torch_s + cfg.lookahead
                                                     if tip is not None else cfg.lookahead)
        left = cfg.min_stations * cfg.station_spacing
        if tip is not None and stop >= length - 1e-9 and length - start < left:
            # the torch is near the seam's end: not a lost seam, the driver can tell
            return _lost(f'{END_OF_SEAM}torch at {torch_s * 1e3:.1f} mm of a '
                         f'{length * 1e3:.1f} mm seam, less than {left * 1e3:.1f} mm '
                         f'({cfg.min_stations} stations) left past its '
                         f'{cfg.torch_mask_radius * 1e3:.1f} mm mask', torch_s_m=torch_s)
        if stop - start < cfg.station_spacing:
            return _lost(f'nothing ahead of the torch to measure: torch at '
                         f'{torch_s * 1e3:.1f} mm of a {length * 1e3:.1f} mm seam, mask '
                         f'{cfg.torch_mask_radius * 1e3:.1f} mm', torch_s_m=torch_s)
        # stations on a grid fixed to the reference, so a station is the same place in every
        # frame (the temporal median below)
        sp = cfg.station_spacing
        s = np.arange(math.ceil(start / sp - 1e-9), math.floor(stop / sp + 1e-9) + 1) * sp
        pts = np.column_stack([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])])
        h = 0.5 * cfg.station_spacing
        tan = np.column_stack([np.interp(s + h, cum, xy[:, 0]) - np.interp(s - h, cum, xy[:, 0]),
                               np.interp(s + h, cum, xy[:, 1]) - np.interp(s - h, cum, xy[:, 1])])
        tan /= np.maximum(np.linalg.norm(tan, axis=1), 1e-12)[:, None]
        nrm = np.column_stack([-tan[:, 1], tan[:, 0]])        # left of the weld direction
        keep = np.ones(len(s), bool)
        if tip is not None:
            foot = np.vstack([tip[:2], hidden])
            keep &= _distance_to_segment(pts, foot[0], foot[1]) > cfg.torch_mask_radius
        if torch_body_m is not None and cfg.torch_body_radius > 0:
            body = np.asarray(torch_body_m, float).reshape(-1, 3)
            body = body[np.all(np.isfinite(body), axis=1)]
            if len(body):
                shade = self._hidden_by(camera, body)
                if tip is not None:
                    shade = np.vstack([tip[None, :2], shade])
                keep &= polyline.distance_to_polyline(pts, shade) > cfg.torch_body_radius \
                    if len(shade) > 1 else np.linalg.norm(pts - shade, axis=1) > \
                    cfg.torch_body_radius
        s, pts, nrm = s[keep], pts[keep], nrm[keep]
        tried = len(s)
        if tried < cfg.min_stations:
            return _lost(f'only {tried} stations ahead of the torch outside its mask (at least '
                         f'{cfg.min_stations}): torch at {torch_s * 1e3:.1f} mm of '
                         f'{length * 1e3:.1f} mm', torch_s_m=torch_s, stations_tried=tried)
        pts3 = np.column_stack([pts, np.full(len(pts), z)])
        nrm3 = np.column_stack([nrm, np.zeros(len(nrm))])
        h_img, w_img = image.shape[:2]
        # pass 1: the wide window, centred on the reference
        off, width, contrast, ok, px_per_m, sides = self._profiles(
            image, camera, pts3, nrm3, np.zeros(len(s)), cfg.window)
        ok = self._joint_like(ok, width, sides)
        if ok.sum() < cfg.min_stations:
            return _lost(f'joint seen at only {int(ok.sum())} of {tried} stations ahead of the '
                         f'torch (at least {cfg.min_stations})', torch_s_m=torch_s,
                         stations_tried=tried)
        inl, coef = self._robust_fit(s, off, ok)
        if coef is None:
            return _lost(f'no consistent seam at {int(ok.sum())} stations ahead of the torch: '
                         f'their offsets do not lie on one smooth line within '
                         f'{cfg.outlier * 1e3:.2f} mm', torch_s_m=torch_s, stations_tried=tried)
        # pass 2: a narrow window around the fit, so nothing darker nearby competes
        pred = np.polyval(coef, s)
        narrow = max(3.0 / float(np.median(px_per_m)), 2.0 * cfg.outlier)
        off2, width2, contrast2, ok2, px_per_m, sides = self._profiles(
            image, camera, pts3, nrm3, pred, narrow)
        ok2 = self._joint_like(ok2, width2, sides)
        ok2 = self._temporal(ref, s, off2, ok2)
        inl, coef2 = self._robust_fit(s, off2, ok2, start=coef)
        off, width, contrast = off2, width2, contrast2
        used = int(inl.sum()) if coef2 is not None else 0
        coef = coef2
        if used < cfg.min_stations or used < cfg.min_fraction * tried:
            return _lost(f'joint measured at only {used} of {tried} stations ahead of the torch '
                         f'(at least {cfg.min_stations} and {cfg.min_fraction:.0%} needed)',
                         torch_s_m=torch_s, stations_tried=tried)
        idx = np.nonzero(inl)[0]
        fit = np.polyval(coef, s[idx])
        out = pts3[idx] + nrm3[idx] * fit[:, None]
        pix = camera.project(out)
        inside = (pix[:, 0] >= 0) & (pix[:, 0] <= w_img - 1) & (pix[:, 1] >= 0) & \
            (pix[:, 1] <= h_img - 1)
        idx, out, pix, fit = idx[inside], out[inside], pix[inside], fit[inside]
        if len(idx) < cfg.min_stations:
            return _lost('the measured seam lies outside the image', torch_s_m=torch_s,
                         stations_tried=tried)
        resid = off[idx] - fit
        rms = float(np.sqrt(np.mean(resid ** 2)))
        gap_px = float(np.median(width[idx]))
        gap_m = float(np.median(width[idx] / px_per_m[idx]))
        rms_px = rms * float(np.median(px_per_m[idx]))
        confidence = float(np.clip(len(idx) / tried, 0, 1)
                           * np.clip(float(np.mean(contrast[idx])) / 0.4, 0, 1)
                           * np.clip(1.25 - rms_px / 2.0, 0, 1))
        return TrackResult(found=True, reason='', points_m=out, image_points_px=pix,
                           confidence=min(1.0, confidence), gap_width_m=gap_m,
                           gap_width_px=gap_px, torch_s_m=torch_s, stations_tried=tried,
                           stations_used=len(idx), offset_m=float(fit[0]),
                           residual_rms_m=rms)

    # ------------------------------------------------------------------ stages
    def _flash_check(self, image: np.ndarray, camera: CameraModel,
                     tip: np.ndarray | None) -> str:
        """Why this frame is a flash frame ('' when it is not); the frame joins the history."""
        cfg = self.config
        step = FLASH_GRID_STEP
        grid = image[step // 2::step, step // 2::step]
        if grid.ndim == 3:
            grid = grid[..., 1] if grid.shape[2] >= 3 else grid[..., 0]
        values = grid
        if tip is not None and cfg.glare_radius > 0:
            u, v = camera.project(tip[None])[0]
            r_px = cfg.glare_radius * camera.fx / max(camera.translation[2] - tip[2], 1e-3)
            gv, gu = np.ogrid[step // 2:image.shape[0]:step, step // 2:image.shape[1]:step]
            outside = (gu - u) ** 2 + (gv - v) ** 2 > r_px ** 2
            values = grid[outside]
        values = np.asarray(values).ravel()
        if values.size == 0:
            return ''
        median = float(np.median(values))
        mean = float(values.mean())
        sat = float(np.count_nonzero(values >= SATURATED)) / values.size
        why = ''
        if len(self._history) >= min(3, cfg.flash_history):
            hist = np.array(self._history)
            ref_med, ref_mean, ref_sat = np.median(hist, axis=0)
            if median > cfg.flash_ratio * max(ref_med, 1.0):
                why = (f'median grey {median:.0f} is {median / max(ref_med, 1.0):.2f}x the '
                       f'last {len(hist)} frames\' {ref_med:.0f} (flash_ratio '
                       f'{cfg.flash_ratio:g})')
            elif mean > cfg.flash_ratio * max(ref_mean, 1.0):
                why = (f'mean grey {mean:.0f} is {mean / max(ref_mean, 1.0):.2f}x the last '
                       f'{len(hist)} frames\' {ref_mean:.0f} (flash_ratio {cfg.flash_ratio:g})')
            elif sat > max(cfg.flash_saturation, 3.0 * ref_sat):
                why = (f'{sat:.1%} of the image saturated away from the arc (last frames '
                       f'{ref_sat:.1%}, flash_saturation {cfg.flash_saturation:.1%})')
        elif sat > cfg.flash_saturation:
            why = (f'{sat:.1%} of the image saturated away from the arc (flash_saturation '
                   f'{cfg.flash_saturation:.1%})')
        self._history.append((median, mean, sat))
        return why

    def _temporal(self, ref: np.ndarray, s: np.ndarray, off: np.ndarray,
                  ok: np.ndarray) -> np.ndarray:
        """ok without the stations whose offset is more than temporal_tolerance from their
        median over the previous temporal_frames - 1 measured frames (where there are any).

        A spatter streak or a spark lies along the gap in one frame only, while the plates move
        a few micrometres per frame; this frame's own values are kept (no lag). A real, sudden
        move is followed once it fills half the history. A new reference (another seam)
        starts the history again.
        """
        cfg = self.config
        key = (ref.shape, ref[0].round(6).tobytes(), ref[-1].round(6).tobytes())
        if key != self._temporal_ref:
            self._temporal_ref = key
            self._offsets.clear()
        grid = np.rint(s / cfg.station_spacing).astype(int)     # increasing along s
        agree = ok.copy()
        idx = np.nonzero(ok)[0]
        if self._offsets and len(idx):
            # (earlier frames, stations measured now): each frame's offset at that station
            past = np.full((len(self._offsets), len(idx)), np.nan)
            for row, (stations, offsets) in zip(past, self._offsets):
                if len(stations):
                    at = np.minimum(np.searchsorted(stations, grid[idx]), len(stations) - 1)
                    hit = stations[at] == grid[idx]
                    row[hit] = offsets[at[hit]]
            count = np.count_nonzero(~np.isnan(past), axis=0)
            seen = count > 0
            ordered = np.sort(past[:, seen], axis=0)             # the gaps (nan) sort last
            n, cols = count[seen], np.arange(int(seen.sum()))
            median = 0.5 * (ordered[(n - 1) // 2, cols] + ordered[n // 2, cols])
            agree[idx[seen]] = np.abs(off[idx[seen]] - median) <= cfg.temporal_tolerance
        if cfg.temporal_frames > 1:
            self._offsets.append((grid[ok], off[ok].copy()))
        return agree

    def _hidden_by(self, camera: CameraModel, points: np.ndarray) -> np.ndarray:
        """(K, 2) [m] base_link x, y of the plate points the camera sees behind points (K, 3)."""
        return camera.pixel_to_plate(camera.project(points))[:, :2]

    def _profiles(self, image, camera, pts3, nrm3, centre_off, half_m):
        """Measure across the reference at each station, centred centre_off [m] off it.

        :return: lateral offsets [m] of the gap centre, widths [px], contrasts, validity, the
            pixels per metre across the reference and the plate grey level on both sides
            (K, 2) at each station
        """
        cfg = self.config
        centre = pts3 + nrm3 * centre_off[:, None]
        probe = np.vstack([centre - nrm3 * half_m, centre, centre + nrm3 * half_m])
        px = camera.project(probe).reshape(3, len(pts3), 2)
        a, c, b = px
        span = b - a
        span_len = np.maximum(np.linalg.norm(span, axis=1), 1e-9)
        d = span / span_len[:, None]                               # across, in the image
        px_per_m = span_len / (2.0 * half_m)
        half_px = 0.5 * span_len
        search = float(np.max(half_px))
        half = int(math.ceil(search + 0.75 * cfg.max_gap_px + 8))
        prof = sample_profiles(image, c, d, half)
        if cfg.polarity == 'bright':
            prof = 255.0 - prof
        off_px, width, contrast, valid, sides = measure_profiles(
            prof, half, cfg.min_contrast, search=search, max_width=cfg.max_gap_px)
        h, w = image.shape[:2]
        inside = (a.min(axis=1) >= 1) & (a[:, 0] <= w - 2) & (a[:, 1] <= h - 2) & \
            (b.min(axis=1) >= 1) & (b[:, 0] <= w - 2) & (b[:, 1] <= h - 2)
        valid = valid & inside & (np.abs(off_px) <= half_px)
        seen = camera.pixel_to_plate(c + d * off_px[:, None])
        lateral = np.einsum('ij,ij->i', seen - pts3, nrm3)
        return lateral, width, contrast, valid, px_per_m, sides

    def _joint_like(self, ok, width, sides):
        """ok without stations whose sides or gap do not look like the joint's elsewhere.

        The plates beside the gap are at least 60 % as bright as the median of the measured
        stations (a torch body, its shadow or a hand covers one side), and the gap's width is
        within 40 % (or 2 px) of a straight-line trend of the widths along the seam (the gap
        may open along the seam; a torch edge or a shadow's edge is not the joint's width).
        """
        if ok.sum() < 3:
            return ok
        med = np.median(sides[ok], axis=0)
        sides_ok = np.all(sides >= 0.6 * med[None, :], axis=1)
        ok = ok & sides_ok
        if ok.sum() >= 3:
            k = np.arange(len(ok), dtype=float)
            coef = np.polyfit(k[ok], width[ok], 1) if ok.sum() >= 6 else \
                np.array([0.0, float(np.median(width[ok]))])
            trend = np.polyval(coef, k)
            ok = ok & (np.abs(width - trend) <= np.maximum(2.0, 0.4 * np.abs(trend)))
        return ok

    def _robust_fit(self, s: np.ndarray, off: np.ndarray, ok: np.ndarray,
                    start: np.ndarray | None = None):
        """(inliers, polynomial coefficients) of the offsets along s, or (ok, None).

        Starts from ``start`` (a previous fit) or from the best of seeded random lines through
        two valid stations (most stations within 2 x outlier); then least squares of degree
        fit_degree (lower where the stations span too little) on the stations within
        ``outlier`` of the fit, three rounds.
        """
        cfg = self.config
        idx = np.nonzero(ok)[0]
        if len(idx) < max(2, cfg.min_stations):
            return ok, None
        ss, oo = s[idx], off[idx]
        if start is None:
            rng = np.random.default_rng(cfg.seed)
            i = rng.integers(0, len(idx), _RANSAC_TRIALS)
            j = rng.integers(0, len(idx), _RANSAC_TRIALS)
            good = ss[i] != ss[j]
            i, j = i[good], j[good]
            if len(i) == 0:
                return ok, None
            slope = (oo[j] - oo[i]) / (ss[j] - ss[i])
            icpt = oo[i] - slope * ss[i]
            res = np.abs(oo[None, :] - (slope[:, None] * ss[None, :] + icpt[:, None]))
            count = np.sum(res <= 2.0 * cfg.outlier, axis=1)
            best = int(np.argmax(count))
            coef = np.array([slope[best], icpt[best]])
            tol = 2.0 * cfg.outlier
        else:
            coef = start
            tol = cfg.outlier
        inl = np.abs(oo - np.polyval(coef, ss)) <= tol
        for _ in range(3):
            if inl.sum() < max(2, cfg.min_stations):
                return ok, None
            span = float(np.ptp(ss[inl]))
            degree = min(cfg.fit_degree, int(inl.sum()) - 2,
                         0 if span < 4 * cfg.station_spacing else
                         1 if span < 20 * cfg.station_spacing else 3)
            coef = np.polyfit(ss[inl], oo[inl], max(0, degree))
            new = np.abs(oo - np.polyval(coef, ss)) <= cfg.outlier
            if np.array_equal(new, inl):
                break
            inl = new
        if inl.sum() < max(2, cfg.min_stations):
            return ok, None
        out = np.zeros(len(s), bool)
        out[idx[inl]] = True
        return out, coef


def torch_from_joints(arm: ArmModel, q: np.ndarray,
                      body_points: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Where the torch is: its tip (3,) [m] and points along the forearm from the tip to the
    elbow (body_points, 3) [m], base_link, by forward kinematics of joint angles q (3,) [rad]."""
    q = np.asarray(q, dtype=float).reshape(3)
    tip = forward_position(arm, q)
    elbow = (dh_transform(q[0], arm.d1, 0.0, np.pi / 2) @ dh_transform(q[1], 0.0, arm.a2, 0.0)
             )[:3, 3]
    t = np.linspace(0.0, 1.0, max(2, int(body_points)))[:, None]
    return tip, tip + t * (elbow - tip)


def _distance_to_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (K,) of points (K, 2) from the segment a-b (2,) (a point when a == b)."""
    ab = b - a
    den = float(ab @ ab)
    t = np.zeros(len(points)) if den <= 0 else np.clip((points - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)
