"""The live camera of the simulated cell: a fast per-frame renderer of a scenario (pure).

What the fixed overhead camera sees while the arm welds (weld_sim.cell_scenario): the plates
of the scenario's scene, each moved rigidly by its motion at the frame's heat time; the torch
and the arm drawn where forward kinematics puts them, with their shadow; while the arc is on, a
saturating glare at the arc, spatter streaks, arc flashes in a share of the frames, and the
bead left along where the arc has been; sensor noise. Mono images (the seam detector works on
grey levels; ``bgr8`` is the same grey in three channels).

Speed (real time at 30 fps on one core): everything heavy is drawn once per scenario, in
``LiveCamera()`` (about 2-4 s): the scene's static layers come from scene_renderer (the same
plates, textures and light as the bags), split into a background (table, the dark floor of the
joint) and one premultiplied layer and coverage per plate, 8 bit. Per frame only this runs: an
affine warp of each plate (fitted to the plate-plane motion projected through the camera,
residual ``warp_residual_px``), in 32 px tiles merged along rows, that skip what no plate can
reach and composite only where a plate edge can be, and only when the drawn motion changes
(steps of MOTION_STEP_PX; ``prefetch`` draws the next step between frames); the bead (drawn
incrementally, segment by segment, combined by maximum, so it does not depend on how the frames
were cut); the torch as convex polygons; the glare as a precomputed sprite; flashes at 1/8
resolution, scaled up; noise from a precomputed bank at a random offset per frame. A frame
takes 4-7 ms of CPU on average, a plate redraw 10-15 ms more (README).

Determinism: a frame is a function of the scenario, the frame index, the heat time, the torch
pose, the arc state and the bead's points (not of what was drawn before or cached): every
random choice is drawn from
``numpy.random.default_rng([scene.seed, 14, frame_index])``. Same inputs, same bytes.

Not modelled: the bead and the tack welds do not move with the plates (scenarios whose plates
move have no tack welds); lighting is baked into the plates and moves with them (by at most a
few pixels); the torch is flat-shaded cylinders, its shadow a soft hard-edged one; the noise
is signal-independent; the arc's light on the scene outside a flash is only the glare sprite.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import cv2
import numpy as np

from weld_geometry.forward_kinematics import forward_transform
from weld_sim.cell_scenario import Scenario
from weld_sim.errors import SceneError
from weld_sim.scene_renderer import scene_layers

TILE_PX = 32                    # [px] side of the tiles the plates are warped in
MOTION_STEP_PX = 0.1            # [px] the plates are drawn moved in steps of at most this
TILE_LEVELS = (0.25, 0.5, 0.75, 1.0)    # tile sets for these shares of the largest motion
NOISE_PAD_PX = 128              # [px] the noise bank is this much larger than a frame
FLASH_SCALE = 8                 # flashes are drawn at 1/FLASH_SCALE resolution
SHADOW_SCALE = 4                # the torch shadow mask is drawn at 1/SHADOW_SCALE resolution
FLOOR_SHADE = 0.22              # [1] floor seen through the gap / the table (scene_renderer)
BEAD_STEP_M = 0.0002            # [m] BeadTrack keeps arc points at least this far apart
RIPPLE_PITCH_M = 0.0012         # [m] spacing of the bead's ripples
MIN_DEPTH_M = 0.02              # [m] torch points closer to the camera are not drawn

# mono grey levels [DN] of the torch parts, before flicker
NOZZLE_DN, BODY_DN, LINK_DN, HIGHLIGHT_DN = 165, 52, 118, 48
BEAD_DN, CROWN_DN, RIPPLE_DN = 150, 55, 40


@dataclasses.dataclass(frozen=True)
class TorchPose:
    """Where the torch is: the contact tip and the arm behind it, base_link [m]."""

    tip: np.ndarray                     # (3,) [m] contact tip (tool0)
    axis: np.ndarray                    # (3,) unit, from the tip up the torch to the elbow
    elbow: np.ndarray | None = None     # (3,) [m] elbow axis (the forearm's other end)
    shoulder: np.ndarray | None = None  # (3,) [m] shoulder axis (the upper arm's other end)

    def arc_point(self, plate_z: float) -> np.ndarray:
        """(3,) [m] where the arc meets the plates: the plate point under the tip (the planner
        holds the tip contact_tip_to_work straight above the seam)."""
        return np.array([self.tip[0], self.tip[1], plate_z])


def torch_pose_from_joints(arm, q: Sequence[float]) -> TorchPose:
    """The torch pose of joint angles q [rad] (weld_geometry forward kinematics, arm file).

    tool0 is the contact tip at the end of the forearm, whose x axis points from the elbow to
    the tip; the torch runs up that axis to the elbow, the upper arm on to the shoulder.
    """
    t = forward_transform(arm, np.asarray(q, dtype=float))
    tip = t[:3, 3].copy()
    x3 = t[:3, 0]
    return TorchPose(tip=tip, axis=-x3, elbow=tip - arm.a3 * x3,
                     shoulder=np.array([0.0, 0.0, arm.d1]))


class BeadTrack:
    """Where the arc has been, for the bead: an append-only list of draw items.

    ``add(xy, arc_on)`` once per frame: while the arc is on, the arc point (x, y) [m] is kept
    when it is BEAD_STEP_M or more from the last kept one; an arc that goes out and strikes
    again starts a new run (no bead across the gap).
    """

    def __init__(self, min_step_m: float = BEAD_STEP_M):
        self.min_step_m = float(min_step_m)
        # items: (x0, y0, x1, y1, s0, s1): a segment [m] with the run's arc length [m] at
        # each end; a run's first point is a segment of zero length
        self.items: list[tuple[float, float, float, float, float, float]] = []
        self._open = False

    def add(self, xy: Sequence[float], arc_on: bool) -> None:
        """Record the arc point xy [m] of this frame (ignored while the arc is off)."""
        if not arc_on:
            self._open = False
            return
        x, y = float(xy[0]), float(xy[1])
        if not self._open:
            self.items.append((x, y, x, y, 0.0, 0.0))
            self._open = True
            return
        _, _, lx, ly, _, ls = self.items[-1]
        step = math.hypot(x - lx, y - ly)
        if step >= self.min_step_m:
            self.items.append((lx, ly, x, y, ls, ls + step))

    def __len__(self) -> int:
        return len(self.items)

    def points(self) -> np.ndarray:
        """(K, 2) [m] every kept arc point, runs one after the other."""
        if not self.items:
            return np.zeros((0, 2))
        return np.array([it[2:4] for it in self.items])


@dataclasses.dataclass
class LiveFrame:
    """One rendered frame."""

    image: np.ndarray               # (H, W) uint8 mono
    frame_index: int
    heat_time_s: float              # [s]
    motion_time_s: float            # [s] the heat time whose plate motion is drawn (its
    #                                 ground truth: scenario.seam_at(motion_time_s))
    arc_on: bool
    flash: bool                     # an arc flash in this frame
    tip_px: np.ndarray | None       # (2,) [px] projection of the contact tip (None: no torch)
    arc_px: np.ndarray | None       # (2,) [px] projection of the arc point


@dataclasses.dataclass
class _Tile:
    r0: int
    r1: int
    c0: int
    c1: int
    interior: bool                  # covered by the plate whatever the motion: no blending


@dataclasses.dataclass
class _Layers:
    """The per-scenario static part (8 bit), shared by LiveCamera instances."""

    bg: np.ndarray                  # (H, W) uint8: table and joint floor, plates removed
    premult: list                   # per plate (H, W) uint8: plate grey x coverage
    alpha: list                     # per plate (H, W) uint8: coverage x 255
    tiles: list                     # per plate: [(margin [px], [_Tile, ...]), ...] by margin
    rest: np.ndarray                # (H, W) uint8: the composite at rest
    reach_px: float                 # [px] farthest a plate pixel moves
    bead_texture: np.ndarray        # (H, W) int16 [DN] mottling of the bead


_LAYER_CACHE: dict[tuple, _Layers] = {}


def _camera_key(camera) -> tuple:
    return (camera.width, camera.height, camera.camera_matrix.tobytes(),
            camera.distortion.tobytes(), camera.rotation.tobytes(),
            camera.translation.tobytes(), float(camera.plate_surface_z))


def _composite(out: np.ndarray, premult: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """out over-composited with a premultiplied layer (all uint8, same shape): the result."""
    return cv2.add(cv2.multiply(out, 255 - alpha, scale=1.0 / 255.0), premult)


def _normalized_fill(values: np.ndarray, known: np.ndarray, sigmas: Sequence[float]
                     ) -> np.ndarray:
    """values where known, elsewhere filled from the known pixels around (normalised
    Gaussian convolution at growing sigmas [px]); float32."""
    out = values.astype(np.float32).copy()
    have = known.astype(bool).copy()
    weight = known.astype(np.float32)
    num_src = values.astype(np.float32) * weight
    h, w = values.shape
    for sigma in sigmas:
        if have.all():
            break
        if sigma <= 8.0:
            num = cv2.GaussianBlur(num_src, (0, 0), sigma)
            den = cv2.GaussianBlur(weight, (0, 0), sigma)
        else:                       # wide: blur a reduced copy (a 256 px kernel is slow)
            f = sigma / 4.0
            size = (max(1, int(round(w / f))), max(1, int(round(h / f))))
            num = cv2.resize(cv2.GaussianBlur(cv2.resize(num_src, size,
                                                         interpolation=cv2.INTER_AREA),
                                              (0, 0), 4.0), (w, h),
                             interpolation=cv2.INTER_LINEAR)
            den = cv2.resize(cv2.GaussianBlur(cv2.resize(weight, size,
                                                         interpolation=cv2.INTER_AREA),
                                              (0, 0), 4.0), (w, h),
                             interpolation=cv2.INTER_LINEAR)
        fill = ~have & (den > 1e-3)
        out[fill] = num[fill] / den[fill]
        have |= fill
    if not have.all():
        out[~have] = float(values[known.astype(bool)].mean()) if known.any() else 0.0
    return out


def _build_layers(scenario: Scenario) -> _Layers:
    spec, camera = scenario.scene, scenario.camera
    layers = scene_layers(spec, camera)
    if len(layers.plate_cover) != 2:
        raise SceneError(f'{scenario.name}: the live camera needs two plates, scene layout '
                         f'{spec.layout!r} has {len(layers.plate_cover)}')
    h, w = camera.height, camera.width
    grey = np.clip(cv2.cvtColor(layers.image, cv2.COLOR_BGR2GRAY), 0.0, 255.0)
    covers = [np.clip(c, 0.0, 1.0) for c in layers.plate_cover]
    total = np.clip(covers[0] + covers[1], 0.0, 1.0)
    mpp = camera.metres_per_pixel()

    # how far a plate pixel can move: plate outlines at rest and at the end of the motion
    reach = 0.0
    if not scenario.motion.is_still:
        for i in range(2):
            rest = _plate_samples(scenario, i)
            moved = _apply(scenario.plate_transforms(scenario.motion.ramp_time)[i], rest)
            z = scenario.plate_surface_z
            d = _project_xy(camera, moved, z) - _project_xy(camera, rest, z)
            reach = max(reach, float(np.max(np.hypot(*d.T))))

    # the joint band: where the floor between the plates can come into view
    seam_px = scenario.seam_px_at(0.0, 201)
    band_m = spec.gap_m / 2 + 0.0005 + scenario.motion.gap_opening \
        + max(abs(scenario.motion.start_drift), abs(scenario.motion.end_drift)) + 0.001
    band = np.zeros((h, w), np.uint8)
    cv2.polylines(band, [np.round(seam_px * 16).astype(np.int32).reshape(-1, 1, 2)], False,
                  255, max(3, int(round(2 * band_m / mpp))), cv2.LINE_8, shift=4)
    band = band > 0

    # table under the plates: filled in from the table around; floor: from the gap itself
    table = (total < 0.003) & ~band
    fill = _normalized_fill(grey, table, (4.0, 16.0, 64.0, 256.0))
    gap_seen = (total < 0.1) & band
    floor = _normalized_fill(np.where(gap_seen, grey, FLOOR_SHADE * fill), gap_seen,
                             (4.0, 16.0))
    floor[~gap_seen] = np.minimum(floor[~gap_seen], FLOOR_SHADE * fill[~gap_seen] * 2.0)
    fill[band] = floor[band]

    premult, alpha, tiles = [], [], []
    covered = []
    for cov in covers:
        inside = cov > 0.995
        colour = _normalized_fill(grey, inside, (3.0, 12.0))
        colour[inside] = grey[inside]
        p = colour * cov
        premult.append(p)
        covered.append(cov)
    # background: what is behind the plates where they do not fully cover a pixel (exact
    # where they do not touch it), else the fill; the share of the plate is taken out only
    # where at most half the pixel is plate (further in, the division amplifies errors)
    behind = (grey - premult[0] - premult[1]) / np.maximum(1.0 - total, 0.5)
    weight = np.clip(1.0 - total / 0.5, 0.0, 1.0) ** 2
    bg = fill + (behind - fill) * weight
    bg = np.clip(np.rint(bg), 0, 255).astype(np.uint8)
    for i in range(2):
        alpha.append(np.clip(np.rint(covered[i] * 255.0), 0, 255).astype(np.uint8))
        premult[i] = np.clip(np.rint(premult[i]), 0, 255).astype(np.uint8)
        tiles.append([(int(math.ceil(f * reach)) + 2,
                       _plate_tiles(alpha[i], int(math.ceil(f * reach)) + 2))
                      for f in (TILE_LEVELS if reach > 0 else (1.0,))])
    rest = bg.copy()
    for i in range(2):
        rest = _composite(rest, premult[i], alpha[i])

    rng = np.random.default_rng([spec.seed, 14, 1])
    tex = rng.standard_normal((h // 8 + 2, w // 8 + 2)).astype(np.float32)
    tex = cv2.resize(tex, (w, h), interpolation=cv2.INTER_CUBIC) * 9.0
    tex += rng.standard_normal((h, w)).astype(np.float32) * 4.0
    return _Layers(bg=bg, premult=premult, alpha=alpha, tiles=tiles, rest=rest,
                   reach_px=reach, bead_texture=np.rint(tex).astype(np.int16))


def _plate_tiles(alpha: np.ndarray, margin: int) -> list:
    """Rectangles a plate can reach when it moves up to margin [px], each marked interior
    when the plate covers all of it whatever the motion: TILE_PX squares, merged along each
    row of tiles where neighbours are alike (fewer, larger warps)."""
    h, w = alpha.shape
    size = 2 * margin + 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    reach = cv2.dilate((alpha > 0).astype(np.uint8), kernel)
    core = cv2.erode((alpha == 255).astype(np.uint8), kernel)
    tiles = []
    for r0 in range(0, h, TILE_PX):
        r1 = min(h, r0 + TILE_PX)
        run = None                                  # [c0, c1, interior]
        for c0 in range(0, w + TILE_PX, TILE_PX):
            c1 = min(w, c0 + TILE_PX)
            kind = None
            if c0 < w and reach[r0:r1, c0:c1].any():
                kind = bool(core[r0:r1, c0:c1].all())
            if run is not None and (kind is None or kind != run[2]):
                tiles.append(_Tile(r0, r1, run[0], run[1], run[2]))
                run = None
            if kind is not None:
                run = [c0, c1, kind] if run is None else [run[0], c1, kind]
    return tiles


def _plate_samples(scenario: Scenario, index: int) -> np.ndarray:
    """(K, 2) [m] points spread over plate index (0 = A, 1 = B) at rest, base_link x, y."""
    p0, d, nrm, length = scenario.chord()
    spec = scenario.scene
    half = spec.gap_m / 2
    width = spec.plate_width_m[index]
    bulge = abs(spec.bulge_m)
    vs = np.linspace(half, width + bulge, 4) if index == 0 else \
        np.linspace(-width - bulge, -half, 4)
    us = np.linspace(0.0, length, 6)
    uu, vv = np.meshgrid(us, vs)
    return p0 + uu.reshape(-1, 1) * d + vv.reshape(-1, 1) * nrm


def _apply(transform: np.ndarray, xy: np.ndarray) -> np.ndarray:
    return xy @ transform[:, :2].T + transform[:, 2]


def _project_xy(camera, xy: np.ndarray, z: float) -> np.ndarray:
    return camera.project(np.column_stack([xy, np.full(len(xy), z)]))


def _fit_inverse_affine(moved_px: np.ndarray, rest_px: np.ndarray
                        ) -> tuple[np.ndarray, float]:
    """(2, 3) affine taking moved pixels to rest pixels (least squares) and its largest
    residual [px]."""
    a = np.column_stack([moved_px, np.ones(len(moved_px))])
    sol, *_ = np.linalg.lstsq(a, rest_px, rcond=None)
    resid = float(np.max(np.hypot(*(a @ sol - rest_px).T)))
    return sol.T.copy(), resid


class LiveCamera:
    """Renders the frames of one scenario (module docstring).

    :param scenario: the scenario (weld_sim.cell_scenario.load_scenario)
    """

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.camera = scenario.camera
        self.width, self.height = int(self.camera.width), int(self.camera.height)
        key = (scenario.scene, _camera_key(self.camera), scenario.motion)
        if key not in _LAYER_CACHE:
            if len(_LAYER_CACHE) >= 4:              # ~10 MB each
                _LAYER_CACHE.pop(next(iter(_LAYER_CACHE)))
            _LAYER_CACHE[key] = _build_layers(scenario)
        self._layers = _LAYER_CACHE[key]
        self.mpp = float(self.camera.metres_per_pixel())
        self.seed = int(scenario.scene.seed)
        self.plate_z = scenario.plate_surface_z
        h, w = self.height, self.width
        rng = np.random.default_rng([self.seed, 14, 2])
        sigma = float(scenario.scene.noise_sigma)
        noise = np.rint(rng.standard_normal((h + NOISE_PAD_PX, w + NOISE_PAD_PX),
                                            dtype=np.float32) * sigma)
        self._noise_pos = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_neg = np.clip(-noise, 0, 255).astype(np.uint8)
        self._glare = self._glare_sprite(scenario.arc.glare_radius / self.mpp)
        fh, fw = -(-h // FLASH_SCALE), -(-w // FLASH_SCALE)
        self._flash_grid = np.mgrid[0:fh, 0:fw].astype(np.float32) * FLASH_SCALE \
            + (FLASH_SCALE - 1) / 2.0
        self._plates_cache: dict[float, np.ndarray] = {}    # motion time [s] -> plates
        self._torch_cache: tuple | None = None
        self.warp_residual_px = 0.0
        if not scenario.motion.is_still:
            self.warp_residual_px = max(
                self._plate_warps(scenario.motion.ramp_time)[1],
                self._plate_warps(scenario.motion.ramp_time / 2)[1])
        # the bead drawn so far
        self._bead_track: BeadTrack | None = None
        self._bead_drawn = 0
        self._bead_mask = np.zeros((h, w), np.uint8)
        self._bead_crown = np.zeros((h, w), np.uint8)
        self._bead_ripple = np.zeros((h, w), np.uint8)
        self._bead_alpha = np.zeros((h, w), np.uint8)
        self._bead_premult = np.zeros((h, w), np.uint8)
        self._bead_box: list[int] | None = None          # r0, r1, c0, c1
        self._light = np.asarray(scenario.torch.light_direction, dtype=float)

    # -- randomness ---------------------------------------------------------------------------
    def _rng(self, frame_index: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, 14, 1000 + int(frame_index)])

    def is_flash_frame(self, frame_index: int, arc_on: bool) -> bool:
        """True when frame frame_index has an arc flash (only ever while the arc is on): the
        first draw of the frame's generator below the scenario's flash_fraction."""
        return bool(arc_on) and \
            float(self._rng(frame_index).random()) < self.scenario.arc.flash_fraction

    # -- plates -------------------------------------------------------------------------------
    def _plate_warps(self, heat_time_s: float) -> tuple[list, float]:
        """Per plate the (2, 3) affine taking moved pixels to rest pixels, and the largest
        residual of the fits [px]."""
        transforms = self.scenario.plate_transforms(heat_time_s)
        out, worst = [], 0.0
        for i in range(2):
            rest = _plate_samples(self.scenario, i)
            moved = _apply(transforms[i], rest)
            m, resid = _fit_inverse_affine(_project_xy(self.camera, moved, self.plate_z),
                                           _project_xy(self.camera, rest, self.plate_z))
            out.append(m)
            worst = max(worst, resid)
        return out, worst

    def motion_time(self, heat_time_s: float) -> float:
        """[s] the heat time whose plate motion a frame at heat_time_s shows: the motion is
        drawn in steps of at most MOTION_STEP_PX (the ramp rounded to a step), so that the
        plates are redrawn only every few frames. Its ground truth is
        ``scenario.seam_at(motion_time(t))``; it differs from seam_at(t) by less than the
        step (0.1 px, 20 um with the default camera)."""
        motion = self.scenario.motion
        reach = self._layers.reach_px
        ramp = motion.ramp(heat_time_s)
        if motion.is_still or reach <= 0.0 or ramp <= 0.0:
            return 0.0
        if ramp >= 1.0:
            return motion.ramp_time
        step = MOTION_STEP_PX / reach
        return motion.time_at(min(1.0, round(ramp / step) * step))

    def plates_at(self, heat_time_s: float) -> np.ndarray:
        """(H, W) uint8 the plates and table at heat_time_s [s] (motion_time), before any
        overlay; not to be modified (cached)."""
        lay = self._layers
        t = self.motion_time(heat_time_s)
        ramp = self.scenario.ramp(t)
        if ramp == 0.0:
            return lay.rest
        cached = self._plates_cache.get(t)
        if cached is not None:
            return cached
        warps, _ = self._plate_warps(t)
        out = lay.bg.copy()
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        need = ramp * lay.reach_px + 1.0
        for i in range(2):
            m = warps[i]
            lin = m[:, :2]
            premult, alpha = lay.premult[i], lay.alpha[i]
            tiles = next((tl for margin, tl in lay.tiles[i] if margin >= need),
                         lay.tiles[i][-1][1])
            for tile in tiles:
                mt = m.copy()
                mt[:, 2] += lin @ (tile.c0, tile.r0)
                size = (tile.c1 - tile.c0, tile.r1 - tile.r0)
                box = (slice(tile.r0, tile.r1), slice(tile.c0, tile.c1))
                p = cv2.warpAffine(premult, mt, size, flags=flags,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                if tile.interior:
                    out[box] = p
                else:
                    a = cv2.warpAffine(alpha, mt, size, flags=flags,
                                       borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                    out[box] = _composite(out[box], p, a)
        if len(self._plates_cache) >= 2:                   # the shown state and the next
            self._plates_cache.pop(next(iter(self._plates_cache)))
        self._plates_cache[t] = out
        return out

    def prefetch(self, heat_time_s: float) -> bool:
        """Draw the plates of a coming frame now (in the time between frames), so that the
        frame finds them drawn; True when this drew anything. The frame is the same either
        way."""
        t = self.motion_time(heat_time_s)
        if self.scenario.ramp(t) == 0.0 or t in self._plates_cache:
            return False
        self.plates_at(heat_time_s)
        return True

    # -- projection ---------------------------------------------------------------------------
    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) of base_link points (N, 3) [m] and which are drawable (depth >=
        MIN_DEPTH_M). The camera's plumb_bob model, exactly as CameraModel.project inside the
        image; beyond 1.5 x the image's corner radius the distortion is held at its value
        there, so that far points (an arm reaching out of view) cannot fold back in."""
        cam = (np.asarray(points, float).reshape(-1, 3) - self.camera.translation) \
            @ self.camera.rotation
        z = cam[:, 2]
        ok = z >= MIN_DEPTH_M
        zs = np.where(ok, z, 1.0)
        x, y = cam[:, 0] / zs, cam[:, 1] / zs
        k = self.camera.camera_matrix
        k1, k2, p1, p2, k3 = self.camera.distortion[:5]
        corner = max(math.hypot(k[0, 2], k[1, 2]),
                     math.hypot(self.width - k[0, 2], self.height - k[1, 2])) / k[0, 0]
        r2 = x * x + y * y
        r2c = np.minimum(r2, (1.5 * corner) ** 2)
        scale = np.sqrt(np.where(r2 > 0, r2c / np.where(r2 > 0, r2, 1.0), 1.0))
        xc, yc = x * scale, y * scale
        radial = 1.0 + k1 * r2c + k2 * r2c ** 2 + k3 * r2c ** 3
        xd = xc * radial + 2 * p1 * xc * yc + p2 * (r2c + 2 * xc * xc)
        yd = yc * radial + p1 * (r2c + 2 * yc * yc) + 2 * p2 * xc * yc
        xd, yd = xd / np.where(scale > 0, scale, 1.0), yd / np.where(scale > 0, scale, 1.0)
        u = k[0, 0] * xd + k[0, 1] * yd + k[0, 2]
        v = k[1, 1] * yd + k[1, 2]
        return np.column_stack([u, v]), ok

    # -- torch --------------------------------------------------------------------------------
    def _torch_parts(self, pose: TorchPose) -> list[tuple[np.ndarray, np.ndarray, float, int]]:
        """The torch and arm as cylinders (start, end [m], radius [m], grey [DN]), lowest
        first (the camera looks down: what is higher covers what is lower)."""
        ts = self.scenario.torch
        tip = np.asarray(pose.tip, float)
        axis = np.asarray(pose.axis, float)
        axis = axis / np.linalg.norm(axis)
        parts = [(tip, tip + axis * ts.nozzle_length, ts.nozzle_radius, NOZZLE_DN),
                 (tip + axis * ts.nozzle_length, tip + axis * ts.body_length, ts.body_radius,
                  BODY_DN)]
        top = tip + axis * ts.body_length
        if pose.elbow is not None:
            elbow = np.asarray(pose.elbow, float)
            if np.dot(elbow - top, axis) > 0:
                parts.append((top, elbow, ts.arm_radius, LINK_DN))
            if pose.shoulder is not None:
                parts.append((elbow, np.asarray(pose.shoulder, float), ts.arm_radius,
                              LINK_DN))
        parts.sort(key=lambda p: min(p[0][2], p[1][2]) + max(p[0][2], p[1][2]))
        return parts

    @staticmethod
    def _circle_points(a: np.ndarray, b: np.ndarray, radius: float, n: int = 16) -> np.ndarray:
        """(2n, 3) [m] points on the end circles of the cylinder a -> b of radius [m]."""
        axis = b - a
        axis = axis / max(math.sqrt(float(axis @ axis)), 1e-12)
        ax, ay, az = axis
        # a unit vector across the axis (cross product with x or y, written out: np.cross is
        # slow on single vectors), and a second one across both
        e1 = np.array([0.0, az, -ay]) if abs(ax) < 0.9 else np.array([-az, 0.0, ax])
        e1 /= math.sqrt(float(e1 @ e1))
        e2 = np.array([ay * e1[2] - az * e1[1], az * e1[0] - ax * e1[2],
                       ax * e1[1] - ay * e1[0]])
        ang = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        ring = radius * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
        return np.vstack([a + ring, b + ring])

    def _torch_geometry(self, pose: TorchPose) -> list[tuple[np.ndarray | None, np.ndarray |
                                                             None, np.ndarray | None, int]]:
        """Per part (lowest first): its outline, its highlight and its shadow in the image
        (convex polygons (K, 2) [px], None where not drawable) and its grey [DN]; the last
        pose's is kept (the outline, the shadow and the tests all ask for it)."""
        key = tuple(np.concatenate([np.ravel(v) for v in (pose.tip, pose.axis, pose.elbow,
                                                          pose.shoulder) if v is not None]))
        if self._torch_cache is not None and self._torch_cache[0] == key:
            return self._torch_cache[1]
        light = self._light
        parts = self._torch_parts(pose)
        body, glint, shade = [], [], []
        for a, b, radius, _grey in parts:
            pts = self._circle_points(a, b, radius)
            body.append(pts)
            axis = (b - a) / max(np.linalg.norm(b - a), 1e-12)
            side = light - axis * float(light @ axis)
            norm = float(np.linalg.norm(side))
            off = side / norm * radius * 0.45 if norm > 1e-6 else np.zeros(3)
            glint.append(self._circle_points(a + off, b + off, radius * 0.3, 8))
            height = pts[:, 2] - self.plate_z
            shade.append(pts - light[None, :] * (height / light[2])[:, None]
                         if np.all(height >= -1e-3) else None)
        sizes = [len(x) for x in body] + [len(x) for x in glint] + \
            [len(x) for x in shade if x is not None]
        px, ok = self.project(np.vstack(body + glint + [x for x in shade if x is not None]))
        cuts = np.cumsum([0] + sizes)
        chunks = [(px[i:j], ok[i:j]) for i, j in zip(cuts[:-1], cuts[1:])]

        def hull(chunk):
            pts, good = chunk
            return cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2) if good.all() \
                else None
        n = len(parts)
        shade_chunks = iter(chunks[2 * n:])
        out = [(hull(chunks[i]), hull(chunks[n + i]),
                hull(next(shade_chunks)) if shade[i] is not None else None, parts[i][3])
               for i in range(n)]
        self._torch_cache = (key, out)
        return out

    def torch_polygons(self, pose: TorchPose) -> list[tuple[np.ndarray, int]]:
        """The torch's outline in the image: convex polygons (K, 2) [px] with their grey
        [DN], in drawing order (a part too near the camera is left out)."""
        return [(outline, grey) for outline, _g, _s, grey in self._torch_geometry(pose)
                if outline is not None]

    def shadow_polygons(self, pose: TorchPose) -> list[np.ndarray]:
        """The torch's shadow on the plate plane in the image: convex polygons (K, 2) [px]."""
        return [shadow for _o, _g, shadow, _grey in self._torch_geometry(pose)
                if shadow is not None]

    def _draw_shadow(self, img: np.ndarray, pose: TorchPose) -> None:
        strength = self.scenario.torch.shadow_strength
        polys = self.shadow_polygons(pose)
        if strength <= 0 or not polys:
            return
        s = SHADOW_SCALE
        allpts = np.vstack(polys)
        h, w = img.shape
        pad = 4 * s
        c0 = int(max(0, math.floor(allpts[:, 0].min()) - pad)) // s * s
        r0 = int(max(0, math.floor(allpts[:, 1].min()) - pad)) // s * s
        c1 = int(min(w, math.ceil(allpts[:, 0].max()) + pad))
        r1 = int(min(h, math.ceil(allpts[:, 1].max()) + pad))
        if c0 >= c1 or r0 >= r1:
            return
        sh, sw = -(-(r1 - r0) // s), -(-(c1 - c0) // s)
        mask = np.zeros((sh, sw), np.uint8)
        for poly in polys:
            q = np.round((poly - (c0, r0)) / s * 16 - 8 + 8 / s).astype(np.int32)
            cv2.fillConvexPoly(mask, q, int(round(255 * strength)), cv2.LINE_AA, shift=4)
        mask = cv2.GaussianBlur(mask, (0, 0), 1.2)
        full = cv2.resize(mask, (sw * s, sh * s), interpolation=cv2.INTER_LINEAR)
        full = full[:r1 - r0, :c1 - c0]
        roi = img[r0:r1, c0:c1]
        img[r0:r1, c0:c1] = cv2.multiply(roi, 255 - full, scale=1.0 / 255.0)

    def _draw_torch(self, img: np.ndarray, pose: TorchPose) -> None:
        for outline, glint, _shadow, grey in self._torch_geometry(pose):
            if outline is None:
                continue
            cv2.fillConvexPoly(img, np.round(outline * 16).astype(np.int32), int(grey),
                               cv2.LINE_AA, shift=4)
            if glint is not None:       # a highlight along the side that faces the lamp
                cv2.fillConvexPoly(img, np.round(glint * 16).astype(np.int32),
                                   int(min(255, grey + HIGHLIGHT_DN)), cv2.LINE_AA, shift=4)

    # -- bead ---------------------------------------------------------------------------------
    def _bead_reset(self) -> None:
        for layer in (self._bead_mask, self._bead_crown, self._bead_ripple, self._bead_alpha,
                      self._bead_premult):
            layer[:] = 0
        self._bead_drawn = 0
        self._bead_box = None

    def _bead_extend(self, track: BeadTrack) -> None:
        if track is not self._bead_track or len(track) < self._bead_drawn:
            self._bead_reset()
            self._bead_track = track
        items = track.items[self._bead_drawn:]
        if not items:
            return
        width_px = self.scenario.arc.bead_width / self.mpp
        thick = max(1, int(round(width_px)))
        crown = max(1, int(round(width_px * 0.35)))
        pad = thick + 4
        h, w = self.height, self.width
        arr = np.array(items, dtype=float)
        z = np.full((len(arr), 1), self.plate_z)
        pa = self.camera.project(np.hstack([arr[:, 0:2], z]))
        pb = self.camera.project(np.hstack([arr[:, 2:4], z]))
        box = None
        for (x0, y0, x1, y1, s0, s1), a, b in zip(items, pa, pb):
            c0 = max(0, int(math.floor(min(a[0], b[0]))) - pad)
            c1 = min(w, int(math.ceil(max(a[0], b[0]))) + pad + 1)
            r0 = max(0, int(math.floor(min(a[1], b[1]))) - pad)
            r1 = min(h, int(math.ceil(max(a[1], b[1]))) + pad + 1)
            if c0 >= c1 or r0 >= r1:
                continue
            qa = tuple(int(v) for v in np.round((a - (c0, r0)) * 16))
            qb = tuple(int(v) for v in np.round((b - (c0, r0)) * 16))
            scratch = np.zeros((r1 - r0, c1 - c0), np.uint8)
            cv2.line(scratch, qa, qb, 255, thick, cv2.LINE_AA, shift=4)
            np.maximum(self._bead_mask[r0:r1, c0:c1], scratch,
                       out=self._bead_mask[r0:r1, c0:c1])
            scratch[:] = 0
            cv2.line(scratch, qa, qb, 255, crown, cv2.LINE_AA, shift=4)
            np.maximum(self._bead_crown[r0:r1, c0:c1], scratch,
                       out=self._bead_crown[r0:r1, c0:c1])
            if math.floor(s1 / RIPPLE_PITCH_M) > math.floor(s0 / RIPPLE_PITCH_M) or s1 == 0:
                # a ripple: half an ellipse across the bead, bulging in the travel direction
                scratch[:] = 0
                ang = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])) if s1 > s0 else 0.0
                axes = (max(1, int(round(width_px * 0.25 * 16))),
                        max(1, int(round(width_px * 0.5 * 16))))
                cv2.ellipse(scratch, qb, axes, ang, -90, 90, 255, 1, cv2.LINE_AA, shift=4)
                np.maximum(self._bead_ripple[r0:r1, c0:c1], scratch,
                           out=self._bead_ripple[r0:r1, c0:c1])
            box = [r0, r1, c0, c1] if box is None else [min(box[0], r0), max(box[1], r1),
                                                        min(box[2], c0), max(box[3], c1)]
        self._bead_drawn = len(track)
        if box is None:
            return
        r0, r1, c0, c1 = box
        sl = (slice(r0, r1), slice(c0, c1))
        value = (BEAD_DN + self._layers.bead_texture[sl]
                 + (self._bead_crown[sl].astype(np.int16) * CROWN_DN) // 255
                 - (self._bead_ripple[sl].astype(np.int16) * RIPPLE_DN) // 255)
        value = np.clip(value, 0, 255).astype(np.uint8)
        self._bead_alpha[sl] = self._bead_mask[sl]
        self._bead_premult[sl] = cv2.multiply(value, self._bead_mask[sl], scale=1.0 / 255.0)
        self._bead_box = box if self._bead_box is None else [
            min(self._bead_box[0], r0), max(self._bead_box[1], r1),
            min(self._bead_box[2], c0), max(self._bead_box[3], c1)]

    def _draw_bead(self, img: np.ndarray, track: BeadTrack) -> None:
        self._bead_extend(track)
        if self._bead_box is None:
            return
        r0, r1, c0, c1 = self._bead_box
        sl = (slice(r0, r1), slice(c0, c1))
        img[sl] = _composite(img[sl], self._bead_premult[sl], self._bead_alpha[sl])

    # -- arc ----------------------------------------------------------------------------------
    @staticmethod
    def _glare_sprite(radius_px: float) -> np.ndarray:
        """float32 glare: 255 at radius_px from the centre, brighter inside, and a halo."""
        sigma_core = radius_px / math.sqrt(2 * math.log(2))
        sigma_halo = 2.0 * radius_px
        half = int(math.ceil(3.0 * sigma_halo))
        yy, xx = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float32)
        r2 = xx * xx + yy * yy
        return (510.0 * np.exp(-r2 / (2 * sigma_core ** 2))
                + 90.0 * np.exp(-r2 / (2 * sigma_halo ** 2))).astype(np.float32)

    def _add_sprite(self, img: np.ndarray, sprite: np.ndarray, centre: np.ndarray,
                    gain: float) -> None:
        h, w = img.shape
        half = sprite.shape[0] // 2
        cu, cv_ = int(round(centre[0])), int(round(centre[1]))
        r0, r1 = max(0, cv_ - half), min(h, cv_ + half + 1)
        c0, c1 = max(0, cu - half), min(w, cu + half + 1)
        if r0 >= r1 or c0 >= c1:
            return
        spr = sprite[r0 - (cv_ - half):r1 - (cv_ - half), c0 - (cu - half):c1 - (cu - half)]
        img[r0:r1, c0:c1] = cv2.add(img[r0:r1, c0:c1], cv2.convertScaleAbs(spr, alpha=gain))

    def _flash_layer(self, centre: np.ndarray, power: float) -> np.ndarray:
        """(H, W) uint8 the flash's broad light (scene_renderer's two wide blobs)."""
        gy, gx = self._flash_grid
        du, dv = gx - np.float32(centre[0]), gy - np.float32(centre[1])
        r2a = du * du / np.float32((160 * power) ** 2) + dv * dv / np.float32((140 * power) ** 2)
        r2b = du * du / np.float32((45 * power) ** 2) + dv * dv / np.float32((40 * power) ** 2)
        low = 120 * power * np.exp(-0.5 * r2a) + 400 * power * np.exp(-0.5 * r2b)
        low = np.clip(low, 0, 255).astype(np.uint8)
        full = cv2.resize(low, (low.shape[1] * FLASH_SCALE, low.shape[0] * FLASH_SCALE),
                          interpolation=cv2.INTER_LINEAR)
        return full[:self.height, :self.width]

    def _spatter(self, img: np.ndarray, rng: np.random.Generator, centre: np.ndarray,
                 count: int) -> None:
        nozzle_px = self.scenario.torch.nozzle_radius / self.mpp
        for _ in range(count):
            ang = rng.uniform(0, 2 * math.pi)
            r_start = rng.uniform(0.6, 1.6) * nozzle_px
            length = rng.uniform(15, 180)
            bend = rng.uniform(-0.03, 0.03)
            value = rng.uniform(0.75, 1.0)
            thick = int(rng.integers(1, 3))
            k = 4
            for j in range(k):
                ra, rb = r_start + length * j / k, r_start + length * (j + 1) / k
                pa = (centre[0] + ra * math.cos(ang + bend * j),
                      centre[1] + ra * math.sin(ang + bend * j))
                pb = (centre[0] + rb * math.cos(ang + bend * (j + 1)),
                      centre[1] + rb * math.sin(ang + bend * (j + 1)))
                cv2.line(img, (int(pa[0] * 16), int(pa[1] * 16)),
                         (int(pb[0] * 16), int(pb[1] * 16)),
                         int(255 * value * (1 - 0.6 * j / k)), thick, cv2.LINE_AA, shift=4)

    # -- the frame ----------------------------------------------------------------------------
    def render(self, frame_index: int, heat_time_s: float = 0.0,
               torch: TorchPose | None = None, arc_on: bool = False,
               bead: BeadTrack | None = None) -> LiveFrame:
        """Render one frame.

        :param frame_index: the frame's number (seeds its noise, flicker, flash, spatter)
        :param heat_time_s: [s] seconds since the torch first reported arc_on (0 before)
        :param torch: where the torch is (None: not drawn, no joint states yet)
        :param arc_on: the arc is lit (glare, spatter, flashes)
        :param bead: where the arc has been (BeadTrack; None: no bead)
        :return: the mono image and what was drawn
        """
        if int(frame_index) != frame_index or frame_index < 0:
            raise SceneError(f'{self.scenario.name}: frame_index {frame_index!r} must be an '
                             'integer >= 0')
        frame_index = int(frame_index)
        rng = self._rng(frame_index)
        flash = bool(arc_on) and float(rng.random()) < self.scenario.arc.flash_fraction
        gain = 1.0 + 0.008 * float(rng.standard_normal())
        oy, ox = (int(v) for v in rng.integers(0, NOISE_PAD_PX, 2))
        img = self.plates_at(heat_time_s).copy()
        if bead is not None:
            self._draw_bead(img, bead)
        tip_px = arc_px = None
        if torch is not None:
            self._draw_shadow(img, torch)
            self._draw_torch(img, torch)
            tip_px = self.project(np.asarray(torch.tip, float)[None, :])[0][0]
            arc_px = self.project(torch.arc_point(self.plate_z)[None, :])[0][0]
        if flash:
            power = float(rng.uniform(0.6, 1.0))
            gain *= 1.0 + 0.35 * power
        img = cv2.convertScaleAbs(img, alpha=gain)
        # sensor noise, then the arc's light on top: what the arc saturates stays saturated
        h, w = self.height, self.width
        img = cv2.add(img, self._noise_pos[oy:oy + h, ox:ox + w])
        img = cv2.subtract(img, self._noise_neg[oy:oy + h, ox:ox + w])
        if arc_on and arc_px is not None:
            glare_gain = float(rng.uniform(0.85, 1.15))
            if flash:
                centre = arc_px + rng.normal(0, 6, 2)
                img = cv2.add(img, self._flash_layer(centre, power))
                glare_gain *= 1.6
            self._add_sprite(img, self._glare, arc_px, glare_gain)
            count = int(round(self.scenario.arc.spatter * int(rng.integers(4, 12))
                              * (3 if flash else 1)))
            self._spatter(img, rng, arc_px, count)
        return LiveFrame(image=img, frame_index=frame_index, heat_time_s=float(heat_time_s),
                         motion_time_s=self.motion_time(heat_time_s), arc_on=bool(arc_on),
                         flash=flash, tip_px=tip_px, arc_px=arc_px)
