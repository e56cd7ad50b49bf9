"""Synthetic overhead-camera scenes of steel plates on a welding table, with exact ground truth.

Pure numpy/OpenCV (no rclpy). What the paper's fixed 1.3 MP camera (AL-Karkhi et al. 2022)
would see: two steel plates on a table meeting at a butt (or T) gap of 0.3-3 mm, textured with
mill scale, brushing, rust, scratches, chalk and marker lines that are not the seam, tack welds
bridging the gap, uneven lighting, vignetting, lens blur and sensor noise; noisy scenes add arc
flash, glare blobs and spatter streaks (the paper's Figure 12).

How the ground truth stays exact: the scene is defined on the plate plane in base_link metres.
Every pixel is mapped through the calibrated camera (``CameraModel.pixel_to_plate``, lens
distortion included) to the plate point it sees, and the plates, the gap and the textures are
shaded as functions of that point. The gap is where the signed distance to the seam centreline is
below ``gap_m / 2``, antialiased over the pixel's footprint. The ground-truth centreline in
pixels is ``CameraModel.project`` of the same base_link polyline, so both agree to the camera
model's precision.

Speed: the first frame of a scene draws its static layers (plates, textures, light; about
1.5 s on one core, cached for up to 6 scenes), every frame after that takes about 0.1 s (noise,
flicker, flash). ``scene_ground_truth`` gives the ground truth without drawing anything.

Determinism: a scene's static part is drawn from ``numpy.random.default_rng(seed)`` and each
frame's noise, flicker and flash from ``default_rng([seed, frame_index])``; the same spec and
camera give the same bytes. Camera and plates are still; only noise, flicker, glare intensity
and (in noisy scenes) arc flash and spatter change from frame to frame.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import cv2
import numpy as np

from weld_perception.camera_model import CameraModel, load_camera_model
# The SeamPath codes (weld_msgs/msg/SeamPath.msg, generated), named once in seam_result.
from weld_perception.seam_result import (JOINT_BUTT, JOINT_T, JOINT_UNKNOWN,  # noqa: F401
                                         ORIENTATION_CURVED, ORIENTATION_HORIZONTAL,
                                         ORIENTATION_OBLIQUE, ORIENTATION_UNKNOWN,
                                         ORIENTATION_VERTICAL, classify_orientation)
from weld_sim.errors import SceneError
# What a scene is and the standard scenes (scene_spec), used here and through this module.
from weld_sim.scene_spec import (GAP_RANGE_M, IMAGE_MARGIN_PX, LAYOUTS,  # noqa: F401
                                 N_SEAM_POINTS, SEAM_LENGTH_RANGE_M, SceneSpec, scene_by_name,
                                 standard_scenes, workspace)

@dataclasses.dataclass
class RenderedFrame:
    """One rendered image and its ground truth."""

    image: np.ndarray          # (H, W, 3) uint8 BGR
    seam_px: np.ndarray        # (N, 2) [px] centreline u, v in the distorted image; (0, 2) if none
    seam_base: np.ndarray      # (N, 3) [m] centreline in base_link on the plate surface
    gap_m: float               # [m] gap width (0 without a seam)
    gap_px: float              # [px] mean gap width in the image (0 without a seam)
    has_seam: bool
    joint_type: int            # SeamPath.JOINT_*
    orientation: int           # SeamPath.ORIENTATION_*
    frame_index: int
    time_s: float              # [s] frame_index / fps
    flash: bool                # this frame has an arc flash
    scene: str                 # SceneSpec.name


# --------------------------------------------------------------------------------------------
# caches: pixel -> plate maps per camera, static scene layers per (spec, camera)

def _camera_key(camera: CameraModel) -> tuple:
    return (camera.width, camera.height, camera.camera_matrix.tobytes(),
            camera.distortion.tobytes(), camera.rotation.tobytes(),
            camera.translation.tobytes(), camera.plate_surface_z)


@dataclasses.dataclass
class _PlateMap:
    x: np.ndarray              # (H, W) float64 [m] base_link x seen by each pixel
    y: np.ndarray              # (H, W) float64 [m]
    pixel_m: np.ndarray        # (H, W) float32 [m] side of a pixel's footprint on the plate
    xr: np.ndarray             # (H, W) float32 [m] x - X_REF, for texture coordinates
    yr: np.ndarray             # (H, W) float32 [m] y - Y_REF
    origin: tuple[int, int] = (0, 0)   # (row, col) of this window in the image [px]

    def window(self, r0: int, r1: int, c0: int, c1: int) -> '_PlateMap':
        """The map of the image window rows r0:r1, cols c0:c1 (views, no copies)."""
        sl = (slice(r0, r1), slice(c0, c1))
        return _PlateMap(self.x[sl], self.y[sl], self.pixel_m[sl], self.xr[sl], self.yr[sl],
                         (self.origin[0] + r0, self.origin[1] + c0))


# Texture coordinates are float32 offsets from here (fast; 1e-8 m resolution is plenty).
X_REF, Y_REF = 0.25, 0.0


_MAP_CACHE: dict[tuple, _PlateMap] = {}
_BASE_CACHE: dict[tuple, '_SceneBase'] = {}
_DEFAULT_CAMERA: list[CameraModel] = []


def _plate_map(camera: CameraModel) -> _PlateMap:
    key = _camera_key(camera)
    if key not in _MAP_CACHE:
        h, w = camera.height, camera.width
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
        pts = camera.pixel_to_plate(np.column_stack([uu.ravel(), vv.ravel()]))
        x = pts[:, 0].reshape(h, w)
        y = pts[:, 1].reshape(h, w)
        # footprint: sqrt of the area spanned by the map's derivatives along u and v
        xu, xv = np.gradient(x, axis=1), np.gradient(x, axis=0)
        yu, yv = np.gradient(y, axis=1), np.gradient(y, axis=0)
        pixel_m = np.sqrt(np.abs(xu * yv - xv * yu)).astype(np.float32)
        if len(_MAP_CACHE) >= 2:
            _MAP_CACHE.pop(next(iter(_MAP_CACHE)))
        _MAP_CACHE[key] = _PlateMap(x, y, pixel_m, (x - X_REF).astype(np.float32),
                                    (y - Y_REF).astype(np.float32))
    return _MAP_CACHE[key]


def _coverage(sd: np.ndarray, pixel_m: np.ndarray) -> np.ndarray:
    """Area coverage [0..1] of a region from its signed distance (outside positive) [m]."""
    return np.clip(0.5 - sd / pixel_m, 0.0, 1.0).astype(np.float32)


def _smooth(sd: np.ndarray, softness_m: float) -> np.ndarray:
    return np.clip(0.5 - sd / softness_m, 0.0, 1.0).astype(np.float32)


class _Geometry:
    """The scene's regions as signed distance functions on the plate plane (outside > 0) [m]."""

    def __init__(self, spec: SceneSpec):
        self.spec = spec
        if spec.layout == 'empty_table':
            return
        self.p0, self.d, self.n, self.length = spec._frame()
        h = spec.bulge_m
        if h != 0.0:
            self.radius = (self.length ** 2 / 4 + h ** 2) / (2 * h)
            self.centre = (self.length / 2, h - self.radius)
        wa, wb = spec.plate_width_m
        margin = abs(h) + 0.005
        lo, hi = 0.0, self.length
        if spec.layout == 't_joint':
            lo, hi = -spec.t_overhang_m[0], self.length + spec.t_overhang_m[1]
        # rectangles in chord coordinates: (u0, u1, v0, v1)
        if spec.layout == 'no_joint':
            self.plates = [((0.0, self.length, -wb, wa), 0)]
        else:
            self.plates = [((lo, hi, min(0.0, h) - margin, wa + max(0.0, h)), +1),
                           ((0.0, self.length, -wb + min(0.0, h), max(0.0, h) + margin), -1)]

    def local(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Chord coordinates (u along, v left) [m] of base_link points."""
        dx, dy = x - self.p0[0], y - self.p0[1]
        return dx * self.d[0] + dy * self.d[1], dx * self.n[0] + dy * self.n[1]

    def to_base(self, u, v) -> tuple[Any, Any]:
        return (self.p0[0] + u * self.d[0] + v * self.n[0],
                self.p0[1] + u * self.d[1] + v * self.n[1])

    def seam_distance(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Signed distance to the seam centreline, positive on plate A's side [m]."""
        if self.spec.bulge_m == 0.0:
            return v
        h = self.spec.bulge_m
        return math.copysign(1.0, h) * (np.hypot(u - self.centre[0], v - self.centre[1])
                                        - abs(self.radius))

    @staticmethod
    def rect_sd(u, v, rect) -> np.ndarray:
        u0, u1, v0, v1 = rect
        return np.maximum(np.maximum(u0 - u, u - u1), np.maximum(v0 - v, v - v1))

    def plate_sd(self, u, v, index: int) -> np.ndarray:
        rect, side = self.plates[index]
        sd = self.rect_sd(u, v, rect)
        if side:
            s = self.seam_distance(u, v)
            sd = np.maximum(sd, self.spec.gap_m / 2 - side * s)
        return sd

    def gap_band_sd(self, u, v) -> np.ndarray:
        """The floor seen through the gap: the band around the seam between the plates."""
        s = self.seam_distance(u, v)
        return np.maximum(np.abs(s) - (self.spec.gap_m / 2 + 0.5e-3),
                          np.maximum(-u, u - self.length))


@dataclasses.dataclass(frozen=True)
class SceneTruth:
    """A scene's ground truth, the same for every frame (camera and plates are still)."""

    seam_px: np.ndarray        # (N, 2) [px] centreline in the distorted image; (0, 2) if none
    seam_base: np.ndarray      # (N, 3) [m] centreline in base_link on the plate surface
    gap_m: float               # [m] (0 without a seam)
    gap_px: float              # [px] mean gap width in the image (0 without a seam)
    has_seam: bool
    joint_type: int            # SeamPath.JOINT_*
    orientation: int           # SeamPath.ORIENTATION_*


def scene_ground_truth(spec: SceneSpec, camera: CameraModel | None = None) -> SceneTruth:
    """The ground truth of a scene without rendering it (geometry only, milliseconds).

    :raises SceneError: when the seam does not lie inside the image
    """
    camera = camera or _default_camera()
    if not spec.has_seam:
        return SceneTruth(np.zeros((0, 2)), np.zeros((0, 3)), 0.0, 0.0, False,
                          spec.joint_type, ORIENTATION_UNKNOWN)
    seam_xy = spec.seam_polyline()
    seam_base = np.column_stack([seam_xy, np.full(len(seam_xy), camera.plate_surface_z)])
    seam_px = camera.project(seam_base)
    _check_in_image(spec, camera, seam_px)
    return SceneTruth(seam_px, seam_base, spec.gap_m, _gap_px(spec, camera, seam_xy), True,
                      spec.joint_type, _orientation(spec, seam_px))


@dataclasses.dataclass
class _SceneBase:
    image: np.ndarray          # (H, W, 3) float32 BGR, lit and blurred, before flicker/noise
    truth: SceneTruth
    flash_px: np.ndarray       # (2,) [px] where the arc flash (if any) appears
    glare: list                # (u, v, sx, sy, angle_deg, amplitude)


def _noise_layer(rng: np.random.Generator, pm: _PlateMap, cell_m: float,
                 bounds: tuple[float, float, float, float],
                 along: tuple[float, float] | None = None, stretch: float = 1.0) -> np.ndarray:
    """Smooth value noise (mean 0, ~unit sd) defined on the plate plane, sampled per pixel.

    :param cell_m: noise cell size [m] (across the grain for anisotropic noise)
    :param bounds: x0, x1, y0, y1 [m] of the area it must cover
    :param along: unit grain direction (x, y) for brushed, anisotropic noise; None = isotropic
    :param stretch: cell length along the grain / across it
    """
    x0, x1, y0, y1 = bounds
    if along is None:
        a = pm.xr - np.float32(x0 - X_REF)
        b = pm.yr - np.float32(y0 - Y_REF)
        na, nb = (x1 - x0) / cell_m, (y1 - y0) / cell_m
        ca, cb = cell_m, cell_m
    else:
        # rotated frame; extents cover the bounding box diagonal
        half = math.hypot(x1 - x0, y1 - y0) / 2
        dx = pm.xr - np.float32((x0 + x1) / 2 - X_REF)
        dy = pm.yr - np.float32((y0 + y1) / 2 - Y_REF)
        ux, uy = np.float32(along[0]), np.float32(along[1])
        a = dx * ux + dy * uy + np.float32(half)
        b = dy * ux - dx * uy + np.float32(half)
        na, nb = 2 * half / (cell_m * stretch), 2 * half / cell_m
        ca, cb = cell_m * stretch, cell_m
    grid = rng.standard_normal((int(na) + 4, int(nb) + 4)).astype(np.float32)
    map_b = b * np.float32(1.0 / cb) + np.float32(1.0)     # remap: map1 = column, map2 = row
    map_a = a * np.float32(1.0 / ca) + np.float32(1.0)
    out = cv2.remap(grid, map_b, map_a, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    return out * 1.6            # cubic interpolation of unit noise has sd ~0.6


def _fbm(rng, pm, bounds, cells_m, weights) -> np.ndarray:
    out = np.zeros(pm.x.shape, np.float32)
    for cell, weight in zip(cells_m, weights):
        out += weight * _noise_layer(rng, pm, cell, bounds)
    return out / math.sqrt(sum(w * w for w in weights))


def _project_polyline(camera: CameraModel, xy: np.ndarray) -> np.ndarray:
    pts = np.column_stack([xy, np.full(len(xy), camera.plate_surface_z)])
    return camera.project(pts)


def _draw_lines(layer: np.ndarray, camera: CameraModel, segments: list, width_m: float,
                pixel_m: float, value: float = 1.0, origin: tuple[int, int] = (0, 0)) -> None:
    """Draw base_link polylines (each (k, 2) [m]) antialiased into a float32 layer whose
    pixel (0, 0) is image pixel origin (row, col). Only the parts the lens model images
    (_imaged_runs): past that, the distortion polynomial folds points back into the view."""
    thick = max(1, int(round(width_m / pixel_m)))
    for xy in (run for line in segments for run in _imaged_runs(camera, np.asarray(line))):
        px = _project_polyline(camera, xy) - np.array([origin[1], origin[0]])
        pts = np.round(px * 16).astype(np.int32).reshape(-1, 1, 2)      # shift=4: 1/16 px
        cv2.polylines(layer, [pts], False, float(value), thick, cv2.LINE_AA, shift=4)


IMAGED_MIN_SLOPE = 0.2     # d(distorted radius)/d(radius) below which a point is not imaged
RUN_STEP_M = 0.001         # [m] a polyline reaching past the imaged field is cut at this step


def _imaged(camera: CameraModel, xy: np.ndarray) -> np.ndarray:
    """Which base_link points (k, 2) [m] at the plate surface the lens model images: in front
    of the camera, and where its radial distortion still grows outwards (slope at least
    IMAGED_MIN_SLOPE); farther out cv2.projectPoints maps them back inwards."""
    pts = np.column_stack([xy, np.full(len(xy), camera.plate_surface_z)])
    cam = (pts - camera.translation) @ camera.rotation
    z = cam[:, 2]
    ok = z > 1e-3
    r2 = np.where(ok, (cam[:, 0] ** 2 + cam[:, 1] ** 2) / np.where(ok, z, 1.0) ** 2, 0.0)
    d = np.zeros(5)
    d[:min(5, camera.distortion.size)] = np.ravel(camera.distortion)[:5]
    k1, k2, k3 = d[0], d[1], d[4]
    slope = 1 + 3 * k1 * r2 + 5 * k2 * r2 ** 2 + 7 * k3 * r2 ** 3
    return ok & (slope >= IMAGED_MIN_SLOPE)


def _imaged_runs(camera: CameraModel, xy: np.ndarray) -> list[np.ndarray]:
    """The polyline xy (k, 2) [m] as the runs of it the camera images: the whole polyline,
    unchanged, when all of it is; else split where it leaves the field (found to RUN_STEP_M),
    each run its own vertices plus the points where it enters and leaves."""
    if len(xy) == 0:
        return []
    if np.all(_imaged(camera, xy)):
        return [xy]
    points, vertex = [], []
    for a, b in zip(xy[:-1], xy[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / RUN_STEP_M)))
        points.append(a + np.arange(n)[:, None] / n * (b - a))
        vertex.append(np.arange(n) == 0)
    dense = np.vstack(points + [xy[-1:]])
    vertex = np.concatenate(vertex + [[True]])
    keep = _imaged(camera, dense)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(np.int8), [0]])))
    runs = []
    for i, j in zip(edges[::2], edges[1::2]):          # keep[i:j] all True
        chosen = vertex[i:j].copy()
        chosen[0] = chosen[-1] = True
        if j - i >= 2:
            runs.append(dense[i:j][chosen])
    return runs


def _segment(p, angle, length, k=8) -> np.ndarray:
    t = np.linspace(0, length, k)[:, None]
    return np.asarray(p) + t * np.array([math.cos(angle), math.sin(angle)])


def _orientation(spec: SceneSpec, seam_px: np.ndarray) -> int:
    if not spec.has_seam:
        return ORIENTATION_UNKNOWN
    if spec.bulge_m != 0.0:
        return ORIENTATION_CURVED
    # by the chord: lens distortion bends a straight seam's image, it stays a straight seam
    return classify_orientation(seam_px[[0, -1]])


def _check_in_image(spec: SceneSpec, camera: CameraModel, seam_px: np.ndarray) -> None:
    m = IMAGE_MARGIN_PX
    inside = ((seam_px[:, 0] >= m) & (seam_px[:, 0] <= camera.width - 1 - m)
              & (seam_px[:, 1] >= m) & (seam_px[:, 1] <= camera.height - 1 - m))
    if not np.all(inside):
        p = seam_px[np.argmin(inside)]
        raise SceneError(f'{spec.name}: seam pixel ({p[0]:.1f}, {p[1]:.1f}) lies outside the '
                         f'{camera.width}x{camera.height} image (margin {m} px)')


def _build_base(spec: SceneSpec, camera: CameraModel) -> _SceneBase:
    rng = np.random.default_rng(spec.seed)
    pm = _plate_map(camera)
    h, w = pm.x.shape
    bounds = (float(pm.x.min()) - 0.01, float(pm.x.max()) + 0.01,
              float(pm.y.min()) - 0.01, float(pm.y.max()) + 0.01)
    mpp = float(np.median(pm.pixel_m))
    geo = _Geometry(spec)

    # --- table: painted, worn steel with a 50 mm grid of 16 mm holes and old spatter
    tone = _fbm(rng, pm, bounds, (0.06, 0.015, 0.004, 0.0008), (1.0, 0.6, 0.35, 0.25))
    table_bgr = np.array([72.0, 76.0, 74.0]) * rng.uniform(0.85, 1.1)
    img = (table_bgr[None, None, :] * (1.0 + 0.11 * tone)[..., None]).astype(np.float32)
    ox, oy = rng.uniform(0, 0.05, 2)
    hx = np.mod(pm.xr + np.float32(X_REF - ox), np.float32(0.05)) - np.float32(0.025)
    hy = np.mod(pm.yr + np.float32(Y_REF - oy), np.float32(0.05)) - np.float32(0.025)
    holes = _coverage(np.hypot(hx, hy) - 0.008, pm.pixel_m)
    img *= (1.0 - 0.75 * holes)[..., None]
    dots = np.zeros((h, w), np.float32)
    for _ in range(160):
        u, v = rng.uniform(0, w), rng.uniform(0, h)
        cv2.circle(dots, (int(u * 16), int(v * 16)), int(rng.uniform(1.0, 3.5) * 16),
                   float(rng.choice([-0.5, 0.6])), -1, cv2.LINE_AA, shift=4)
    img *= (1.0 + dots)[..., None]

    truth = scene_ground_truth(spec, camera)
    if spec.layout != 'empty_table':
        u, v = geo.local(pm.x, pm.y)
        u = u.astype(np.float32)
        v = v.astype(np.float32)
        light_dir = rng.uniform(-1, 1, 2)
        light_dir = 0.004 * light_dir / np.linalg.norm(light_dir)     # [m] shadow offset
        su, sv = geo.local(pm.x - light_dir[0], pm.y - light_dir[1])
        shadow = np.zeros((h, w), np.float32)
        for i in range(len(geo.plates)):
            shadow = np.maximum(shadow, _smooth(geo.plate_sd(su, sv, i), 0.003))
        img *= (1.0 - 0.45 * shadow)[..., None]
        if spec.has_seam:
            band = _coverage(geo.gap_band_sd(u, v), pm.pixel_m)
            floor = np.float32(0.22) * img
            img += (floor - img) * band[..., None]
        for i, (rect, _side) in enumerate(geo.plates):
            cov = _coverage(geo.plate_sd(u, v, i), pm.pixel_m)
            rows, cols = np.nonzero(cov.any(axis=1))[0], np.nonzero(cov.any(axis=0))[0]
            if not len(rows):
                continue
            r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
            win = pm.window(r0, r1, c0, c1)
            wcov = cov[r0:r1, c0:c1]
            colour = _plate_colour(rng, spec, camera, win, geo, bounds, rect, mpp, wcov)
            patch = img[r0:r1, c0:c1]
            patch += (colour - patch) * wcov[..., None]
        if spec.has_seam:
            _tack_welds(rng, spec, camera, pm, img)

    # --- lighting: a broad lamp spot, a gradient across the cell, lens vignetting
    lamp = np.array([rng.uniform(0.18, 0.32), rng.uniform(-0.1, 0.1)])
    sigma = rng.uniform(0.08, 0.14)
    grad = rng.uniform(-1.2, 1.2, 2)
    lx, ly = pm.xr - np.float32(lamp[0] - X_REF), pm.yr - np.float32(lamp[1] - Y_REF)
    spot = np.exp((lx * lx + ly * ly) * np.float32(-0.5 / sigma ** 2))
    light = (np.float32(0.72) + np.float32(0.42) * spot
             + np.float32(grad[0]) * (pm.xr + np.float32(X_REF - 0.25))
             + np.float32(grad[1]) * (pm.yr + np.float32(Y_REF)))
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((uu - camera.camera_matrix[0, 2]) ** 2 + (vv - camera.camera_matrix[1, 2]) ** 2) \
        / float((w / 2) ** 2 + (h / 2) ** 2)
    vignette = 1.0 - 0.32 * r2 + 0.06 * r2 * r2
    img *= (light * vignette).astype(np.float32)[..., None]
    img = cv2.GaussianBlur(img, (0, 0), 0.7)

    if spec.has_seam:
        t = rng.uniform(0.3, 0.7)
        flash_xy = spec.seam_polyline(101)[int(t * 100)] + rng.uniform(-0.02, 0.02, 2)
    else:
        flash_xy = np.array([rng.uniform(0.2, 0.3), rng.uniform(-0.06, 0.06)])
    flash_px = _project_polyline(camera, flash_xy[None, :])[0]
    glare = []
    if spec.glare:
        for _ in range(int(rng.integers(3, 6))):
            glare.append((rng.uniform(0.1, 0.9) * w, rng.uniform(0.1, 0.9) * h,
                          rng.uniform(8, 40), rng.uniform(4, 18), rng.uniform(0, 180),
                          rng.uniform(80, 200)))
    return _SceneBase(image=img, truth=truth, flash_px=flash_px, glare=glare)


def _plate_colour(rng, spec, camera, pm, geo, bounds, rect, mpp, cov) -> np.ndarray:
    """(H, W, 3) float32 BGR of one plate: steel, mill scale, brushing, rust, lines."""
    h, w = pm.x.shape
    grey = rng.uniform(128, 165)
    base = np.array([grey * 1.02, grey, grey * 0.97], np.float32)
    mill = _fbm(rng, pm, bounds, (0.03, 0.008, 0.002), (1.0, 0.7, 0.4))
    mill_mask = np.clip(0.5 + 0.9 * mill, 0, 1) * spec.mill_scale
    mill_bgr = np.array([98, 92, 86], np.float32)
    angle = math.atan2(geo.d[1], geo.d[0]) + rng.choice([0.0, math.pi / 2]) \
        + rng.uniform(-0.05, 0.05)
    brush = _noise_layer(rng, pm, 0.00035, bounds, (math.cos(angle), math.sin(angle)), 40.0)
    grain = _noise_layer(rng, pm, 0.0006, bounds)
    col = base[None, None, :] * (1 - mill_mask[..., None]) + mill_bgr * mill_mask[..., None]
    col *= (1.0 + 0.055 * brush + 0.03 * grain)[..., None]
    if spec.rust > 0:
        rust_n = _fbm(rng, pm, bounds, (0.025, 0.007, 0.0015), (1.0, 0.6, 0.4))
        thr = np.quantile(rust_n[cov > 0.5], 1.0 - spec.rust) if np.any(cov > 0.5) else 9.0
        rust_mask = np.clip((rust_n - thr) * 1.2, 0, 1)
        rust_tex = 1.0 + 0.2 * _noise_layer(rng, pm, 0.0008, bounds) \
            + 0.1 * _noise_layer(rng, pm, 0.004, bounds)
        rust_bgr = np.array([62, 84, 112], np.float32)
        col += (rust_bgr * rust_tex[..., None] - col) * (0.6 * rust_mask)[..., None]
    # scratches: faint bright hairlines, anywhere on the plate, any direction
    lines = np.zeros((h, w), np.float32)
    u0, u1, v0, v1 = rect
    for _ in range(int(rng.integers(15, 35))):
        p = geo.to_base(rng.uniform(u0, u1), rng.uniform(v0, v1))
        _draw_lines(lines, camera, [_segment(p, rng.uniform(0, math.pi * 2),
                                             rng.uniform(0.005, 0.045))],
                    0.0001, mpp, rng.uniform(0.25, 0.6), pm.origin)
    col *= (1.0 + lines)[..., None]
    if spec.marker_lines:
        # soapstone line roughly parallel to the seam but 15-30 mm away, broken chalk
        chalk = np.zeros((h, w), np.float32)
        side = 1 if abs(v1) > abs(v0) else -1
        off = side * rng.uniform(0.015, 0.03)
        if v0 + 0.005 < off < v1 - 0.005:
            us = rng.uniform(u0, u0 + 0.3 * (u1 - u0))
            ue = rng.uniform(u0 + 0.6 * (u1 - u0), u1)
            t = np.linspace(us, ue, 12)
            xy = np.column_stack(geo.to_base(t, off + rng.normal(0, 0.0004, 12)
                                             + 0.02 * math.sin(rng.uniform(-0.08, 0.08))
                                             * (t - us)))
            _draw_lines(chalk, camera, [xy], 0.0015, mpp, 1.0, pm.origin)
            chalk *= np.clip(0.65 + 0.5 * _noise_layer(rng, pm, 0.002, bounds), 0, 1)
            col += (np.array([215, 222, 226], np.float32) - col) * (0.8 * chalk)[..., None]
        # black marker: a cross and a short cut line across the plate
        ink = np.zeros((h, w), np.float32)
        cu, cv_ = rng.uniform(u0 + 0.02, u1 - 0.02), rng.uniform(v0 + 0.01, v1 - 0.01)
        arm = rng.uniform(0.006, 0.01)
        a = rng.uniform(0, math.pi)
        segs = []
        for aa in (a, a + math.pi / 2):
            c = np.array(geo.to_base(cu, cv_))
            dvec = np.array([math.cos(aa), math.sin(aa)]) * arm
            segs.append(np.linspace(c - dvec, c + dvec, 6))
        p = geo.to_base(rng.uniform(u0, u1), rng.uniform(v0, v1))
        segs.append(_segment(p, math.atan2(geo.d[1], geo.d[0]) + rng.uniform(0.6, 1.2),
                             rng.uniform(0.025, 0.045)))
        _draw_lines(ink, camera, segs, 0.0009, mpp, 1.0, pm.origin)
        col += (np.array([48, 40, 36], np.float32) - col) * (0.9 * ink)[..., None]
    return col


def _tack_welds(rng, spec, camera, pm, img) -> None:
    """Short convex beads bridging the gap, with a heat-tint ring around each."""
    n = spec.tack_welds
    if n <= 0:
        return
    ts = (np.arange(n) + 0.5) / n + rng.uniform(-0.25, 0.25, n) / n
    seam = spec.seam_polyline(401)
    for t in ts:
        i = int(np.clip(t, 0.02, 0.98) * 400)
        p = seam[i]
        tan = seam[min(i + 1, 400)] - seam[max(i - 1, 0)]
        tan /= np.linalg.norm(tan)
        half_len = rng.uniform(0.0025, 0.004)
        half_w = spec.gap_m / 2 + rng.uniform(0.002, 0.0032)
        # work in a window around the tack: 2.2 semi-axes plus a margin
        cu, cv_ = _project_polyline(camera, p[None, :])[0]
        ext = int(2.4 * max(half_len, half_w) / camera.metres_per_pixel()) + 4
        h, w = pm.x.shape
        r0, r1 = max(0, int(cv_) - ext), min(h, int(cv_) + ext + 1)
        c0, c1 = max(0, int(cu) - ext), min(w, int(cu) + ext + 1)
        if r0 >= r1 or c0 >= c1:
            continue
        dx, dy = pm.x[r0:r1, c0:c1] - p[0], pm.y[r0:r1, c0:c1] - p[1]
        a = (dx * tan[0] + dy * tan[1]) / half_len
        b = (-dx * tan[1] + dy * tan[0]) / half_w
        r = np.sqrt(a * a + b * b).astype(np.float32)
        rr = r
        pix = pm.pixel_m[r0:r1, c0:c1]
        cov = _coverage((rr - 1.0) * min(half_len, half_w), pix)
        ring = np.clip(1.0 - np.abs(rr - 1.45) / 0.5, 0, 1) * 0.5
        patch = img[r0:r1, c0:c1]
        tint = np.array([120, 105, 70], np.float32)           # straw/blue heat tint
        patch += (tint - patch) * (ring * (1 - cov))[..., None]
        rough = 1.0 + 0.18 * rng.standard_normal(rr.shape).astype(np.float32)
        bead = np.array([105, 108, 112], np.float32) \
            * ((0.7 + 0.7 * np.clip(1 - rr * rr, 0, 1)) * rough)[..., None]
        patch += (bead - patch) * cov[..., None]


def _gap_px(spec, camera, seam_xy) -> float:
    """Mean gap width in the image [px]: the seam normal's gap segment, projected."""
    k = len(seam_xy)
    tan = np.gradient(seam_xy, axis=0)
    tan /= np.linalg.norm(tan, axis=1)[:, None]
    nrm = np.column_stack([-tan[:, 1], tan[:, 0]])
    a = _project_polyline(camera, seam_xy + nrm * spec.gap_m / 2)
    b = _project_polyline(camera, seam_xy - nrm * spec.gap_m / 2)
    return float(np.mean(np.hypot(*(a - b).T))) if k else 0.0


def _scene_base(spec: SceneSpec, camera: CameraModel) -> _SceneBase:
    key = (spec, _camera_key(camera))
    if key not in _BASE_CACHE:
        if len(_BASE_CACHE) >= 6:             # ~16 MB each
            _BASE_CACHE.pop(next(iter(_BASE_CACHE)))
        _BASE_CACHE[key] = _build_base(spec, camera)
    return _BASE_CACHE[key]


@dataclasses.dataclass(frozen=True)
class SceneLayers:
    """A scene's static drawing, split for a renderer that moves its plates (live_camera)."""

    image: np.ndarray          # (H, W, 3) float32 BGR [DN]: what render_frame starts each frame
    #                            from (table, plates, textures, light, lens blur), before
    #                            flicker, glare, flash and noise; a copy
    plate_cover: tuple         # per plate, A (left of start -> end) then B: (H, W) float32
    #                            [0..1] share of each pixel the plate covers, blurred as the
    #                            image is; () for an empty table
    truth: SceneTruth


def scene_layers(spec: SceneSpec, camera: CameraModel | None = None) -> SceneLayers:
    """The static layers of a scene as render_frame draws them, with each plate's coverage.

    Draws nothing new: the image is the cached static base of render_frame (about 1.5 s the
    first time), the coverage is the same signed-distance antialiasing the plates were drawn
    with, blurred by the same lens blur.
    """
    camera = camera or _default_camera()
    base = _scene_base(spec, camera)
    pm = _plate_map(camera)
    covers = []
    if spec.layout != 'empty_table':
        geo = _Geometry(spec)
        u, v = geo.local(pm.x, pm.y)
        u = u.astype(np.float32)
        v = v.astype(np.float32)
        for i in range(len(geo.plates)):
            cov = _coverage(geo.plate_sd(u, v, i), pm.pixel_m)
            covers.append(cv2.GaussianBlur(cov, (0, 0), 0.7))
    return SceneLayers(image=base.image.copy(), plate_cover=tuple(covers), truth=base.truth)


def _blob(img: np.ndarray, u: float, v: float, sx: float, sy: float, angle_deg: float,
          bgr: np.ndarray) -> None:
    """Add an elliptical Gaussian blob (sigmas [px]) of peak colour bgr, in a window."""
    h, w = img.shape[:2]
    ext = 3.5 * max(sx, sy)
    r0, r1 = max(0, int(v - ext)), min(h, int(v + ext) + 1)
    c0, c1 = max(0, int(u - ext)), min(w, int(u + ext) + 1)
    if r0 >= r1 or c0 >= c1:
        return
    yy, xx = np.mgrid[r0:r1, c0:c1].astype(np.float32)
    ca, sa = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    a = ((xx - u) * ca + (yy - v) * sa) / sx
    b = (-(xx - u) * sa + (yy - v) * ca) / sy
    g = np.exp(-0.5 * (a * a + b * b))
    img[r0:r1, c0:c1] += g[..., None] * bgr


def _default_camera() -> CameraModel:
    if not _DEFAULT_CAMERA:
        _DEFAULT_CAMERA.append(load_camera_model())
    return _DEFAULT_CAMERA[0]


def render_frame(spec: SceneSpec, frame_index: int,
                 camera: CameraModel | None = None) -> RenderedFrame:
    """Render frame frame_index of a scene, with its ground truth.

    :param spec: the scene
    :param frame_index: 0-based frame number; its time is frame_index / spec.fps [s]
    :param camera: the camera to render through; None for load_camera_model()
    :return: the image (uint8 BGR, camera.height x camera.width) and the exact seam
    """
    camera = camera or _default_camera()
    if int(frame_index) != frame_index or frame_index < 0:
        raise SceneError(f'{spec.name}: frame_index {frame_index!r} must be an integer >= 0')
    frame_index = int(frame_index)
    base = _scene_base(spec, camera)
    rng = np.random.default_rng([spec.seed, frame_index])
    t = frame_index / spec.fps
    gain = 1.0 + 0.012 * math.sin(2 * math.pi * 1.7 * t) + 0.006 * rng.standard_normal()
    img = base.image * np.float32(gain)
    for (u, v, sx, sy, ang, amp) in base.glare:
        a = amp * (0.75 + 0.5 * rng.random())
        _blob(img, u, v, sx, sy, ang, np.array([a, a, a * 0.97], np.float32))
    flash = bool(spec.flash and rng.random() < spec.flash_fraction)
    if flash:
        fu, fv = base.flash_px + rng.normal(0, 6, 2)
        power = rng.uniform(0.6, 1.0)
        img *= np.float32(1.0 + 0.35 * power)                       # the arc lights the cell
        _blob(img, fu, fv, 160 * power, 140 * power, 0, np.array([120, 110, 100],
                                                                 np.float32) * power)
        _blob(img, fu, fv, 45 * power, 40 * power, 0, np.array([400, 380, 340],
                                                               np.float32) * power)
        _blob(img, fu, fv, 12, 10, 0, np.array([900, 900, 900], np.float32))
        if spec.spatter:
            streaks = np.zeros(img.shape[:2], np.float32)
            for _ in range(int(rng.integers(15, 45))):
                ang = rng.uniform(0, 2 * math.pi)
                r_start = rng.uniform(10, 120)
                length = rng.uniform(20, 220)
                k = 5
                for j in range(k):
                    r_a = r_start + length * j / k
                    r_b = r_start + length * (j + 1) / k
                    pa = (fu + r_a * math.cos(ang), fv + r_a * math.sin(ang))
                    pb = (fu + r_b * math.cos(ang + 0.02), fv + r_b * math.sin(ang + 0.02))
                    cv2.line(streaks, (int(pa[0] * 16), int(pa[1] * 16)),
                             (int(pb[0] * 16), int(pb[1] * 16)),
                             float(220 * (1 - j / k) * rng.uniform(0.6, 1.0)),
                             int(rng.integers(1, 3)), cv2.LINE_AA, shift=4)
            streaks = cv2.GaussianBlur(streaks, (0, 0), 0.6)
            img += streaks[..., None] * np.array([0.55, 0.85, 1.0], np.float32)
    # sensor: shot noise (variance ~ signal) plus read noise, per channel, then 8-bit
    noise = rng.standard_normal(img.shape, dtype=np.float32)
    np.clip(img, 0.0, 255.0, out=img)
    sigma = np.sqrt(np.float32(spec.noise_sigma ** 2) + np.float32(0.06) * img)
    img += noise * sigma
    image = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    truth = base.truth
    return RenderedFrame(image=image, seam_px=truth.seam_px.copy(),
                         seam_base=truth.seam_base.copy(), gap_m=truth.gap_m,
                         gap_px=truth.gap_px, has_seam=truth.has_seam,
                         joint_type=truth.joint_type, orientation=truth.orientation,
                         frame_index=frame_index, time_s=t, flash=flash, scene=spec.name)


def ground_truth_msg(frame: RenderedFrame, stamp: Any = None) -> Any:
    """The frame's ground truth as a weld_msgs/SeamPath (frame base_link, confidence 1).

    :param stamp: builtin_interfaces/Time, or a time in seconds [s], or None for frame.time_s
    """
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Point, Point32
    from weld_msgs.msg import SeamPath
    msg = SeamPath()
    if stamp is None:
        stamp = frame.time_s
    if isinstance(stamp, Time):
        msg.header.stamp = stamp
    else:
        ns = int(round(float(stamp) * 1e9))
        msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    msg.header.frame_id = 'base_link'
    msg.found = bool(frame.has_seam)
    msg.reason = (f'ground truth of scene {frame.scene}' if frame.has_seam
                  else f'ground truth: scene {frame.scene} has no joint')
    if frame.has_seam:
        msg.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                      for p in frame.seam_base]
        msg.image_points = [Point32(x=float(p[0]), y=float(p[1]), z=0.0)
                            for p in frame.seam_px]
    msg.gap_width = float(frame.gap_m)
    msg.gap_width_px = float(frame.gap_px)
    msg.confidence = 1.0
    msg.orientation = int(frame.orientation)
    msg.joint_type = int(frame.joint_type)
    msg.stability = 0.0
    msg.frames_used = 1
    return msg
