"""The hard set: seeded photo-like scenes of weld joints, the variety real photos show.

Pure numpy/OpenCV (no rclpy). ``scene_renderer`` draws the scenes the detector was built for
(a fixed overhead camera, lit plates with a clean dark gap). Real photos (../shared/real_seams)
also show: a lamp that lights one corner and leaves the rest black, exposure from dark to blown
out, rust and mill scale, specular streaks, plates that touch (no visible gap: a thin line or
only a change of texture or brightness), fillet / T joints between plates at an angle seen in
perspective, butt joints of pipes (a seam across a cylinder), the holes of a perforated table,
clamps and a torch in view, sensor noise, blur, JPEG artefacts, colour casts, sizes from
640x480 to 4K, and seams that cross only part of the image. This module randomises all of
that, with exact ground truth.

How: each scene is a few analytic surfaces in a world frame (metres, z up, the table at z = 0):
plate boxes, an upright plate standing on the base plate at 60-120 deg, or two pipe sections
lying on the table. A random camera (``CameraModel``: pinhole, plumb_bob distortion, tilted up
to 40 deg) looks at them; every pixel's ray (lens distortion undone on a grid, bilinear in
between) is intersected with the surfaces, the nearest hit is shaded (textures from the
renderer's plate-plane noise, a point lamp with fall-off and a cone, Blinn-Phong highlights
streaked along the brushing, occlusion in the gap and the corner) and antialiased at the gap
edges from the signed distance to the seam. The ground truth is ``CameraModel.project`` of the
3-D seam (the visible part, inside the image), so it agrees with the image to the camera
model's precision. Scenes are rendered with their long side at most ``RENDER_MAX_SIDE`` and
resized to their size (pixel centres kept; the truth is projected through the scaled camera),
then blurred, given sensor noise, quantised and JPEG-coded at full size.

Determinism: scene ``index`` of a set draws everything from ``default_rng([seed, index])``;
the same spec gives the same bytes (``python -m weld_sim.hard_scenes --check`` hashes the set).

  python -m weld_sim.hard_scenes --out DIR [--seams 200] [--negatives 40] [--seed 12]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import pathlib
import sys

import cv2
import numpy as np

from weld_perception.camera_model import CameraModel
from weld_sim import scene_renderer as sr
from weld_sim.errors import SceneError

SEAM_KINDS = ('butt', 'touching', 'fillet', 'pipe')
NEGATIVE_KINDS = ('neg_table', 'neg_plate_edge', 'neg_marker', 'neg_bare_plate')
KINDS = SEAM_KINDS + NEGATIVE_KINDS
# share of each seam kind in a set (the rest of the positives are butt joints)
SEAM_MIX = {'touching': 0.22, 'fillet': 0.22, 'pipe': 0.16}
SIZES = ((640, 480), (1024, 768), (1280, 1024), (1600, 1200), (1920, 1080), (2592, 1944),
         (3840, 2160))
RENDER_MAX_SIDE = 1024          # [px] scenes are rendered at most this large, then resized
HARD_SET_SEED = 12
N_SEAMS, N_NEGATIVES = 200, 40
MIN_SEAM_FRAC = 0.2             # visible seam at least this fraction of the image long side
STRAIGHT_TOL_PX = 1.5           # [px at 1280 long side] the visible seam stays this straight
MAX_GAP_PX_AT_1280 = 24.0       # [px at 1280 long side] widest gap in the image (a closer
                                # camera is drawn again)
_GRID = 16                      # [px] undistortion grid step
TABLE_RADIUS_M = 1.0            # [m] the table's extent around the scene
FAR_M = 20.0                    # [m] distance of the far wall beyond it
MAX_TEXTURE_M = 2.2             # [m] largest texture extent of one surface


@dataclasses.dataclass(frozen=True)
class HardSpec:
    """One scene of the hard set; everything else is drawn from default_rng([seed, index])."""

    index: int
    kind: str
    width: int                  # [px]
    height: int                 # [px]
    seed: int = HARD_SET_SEED
    clean: bool = False         # the same scene and light without clutter, lens and sensor
                                # effects (exposure 1, no noise, blur, JPEG): for tests

    def __post_init__(self):
        if self.kind not in KINDS:
            raise SceneError(f'hard scene {self.index}: kind {self.kind!r} is not one of '
                             f'{KINDS}')
        if not (64 <= self.width <= 8192 and 64 <= self.height <= 8192):
            raise SceneError(f'hard scene {self.index}: size {self.width}x{self.height} px '
                             'outside 64..8192')

    @property
    def has_seam(self) -> bool:
        return self.kind in SEAM_KINDS

    @property
    def name(self) -> str:
        return f'hard_{self.index:04d}_{self.kind}'


@dataclasses.dataclass
class HardFrame:
    """A rendered hard scene and its ground truth."""

    image: np.ndarray           # (H, W, 3) uint8 BGR
    seam_px: np.ndarray         # (N, 2) [px] visible seam centreline; (0, 2) without a seam
    line_px: np.ndarray         # (4,) [px] u1 v1 u2 v2: the visible seam's two ends; (0,)
    gap_m: float                # [m] gap width (0: touching plates, fillet, no seam)
    gap_px: float               # [px] gap width in the image at the seam's middle
    joint_type: int             # SeamPath.JOINT_* (renderer constants)
    has_seam: bool
    kind: str
    name: str
    camera: CameraModel         # the camera of this image (its size), world frame = base_link
    conditions: dict            # what was drawn: exposure, blur, jpeg quality, ...

    def truth_dict(self) -> dict:
        """JSON-ready ground truth (pixels, metres)."""
        return {'name': self.name, 'kind': self.kind, 'has_seam': self.has_seam,
                'width': int(self.image.shape[1]), 'height': int(self.image.shape[0]),
                'line_px': [round(float(v), 3) for v in self.line_px],
                'seam_px': [[round(float(u), 3), round(float(v), 3)] for u, v in self.seam_px],
                'gap_m': round(self.gap_m, 7), 'gap_px': round(self.gap_px, 3),
                'joint_type': int(self.joint_type), 'conditions': self.conditions}


def hard_set(n_seams: int = N_SEAMS, n_negatives: int = N_NEGATIVES,
             seed: int = HARD_SET_SEED) -> list[HardSpec]:
    """The seeded hard set: n_seams scenes with a seam, then n_negatives without, fixed order."""
    if n_seams < 0 or n_negatives < 0:
        raise SceneError(f'hard set: counts {n_seams}, {n_negatives} must be >= 0')
    rng = np.random.default_rng([seed, 0x4A5D])
    kinds = []
    for kind, share in SEAM_MIX.items():
        kinds += [kind] * int(round(share * n_seams))
    kinds = (kinds + ['butt'] * n_seams)[:n_seams]
    kinds = [kinds[i] for i in rng.permutation(n_seams)]
    kinds += [NEGATIVE_KINDS[i % len(NEGATIVE_KINDS)] for i in range(n_negatives)]
    specs = []
    for i, kind in enumerate(kinds):
        w, h = SIZES[int(rng.integers(len(SIZES)))]
        if rng.random() < 0.2:                       # portrait phone photos
            w, h = h, w
        specs.append(HardSpec(index=i, kind=kind, width=w, height=h, seed=seed))
    return specs


def training_half(specs: list[HardSpec]) -> tuple[list[HardSpec], list[HardSpec]]:
    """The seeded split for anything fitted on the set: (even indices, odd indices)."""
    return [s for s in specs if s.index % 2 == 0], [s for s in specs if s.index % 2 == 1]


# --------------------------------------------------------------------------------------------
# camera

def _look_rotation(yaw: float, tilt: float, roll: float) -> np.ndarray:
    """base_link <- optical for a camera looking down, tilted by tilt [rad] towards +x of
    the yaw direction, rolled about its axis by roll [rad]."""
    r0 = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])   # down, image up +x
    cz, sz = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    ct, st = math.cos(tilt), math.sin(tilt)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]])        # about optical x
    cr, sr_ = math.cos(roll), math.sin(roll)
    rr = np.array([[cr, -sr_, 0.0], [sr_, cr, 0.0], [0.0, 0.0, 1.0]])      # about optical z
    return rz @ r0 @ rx @ rr


def _camera(rng, size: tuple[int, int], target: np.ndarray, distance: float, tilt: float,
            yaw: float, roll: float) -> CameraModel:
    w, h = size
    hfov = math.radians(rng.uniform(42.0, 68.0))
    f = (w / 2) / math.tan(hfov / 2)
    k = np.array([[f, 0.0, (w - 1) / 2 + rng.normal(0, 0.01 * w)],
                  [0.0, f * rng.uniform(0.998, 1.002), (h - 1) / 2 + rng.normal(0, 0.01 * h)],
                  [0.0, 0.0, 1.0]])
    dist = np.array([rng.uniform(-0.18, 0.06), rng.uniform(-0.05, 0.08), 0.0, 0.0, 0.0])
    rot = _look_rotation(yaw, tilt, roll)
    centre = np.asarray(target, float) - rot[:, 2] * distance
    return CameraModel(width=w, height=h, camera_matrix=k, distortion=dist, rotation=rot,
                       translation=centre, plate_surface_z=0.0, camera_name='hard_set')


def _scaled_camera(cam: CameraModel, w: int, h: int) -> CameraModel:
    """The same camera at another resolution (pixel centres kept, as cv2.resize maps them)."""
    sx, sy = w / cam.width, h / cam.height
    k = cam.camera_matrix.copy()
    k[0, 0] *= sx
    k[1, 1] *= sy
    k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
    k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
    return dataclasses.replace(cam, width=w, height=h, camera_matrix=k)


def _interp_matrix(n_out: int, grid: np.ndarray) -> np.ndarray:
    """(n_out, len(grid)) linear interpolation weights from grid positions to 0..n_out-1."""
    x = np.arange(n_out, dtype=float)
    j = np.clip(np.searchsorted(grid, x, side='right') - 1, 0, len(grid) - 2)
    t = (x - grid[j]) / (grid[j + 1] - grid[j])
    m = np.zeros((n_out, len(grid)))
    m[np.arange(n_out), j] = 1 - t
    m[np.arange(n_out), j + 1] = t
    return m


def _rays(cam: CameraModel) -> np.ndarray:
    """(H, W, 3) float32 unit ray directions in base_link of every pixel (distortion undone)."""
    w, h = cam.width, cam.height
    gu = np.unique(np.concatenate([np.arange(0, w, _GRID), [w - 1]])).astype(float)
    gv = np.unique(np.concatenate([np.arange(0, h, _GRID), [h - 1]])).astype(float)
    uu, vv = np.meshgrid(gu, gv)
    px = np.column_stack([uu.ravel(), vv.ravel()]).reshape(-1, 1, 2)
    norm = cv2.undistortPointsIter(px, cam.camera_matrix, cam.distortion, None, None,
                                   (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12))
    norm = norm.reshape(len(gv), len(gu), 2)
    mu, mv = _interp_matrix(w, gu), _interp_matrix(h, gv)
    xn = (mv @ (norm[:, :, 0] @ mu.T)).astype(np.float32)
    yn = (mv @ (norm[:, :, 1] @ mu.T)).astype(np.float32)
    rot = cam.rotation.astype(np.float32)
    d = np.empty((h, w, 3), np.float32)
    for k in range(3):
        d[..., k] = rot[k, 0] * xn + rot[k, 1] * yn + rot[k, 2]
    d *= (1.0 / np.sqrt(np.sum(d * d, axis=-1)))[..., None]
    return d


# --------------------------------------------------------------------------------------------
# surfaces: each gives per-pixel hit distance and, where it wins, local coordinates

@dataclasses.dataclass
class _Quad:
    """A rectangle: origin o, unit axes a, b, extents la, lb [m]; seen from the side of a x b."""

    name: str
    o: np.ndarray
    a: np.ndarray
    b: np.ndarray
    la: float
    lb: float
    material: dict
    two_sided: bool = False

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.a, self.b)

    def hit(self, c: np.ndarray, d: np.ndarray) -> np.ndarray:
        n = self.normal.astype(np.float32)
        dn = d @ n
        with np.errstate(divide='ignore', invalid='ignore'):
            t = np.float32((self.o - c) @ n) / dn
            ca, cb = np.float32((c - self.o) @ self.a), np.float32((c - self.o) @ self.b)
            s = ca + t * (d @ self.a.astype(np.float32))
            r = cb + t * (d @ self.b.astype(np.float32))
        ok = (t > 0) & (s >= 0) & (s <= self.la) & (r >= 0) & (r <= self.lb)
        if not self.two_sided:
            ok &= dn < 0
        return np.where(ok, t, np.inf).astype(np.float32)

    def coords(self, c, d, t):
        p = c.astype(np.float32) + t[..., None] * d
        rel = p - self.o.astype(np.float32)
        return p, rel @ self.a.astype(np.float32), rel @ self.b.astype(np.float32)


@dataclasses.dataclass
class _Pipe:
    """A cylinder lying along unit axis a from centre-line point o, length la, radius rad."""

    name: str
    o: np.ndarray
    a: np.ndarray
    la: float
    rad: float
    material: dict

    def hit(self, c: np.ndarray, d: np.ndarray) -> np.ndarray:
        a = self.a.astype(np.float32)
        oc = (c - self.o).astype(np.float32)
        da = d @ a
        dp = d - da[..., None] * a
        op = oc - (oc @ a) * a
        qa = np.sum(dp * dp, axis=-1)
        qb = 2 * (dp @ op)
        qc = np.float32(op @ op - self.rad ** 2)
        disc = qb * qb - 4 * qa * qc
        with np.errstate(invalid='ignore', divide='ignore'):
            t = (-qb - np.sqrt(np.maximum(disc, 0))) / (2 * qa)
        s = np.float32(oc @ a) + t * da
        ok = (disc > 0) & (t > 0) & (s >= 0) & (s <= self.la)
        return np.where(ok, t, np.inf).astype(np.float32)

    def coords(self, c, d, t):
        a = self.a.astype(np.float32)
        p = c.astype(np.float32) + t[..., None] * d
        rel = p - self.o.astype(np.float32)
        s = rel @ a
        radial = rel - s[..., None] * a
        up = np.array([0, 0, 1], np.float32)
        side = np.cross(a, up)
        ang = np.arctan2(radial @ side, radial @ up)          # 0 at the top of the pipe
        return p, s, ang * np.float32(self.rad)              # along, around [m]


# --------------------------------------------------------------------------------------------
# textures: the renderer's plate-plane noise on a surface's own coordinates

def _texture_map(s: np.ndarray, r: np.ndarray) -> sr._PlateMap:
    """The renderer's per-pixel plate-plane map, here in a surface's own coordinates [m]."""
    return sr._PlateMap(x=s, y=r, pixel_m=np.ones_like(s),
                        xr=(s - sr.X_REF).astype(np.float32), yr=(r - sr.Y_REF).astype(np.float32))


def _window_coords(s: np.ndarray, r: np.ndarray, mask: np.ndarray):
    """Bounds [m] of the masked coordinates, and the coordinates clipped into them (pixels
    outside the mask belong to another surface: their values are only kept finite)."""
    sm, rm = s[mask], r[mask]
    # at most MAX_TEXTURE_M across (the noise grids grow with it): a surface seen that far
    # from the scene's centre is a few pixels wide, and clipped texture there is not seen
    cs, cr = float(np.median(sm)), float(np.median(rm))
    half = MAX_TEXTURE_M / 2
    b = (max(float(sm.min()), cs - half) - 0.01, min(float(sm.max()), cs + half) + 0.01,
         max(float(rm.min()), cr - half) - 0.01, min(float(rm.max()), cr + half) + 0.01)
    s = np.clip(np.nan_to_num(s), b[0], b[1]).astype(np.float32)
    r = np.clip(np.nan_to_num(r), b[2], b[3]).astype(np.float32)
    return s, r, b


def _steel_material(rng, finish: str | None = None) -> dict:
    finish = finish or str(rng.choice(['mill_scale', 'rusty', 'bright', 'brushed', 'painted']))
    grey = rng.uniform(0.18, 0.5)
    tint = rng.normal(0, 0.04, 3)
    return dict(kind='steel', finish=finish, albedo=np.clip(grey * (1 + tint), 0.05, 0.9),
                rust=rng.uniform(0.4, 0.95) if finish == 'rusty' else rng.uniform(0, 0.25),
                mill=rng.uniform(0.4, 1.0) if finish == 'mill_scale' else rng.uniform(0, 0.3),
                brush=rng.uniform(0.03, 0.12) if finish in ('brushed', 'bright') else
                rng.uniform(0.0, 0.05),
                brush_angle=rng.uniform(0, math.pi),
                specular=rng.uniform(0.2, 1.4) if finish in ('bright', 'brushed') else
                rng.uniform(0.0, 0.5),
                shininess=rng.uniform(8, 80))


def _albedo(rng, mat: dict, s: np.ndarray, r: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(h, w, 3) float32 BGR albedo [0..1] of a steel surface at coordinates s, r [m]."""
    s, r, b = _window_coords(s, r, mask)
    pm = _texture_map(s, r)
    base = np.asarray(mat['albedo'], np.float32)
    col = np.broadcast_to(base, s.shape + (3,)).astype(np.float32)
    if mat['mill'] > 0:
        mill = sr._fbm(rng, pm, b, (0.03, 0.008, 0.002), (1.0, 0.7, 0.4))
        m = (np.clip(0.5 + 0.9 * mill, 0, 1) * mat['mill'])[..., None]
        col = col * (1 - m) + np.array([0.16, 0.15, 0.14], np.float32) * m
    if mat['brush'] > 0:
        ang = mat['brush_angle']
        brush = sr._noise_layer(rng, pm, 0.0004, b, (math.cos(ang), math.sin(ang)), 40.0)
        col = col * (1 + mat['brush'] * brush)[..., None]
    grain = sr._noise_layer(rng, pm, 0.0008, b)
    col = col * (1 + 0.05 * grain)[..., None]
    if mat['rust'] > 0:
        rust = sr._fbm(rng, pm, b, (0.025, 0.007, 0.0015), (1.0, 0.6, 0.4))
        thr = np.quantile(rust[mask][::7], 1 - mat['rust'])
        m = np.clip((rust - thr) * 1.5, 0, 1)[..., None]
        tex = 1 + 0.3 * sr._noise_layer(rng, pm, 0.0007, b)[..., None]
        rust_bgr = np.array([0.05, 0.10, 0.20], np.float32) * np.float32(rng.uniform(0.6, 1.4))
        col = col * (1 - 0.85 * m) + rust_bgr * tex * (0.85 * m)
    return np.clip(col, 0.005, 1.0).astype(np.float32)


def _table_albedo(rng, table: dict, x: np.ndarray, y: np.ndarray,
                  mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(albedo (h, w, 3), hole occlusion (h, w) [0..1]) of the table at base_link x, y [m]."""
    x, y, b = _window_coords(x, y, mask)
    pm = _texture_map(x, y)
    tone = sr._fbm(rng, pm, b, (0.06, 0.015, 0.004), (1.0, 0.6, 0.35))
    col = np.asarray(table['albedo'], np.float32) * (1 + table['wear'] * tone)[..., None]
    holes = np.zeros(x.shape, np.float32)
    if table['holes']:
        pitch, rad = table['pitch'], table['hole_r']
        hx = np.mod(x - table['ox'], pitch) - pitch / 2
        hy = np.mod(y - table['oy'], pitch) - pitch / 2
        sd = np.hypot(hx, hy) - rad
        holes = _coverage_px(_edge_px(sd))
    return np.clip(col, 0.005, 1.0).astype(np.float32), holes


# --------------------------------------------------------------------------------------------
# scene building

@dataclasses.dataclass
class _Scene:
    surfaces: list
    seam3d: np.ndarray | None       # (K, 3) [m] seam centreline (None: negative)
    gap_m: float
    joint_type: int
    target: np.ndarray              # [m] what the camera looks at
    seam_line_width: float          # [m] touching: width of the dark line (0: none)
    seam_line_depth: float          # [1] its darkness
    lines: list                     # marker / chalk lines: (surface name, (k, 2) [m], w, bgr)
    notes: dict


def _plate_box(name: str, x0: float, x1: float, y0: float, y1: float, thick: float,
               mat: dict, frame: tuple) -> list[_Quad]:
    """Top and four sides of a plate [m] in a seam frame (origin p, unit d along, n left)."""
    p, d, n = frame
    z = np.array([0.0, 0.0, 1.0])

    def at(u, v, h=0.0):
        return np.array([*(p + u * d + v * n), h])
    d3, n3 = np.array([*d, 0.0]), np.array([*n, 0.0])
    mat_side = dict(mat, side=True)
    return [
        _Quad(name, at(x0, y0, thick), d3, n3, x1 - x0, y1 - y0, mat),
        _Quad(name + '_side', at(x0, y0), d3, z, x1 - x0, thick, mat_side),           # -n face
        _Quad(name + '_side', at(x1, y1), -d3, z, x1 - x0, thick, mat_side),          # +n face
        _Quad(name + '_side', at(x0, y1), -n3, z, y1 - y0, thick, mat_side),          # -d face
        _Quad(name + '_side', at(x1, y0), n3, z, y1 - y0, thick, mat_side),           # +d face
    ]


def _build(rng, kind: str) -> _Scene:
    ang = rng.uniform(0, 2 * math.pi)
    d = np.array([math.cos(ang), math.sin(ang)])
    n = np.array([-d[1], d[0]])
    p = rng.normal(0, 0.01, 2)
    frame = (p, d, n)
    thick = rng.uniform(0.003, 0.012)
    notes: dict = {}
    lines: list = []
    surfaces: list = []
    seam3d, gap, joint, line_w, line_k = None, 0.0, sr.JOINT_UNKNOWN, 0.0, 0.0
    partial = rng.random() < 0.35                  # the joint ends inside the picture
    half = rng.uniform(0.03, 0.09) if partial else rng.uniform(0.25, 0.4)
    wa, wb = rng.uniform(0.04, 0.2), rng.uniform(0.04, 0.2)
    notes['partial'] = bool(partial)
    if kind in ('butt', 'touching'):
        gap = rng.uniform(0.3e-3, 3.0e-3) if kind == 'butt' else 0.0
        mat_a = _steel_material(rng)
        same = rng.random() < 0.5
        mat_b = dict(mat_a, seed_offset=1) if same else _steel_material(rng)
        if kind == 'touching':
            line_w = rng.uniform(0.0, 0.4e-3) if rng.random() < 0.75 else 0.0
            line_k = rng.uniform(0.1, 0.6)
            if line_w == 0.0 and same:                   # a seam must show as something
                mat_b = _steel_material(rng)
        tb = thick * (rng.uniform(0.8, 1.2) if rng.random() < 0.3 else 1.0)
        surfaces += _plate_box('plate_a', -half, half, gap / 2, wa, thick, mat_a, frame)
        surfaces += _plate_box('plate_b', -half, half, -wb, -gap / 2, tb, mat_b, frame)
        thick = max(thick, tb) if kind == 'butt' else thick
        t = np.linspace(-half, half, 241)
        seam3d = np.column_stack([p + t[:, None] * d, np.full(len(t), min(thick, tb))])
        joint = sr.JOINT_BUTT
        notes.update(finish_a=mat_a['finish'], finish_b=mat_b['finish'], same_plates=same)
    elif kind == 'fillet':
        alpha = math.radians(rng.uniform(55, 95))           # upright plate vs base plate
        mat_a, mat_b = _steel_material(rng), _steel_material(rng)
        height = rng.uniform(0.04, 0.15)
        surfaces += _plate_box('plate_b', -half, half, -wb, wb * 0.2, thick, mat_b, frame)
        up = np.array([*(n * math.cos(alpha)), math.sin(alpha)])
        foot = np.array([*(p - half * d), thick])
        d3 = np.array([*d, 0.0])
        face_mat = dict(mat_a, upright=True)
        surfaces.append(_Quad('plate_a', foot, d3, up, 2 * half, height, face_mat))
        # the upright plate's top edge (its thickness), facing up-ish
        t2 = rng.uniform(0.003, 0.01)
        back = np.cross(d3, up)
        top = foot + up * height
        surfaces.append(_Quad('plate_a_side', top - back * t2, d3, back, 2 * half, t2,
                              dict(face_mat, side=True), two_sided=True))
        t = np.linspace(-half, half, 241)
        seam3d = np.column_stack([p + t[:, None] * d, np.full(len(t), thick)])
        gap = 0.0
        joint = sr.JOINT_T
        notes.update(angle_deg=round(math.degrees(alpha), 2))
        line_w = rng.uniform(0.0, 0.6e-3)
        line_k = rng.uniform(0.1, 0.5)
    elif kind == 'pipe':
        rad = rng.uniform(0.02, 0.08)
        # the gap at most 5 % of the radius, so that the seam fits the image at most 24 px wide
        gap = rng.uniform(0.3e-3, min(3.0e-3, 0.05 * rad)) if rng.random() < 0.7 else 0.0
        length_a, length_b = rng.uniform(0.06, 0.3), rng.uniform(0.06, 0.3)
        centre = np.array([*p, rad])
        a3 = np.array([*d, 0.0])
        mat_a = _steel_material(rng)
        mat_b = mat_a if rng.random() < 0.5 else _steel_material(rng)
        surfaces.append(_Pipe('pipe_a', centre - a3 * length_a, a3, length_a - gap / 2, rad,
                              mat_a))
        surfaces.append(_Pipe('pipe_b', centre + a3 * gap / 2, a3, length_b, rad, mat_b))
        # the bore, seen through the gap (a wall of 5-15 % of the radius)
        surfaces.append(_Pipe('pipe_bore', centre - a3 * length_a, a3, length_a + length_b,
                              rad * rng.uniform(0.85, 0.95), dict(mat_a, side=True)))
        notes.update(radius_m=round(rad, 4))
        joint = sr.JOINT_BUTT
        thick = rad
        # the seam: the circle where the sections meet (visible part chosen later)
        th = np.linspace(-math.pi, math.pi, 721)
        side = np.array([*n, 0.0])
        seam3d = centre + rad * (np.cos(th)[:, None] * np.array([0, 0, 1.0])
                                 + np.sin(th)[:, None] * side)
        line_w = rng.uniform(0.1e-3, 0.5e-3) if gap == 0.0 else 0.0
        line_k = rng.uniform(0.2, 0.6)
    elif kind in ('neg_plate_edge', 'neg_marker', 'neg_bare_plate'):
        mat = _steel_material(rng)
        size = 0.5 if kind == 'neg_bare_plate' else rng.uniform(0.06, 0.25)
        off = 0.0 if kind == 'neg_bare_plate' else rng.uniform(-0.05, 0.05)
        surfaces += _plate_box('plate_a', -size, size, off - rng.uniform(0.05, 0.2),
                               off + rng.uniform(0.05, 0.2), thick, mat, frame)
        if kind == 'neg_marker':
            for _ in range(int(rng.integers(1, 4))):
                a0 = rng.uniform(0, math.pi)
                length = rng.uniform(0.02, 0.07)
                c = p + rng.normal(0, 0.02, 2)
                k = np.linspace(-length / 2, length / 2, 16)
                wob = rng.normal(0, 0.0005, 16).cumsum() * 0.3
                xy = c + k[:, None] * np.array([math.cos(a0), math.sin(a0)]) \
                    + wob[:, None] * np.array([-math.sin(a0), math.cos(a0)])
                bgr = (0.03, 0.03, 0.04) if rng.random() < 0.6 else (0.9, 0.92, 0.95)
                lines.append(('plate_a', xy, rng.uniform(0.0006, 0.0018), bgr, thick))
    notes['thickness_m'] = round(thick, 4)
    # chalk lines parallel to a seam, 10-40 mm away, on half the positives
    if seam3d is not None and kind != 'pipe' and rng.random() < 0.5:
        off = (-1 if kind == 'fillet' else rng.choice([-1, 1])) * rng.uniform(0.01, 0.04)
        k = np.linspace(-half * 0.8, half * 0.8, 12)
        xy = p + k[:, None] * d + (off + rng.normal(0, 0.0003, 12))[:, None] * n
        lines.append(('plate_a' if off > 0 else 'plate_b', xy, rng.uniform(0.0008, 0.002),
                      (0.85, 0.88, 0.9), thick))
    target = np.array([*(p + rng.normal(0, 0.01 if not partial else 0.03, 2)), thick])
    if kind == 'pipe':             # in the seam circle's plane, so the seam images straight
        target[:2] -= d * float((target[:2] - p) @ d)
    if seam3d is not None and partial and kind != 'pipe':
        target[:2] = p + d * rng.uniform(-half, half) * 0.5
    return _Scene(surfaces, seam3d, gap, joint, target, line_w, line_k, lines, notes)


def _table(rng) -> dict:
    style = str(rng.choice(['perforated', 'perforated', 'steel', 'white']))
    albedo = {'perforated': rng.uniform(0.15, 0.4), 'steel': rng.uniform(0.06, 0.25),
              'white': rng.uniform(0.6, 0.85)}[style]
    return dict(style=style, albedo=albedo * (1 + rng.normal(0, 0.05, 3)),
                wear=rng.uniform(0.05, 0.3), holes=style == 'perforated',
                pitch=rng.uniform(0.05, 0.1), hole_r=rng.uniform(0.008, 0.014),
                ox=rng.uniform(0, 0.1), oy=rng.uniform(0, 0.1))


# --------------------------------------------------------------------------------------------
# rendering

def _edge_px(sd: np.ndarray) -> np.ndarray:
    """Signed distance [m] to [px] by its image gradient (for antialiased coverage)."""
    if min(sd.shape) < 2:
        return np.sign(sd) * np.float32(9.0)
    gy, gx = np.gradient(sd)
    return sd / np.maximum(np.hypot(gx, gy), 1e-9)


def _coverage_px(sd_px: np.ndarray) -> np.ndarray:
    return np.clip(0.5 - sd_px, 0.0, 1.0).astype(np.float32)


def _shade(rng, scene: _Scene, table: dict, cam: CameraModel, rays: np.ndarray,
           light: dict) -> tuple[np.ndarray, np.ndarray]:
    """Linear BGR radiance (H, W, 3) float32 of the scene seen through cam."""
    h, w = rays.shape[:2]
    c = cam.translation
    with np.errstate(divide='ignore', invalid='ignore'):
        depth = np.where(rays[..., 2] < 0, np.float32(-c[2]) / rays[..., 2],
                         np.float32(np.inf)).astype(np.float32)       # the table
    owner = np.full((h, w), len(scene.surfaces), np.int16)
    # the table ends TABLE_RADIUS_M from the scene; beyond it a dim far wall (owner -1)
    far_x = c[0] + depth * rays[..., 0] - scene.target[0]
    far_y = c[1] + depth * rays[..., 1] - scene.target[1]
    far = ~(np.hypot(far_x, far_y) < TABLE_RADIUS_M)
    depth[far] = FAR_M
    owner[far] = -1
    for i, surf in enumerate(scene.surfaces):
        t = surf.hit(c, rays)
        nearer = t < depth
        owner[nearer] = i
        depth[nearer] = t[nearer]
    p = c.astype(np.float32) + depth[..., None] * rays
    normal = np.zeros((h, w, 3), np.float32)
    albedo = np.zeros((h, w, 3), np.float32)
    spec = np.zeros((h, w), np.float32)
    shin = np.full((h, w), 20.0, np.float32)
    occl = np.ones((h, w), np.float32)
    streak = np.zeros((h, w), np.float32)
    seam_sd = np.full((h, w), np.inf, np.float32)     # [m] distance from the seam line
    textures: dict = {}

    wall = owner == -1
    albedo[wall] = 0.03
    normal[wall] = -rays[wall]
    # the table, then each surface, in the bounding window of the pixels it owns
    for i in range(len(scene.surfaces) + 1):
        m = owner == i
        if not m.any():
            continue
        rows, cols = np.nonzero(m.any(axis=1))[0], np.nonzero(m.any(axis=0))[0]
        win = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        mw = m[win]
        if i == len(scene.surfaces):
            alb, holes = _table_albedo(rng, table, p[win][..., 0], p[win][..., 1], mw)
            albedo[win][mw] = alb[mw]
            occl[win][mw] = (1 - 0.9 * holes)[mw]
            normal[win][mw] = (0, 0, 1)
            spec[win][mw] = 0.15
            continue
        surf = scene.surfaces[i]
        mat = surf.material
        key = surf.name.replace('_side', '')
        if key not in textures:            # faces of one plate share one texture stream
            textures[key] = int(rng.integers(1 << 62))
        sub = np.random.default_rng([textures[key], i])
        pw, s_, r_ = surf.coords(c, rays[win], depth[win])
        if isinstance(surf, _Pipe):
            radial = pw - (surf.o.astype(np.float32) + s_[..., None] * surf.a.astype(np.float32))
            nw = radial / np.maximum(np.linalg.norm(radial, axis=-1, keepdims=True), 1e-9)
            normal[win][mw] = nw[mw]
        else:
            normal[win][mw] = surf.normal
        alb = _albedo(sub, mat, s_, r_, mw)
        if mat.get('side'):
            alb *= np.float32(0.7)
        albedo[win][mw] = alb[mw]
        spec[win][mw] = mat['specular']
        shin[win][mw] = mat['shininess']
        ang = mat['brush_angle']
        if mat['brush'] > 0 and mat['specular'] > 0.2:
            sc, rc, b = _window_coords(s_, r_, mw)
            st = sr._noise_layer(sub, _texture_map(sc, rc), 0.002, b,
                                 (math.cos(ang), math.sin(ang)), 30.0)
            streak[win][mw] = np.clip(st, -1, 2)[mw]
    # the seam: signed distance of each hit from the seam line on its own surface
    if scene.seam3d is not None:
        seam_sd = _seam_distance(scene, p, owner)
        if scene.joint_type == sr.JOINT_T or isinstance(scene.surfaces[0], _Pipe):
            # the seam is on the plates (corner) or the pipe; the table is not near it
            seam_sd[owner == len(scene.surfaces)] = np.inf
    # lighting: a point lamp with an inverse-square fall-off inside a soft cone, ambient
    lamp = light['pos'].astype(np.float32)
    to_l = lamp - p
    dist_l = np.linalg.norm(to_l, axis=-1)
    to_l /= dist_l[..., None]
    ndotl = np.clip(np.sum(normal * to_l, axis=-1), 0, 1)
    axis = light['axis'].astype(np.float32)
    cone = np.clip((-(to_l @ axis) - light['cos_outer']) / (1 - light['cos_outer']), 0, 1)
    cone = cone ** light['cone_power']
    irr = light['power'] * ndotl * cone / (dist_l ** 2) + light['ambient']
    view = -rays
    half_v = to_l + view
    half_v /= np.linalg.norm(half_v, axis=-1, keepdims=True)
    ndoth = np.clip(np.sum(normal * half_v, axis=-1), 0, 1)
    highlight = spec * ndoth ** shin * (1 + 1.5 * streak) * light['power'] * cone \
        / dist_l ** 2 * 0.3
    # occlusion: the gap floor and the fillet corner get less light
    if scene.seam3d is not None and np.isfinite(seam_sd).any():
        occl *= _seam_occlusion(scene, seam_sd, rng)
    radiance = albedo * (irr * occl)[..., None] + np.clip(highlight, 0, 50)[..., None]
    return radiance.astype(np.float32)


def _seam_distance(scene: _Scene, p: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """[m] distance of each hit point from the seam centreline (3-D, to the nearest sample)."""
    seam = scene.seam3d
    if scene.joint_type == sr.JOINT_BUTT and seam[0, 2] == seam[-1, 2] and \
            abs(seam[0, 2] - seam[len(seam) // 2, 2]) < 1e-12:
        a, b = seam[0, :2], seam[-1, :2]
        d = (b - a) / np.linalg.norm(b - a)
        rel = p[..., :2] - a.astype(np.float32)
        along = rel @ d.astype(np.float32)
        across = rel @ np.array([-d[1], d[0]], np.float32)
        length = float(np.linalg.norm(b - a))
        out = np.abs(across).astype(np.float32)
        return np.where((along >= 0) & (along <= length), out, np.inf).astype(np.float32)
    if len(seam) > 300:                                          # the pipe circle
        centre = seam.mean(axis=0)
        n_ax = np.cross(seam[10] - centre, seam[200] - centre)
        n_ax /= np.linalg.norm(n_ax)
        return np.abs((p - centre.astype(np.float32)) @ n_ax.astype(np.float32))
    a, b = seam[0], seam[-1]
    d = (b - a) / np.linalg.norm(b - a)
    rel = p - a.astype(np.float32)
    along = rel @ d.astype(np.float32)
    perp = rel - along[..., None] * d.astype(np.float32)
    out = np.linalg.norm(perp, axis=-1)
    length = float(np.linalg.norm(b - a))
    return np.where((along >= 0) & (along <= length), out, np.inf).astype(np.float32)


def _seam_occlusion(scene: _Scene, sd: np.ndarray, rng) -> np.ndarray:
    """Light reaching points near the seam [0..1]: dark in a gap, shaded in a corner."""
    out = np.ones(sd.shape, np.float32)
    finite = np.isfinite(sd)
    if scene.gap_m > 0:
        sd_px = _edge_px(np.where(finite, sd - scene.gap_m / 2, 1.0))
        cov = _coverage_px(sd_px)                 # 1 inside the gap opening
        floor = rng.uniform(0.03, 0.3)
        out *= 1 - (1 - floor) * cov
    if scene.seam_line_width > 0:
        sd_px = _edge_px(np.where(finite, sd - scene.seam_line_width / 2, 1.0))
        out *= 1 - scene.seam_line_depth * _coverage_px(sd_px)
    if scene.joint_type == sr.JOINT_T:
        reach = rng.uniform(0.002, 0.012)
        out *= 1 - rng.uniform(0.1, 0.5) * np.exp(-np.where(finite, sd, 1.0) / reach)
    return out


def _draw_marks(scene: _Scene, cam: CameraModel, img: np.ndarray) -> None:
    """Chalk and marker lines on the plates (drawn through the camera at the plate top)."""
    for _surface, xy, width, bgr, z in scene.lines:
        layer = np.zeros(img.shape[:2], np.float32)
        cam_z = dataclasses.replace(cam, plate_surface_z=float(z))
        sr._draw_lines(layer, cam_z, [xy], width, cam_z.metres_per_pixel(), 1.0)
        layer = np.clip(layer, 0, 1)[..., None]
        # the mark is lit like the plate under it: scale the plate's radiance by the albedo
        # ratio (chalk ~0.9, ink ~0.03 against steel ~0.35)
        img += (img * (np.asarray(bgr, np.float32) / 0.35) - img) * layer * 0.85


def _clutter(rng, img: np.ndarray, notes: dict) -> None:
    """Clamps and a torch nozzle in view, drawn over the scene (linear radiance)."""
    h, w = img.shape[:2]
    level = float(np.percentile(img[::4, ::4], 90)) + 1e-3
    if rng.random() < 0.3:                                    # a C-clamp body from a border
        side = int(rng.integers(4))
        L = rng.uniform(0.15, 0.35) * min(w, h)
        wid = rng.uniform(0.05, 0.12) * min(w, h)
        along = rng.uniform(0.1, 0.9)
        cx, cy = [(along * w, 0), (w, along * h), (along * w, h), (0, along * h)][side]
        a = [math.pi / 2, math.pi, -math.pi / 2, 0][side] + rng.uniform(-0.5, 0.5)
        d = np.array([math.cos(a), math.sin(a)])
        nrm = np.array([-d[1], d[0]])
        c0 = np.array([cx, cy]) - d * L * 0.2
        poly = np.array([c0 - nrm * wid / 2, c0 + d * L - nrm * wid / 2, c0 + d * L + nrm * wid
                         / 2, c0 + nrm * wid / 2])
        mask = np.zeros((h, w), np.float32)
        cv2.fillPoly(mask, [np.round(poly * 16).astype(np.int32)], 1.0, cv2.LINE_AA, shift=4)
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
        across = ((uu - c0[0]) * nrm[0] + (vv - c0[1]) * nrm[1]) / (wid / 2)
        shade = (0.4 + 0.6 * np.clip(1 - across ** 2, 0, 1)) * level * rng.uniform(0.2, 0.7)
        colour = np.array(rng.choice([[0.2, 0.2, 0.8], [0.6, 0.3, 0.1], [0.3, 0.3, 0.3]]),
                          np.float32)
        img += (colour * shade[..., None] - img) * mask[..., None]
        notes['clamp'] = True
    if rng.random() < 0.25:                                   # a torch nozzle from the bottom
        x = rng.uniform(0.15, 0.85) * w
        rad = rng.uniform(0.03, 0.07) * min(w, h)
        tip = np.array([x + rng.normal(0, 0.05 * w), h * rng.uniform(0.5, 0.85)])
        base = np.array([x, h + rad])
        d = (tip - base) / np.linalg.norm(tip - base)
        nrm = np.array([-d[1], d[0]])
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
        along = (uu - base[0]) * d[0] + (vv - base[1]) * d[1]
        across = ((uu - base[0]) * nrm[0] + (vv - base[1]) * nrm[1]) / rad
        length = float(np.linalg.norm(tip - base))
        mask = np.clip(1 - np.abs(across), 0, 1) * (along <= length) * (along >= 0)
        mask = np.clip(mask * rad, 0, 1).astype(np.float32)
        shade = level * (0.5 + 1.2 * np.clip(1 - (across - 0.3) ** 2, 0, 1)) \
            * rng.uniform(0.5, 1.3)
        copper = np.array([0.25, 0.45, 0.75], np.float32)
        img += (copper * shade[..., None] - img) * mask[..., None]
        notes['torch'] = True


def _place_camera(rng, spec: HardSpec, scene: _Scene,
                  size: tuple[int, int]) -> tuple[CameraModel, float]:
    """A camera (at the render size) that sees the seam long and straight enough; later
    attempts come closer and look more nearly straight down."""
    for attempt in range(40):
        closer = 0.85 ** max(0, attempt - 10)
        distance = rng.uniform(0.22, 0.7) * closer
        tilt = math.radians(rng.uniform(0, 40) if spec.kind != 'fillet' else
                            rng.uniform(15, 50)) * closer
        yaw = rng.uniform(0, 2 * math.pi)
        if spec.kind == 'fillet':          # look at the upright plate's front face
            face = scene.surfaces[-2].normal[:2]
            yaw = math.atan2(-face[1], -face[0]) + rng.uniform(-0.6, 0.6)
        if spec.kind == 'pipe':            # in the seam's plane: the seam images straight
            axis = scene.surfaces[0].a[:2]
            yaw = math.atan2(axis[1], axis[0]) + rng.choice([-0.5, 0.5]) * math.pi \
                + rng.uniform(-0.01, 0.01)
            distance = max(0.08, rng.uniform(2.0, 7.0) * scene.surfaces[0].rad)
        cam = _camera(rng, size, scene.target, distance, tilt, yaw, rng.uniform(-0.3, 0.3))
        if scene.seam3d is None:
            return cam, tilt
        cam_out = _scaled_camera(cam, spec.width, spec.height)
        seam = _visible_only_geometry(scene, cam_out)
        wide = _gap_px(scene, cam_out) * 1280 / max(spec.width, spec.height) > MAX_GAP_PX_AT_1280
        if len(seam) >= 2 and _seam_ok(seam, cam_out) and not wide:
            return cam, tilt
    raise SceneError(f'{spec.name}: no camera placement in 40 shows its seam')


def render_hard(spec: HardSpec) -> HardFrame:
    """Render one hard scene with its ground truth (same spec, same bytes).

    :raises SceneError: when no camera placement in 40 draws shows the seam well enough
    """
    rng = np.random.default_rng([spec.seed, spec.index])
    out_w, out_h = spec.width, spec.height
    scale = min(1.0, RENDER_MAX_SIDE / max(out_w, out_h))
    rw, rh = max(64, int(round(out_w * scale))), max(64, int(round(out_h * scale)))
    scene = _build(rng, spec.kind)
    table = _table(rng)
    cam, tilt = _place_camera(rng, spec, scene, (rw, rh))
    rays = _rays(cam)
    lamp_dir = rng.normal(0, 1, 3)
    lamp_dir[2] = abs(lamp_dir[2]) + 0.5
    lamp_dir /= np.linalg.norm(lamp_dir)
    lamp_pos = scene.target + lamp_dir * rng.uniform(0.3, 1.0)
    aim = scene.target + np.array([*rng.normal(0, 0.12, 2), 0.0])
    axis = (aim - lamp_pos) / np.linalg.norm(aim - lamp_pos)
    narrow = rng.random() < 0.4                    # a torch-like lamp: one bright spot
    light = dict(pos=lamp_pos, axis=axis,
                 cos_outer=math.cos(math.radians(rng.uniform(12, 30) if narrow else
                                                 rng.uniform(40, 85))),
                 cone_power=rng.uniform(1.0, 3.0), power=np.float32(1.0),
                 ambient=np.float32(rng.uniform(0.005, 0.25)))
    radiance = _shade(rng, scene, table, cam, rays, light)
    # normalise so the median lit point sits at 0.18 at exposure 1
    ref = float(np.percentile(radiance[::4, ::4], 70)) + 1e-6
    exposure = 2.0 ** rng.uniform(-3.2, 2.3)
    if spec.clean:
        exposure = 1.0
    img = radiance * np.float32(0.18 / ref * exposure)
    _draw_marks(scene, cam, img)
    notes = dict(scene.notes)
    if spec.clean:
        return _finish_clean(spec, scene, cam, img, notes)
    _clutter(rng, img, notes)
    # lens: vignetting, then the optics' blur
    vv, uu = np.mgrid[0:rh, 0:rw].astype(np.float32)
    r2 = ((uu - cam.camera_matrix[0, 2]) ** 2 + (vv - cam.camera_matrix[1, 2]) ** 2) \
        / float((rw / 2) ** 2 + (rh / 2) ** 2)
    vig = rng.uniform(0.0, 0.6)
    img *= (1 - vig * r2 + 0.2 * vig * r2 * r2)[..., None]
    cast = np.exp(rng.normal(0, 0.18, 3)).astype(np.float32)
    if rng.random() < 0.2:
        cast = np.array([0.7, 1.25, 0.85], np.float32) * rng.uniform(0.8, 1.2, 3)  # green
    img *= cast
    # the optics' blur and motion blur [px of the output], applied at the render size before
    # the resize (the same image, a kernel scale**2 times smaller)
    blur = rng.uniform(0.3, 2.2) * max(out_w, out_h) / 1280
    img = cv2.GaussianBlur(img, (0, 0), max(0.3, blur * scale))
    motion = 0.0
    if rng.random() < 0.15:
        motion = rng.uniform(3, 12) * max(out_w, out_h) / 1280
        m = motion * scale
        k = np.zeros((int(m) * 2 + 1,) * 2, np.float32)
        a = rng.uniform(0, math.pi)
        c0 = int(m)
        cv2.line(k, (int(c0 - math.cos(a) * m), int(c0 - math.sin(a) * m)),
                 (int(c0 + math.cos(a) * m), int(c0 + math.sin(a) * m)), 1.0, 1, cv2.LINE_AA)
        img = cv2.filter2D(img, -1, k / k.sum())
    if (rw, rh) != (out_w, out_h):
        img = cv2.resize(img, (out_w, out_h), interpolation=cv2.INTER_LINEAR)
    # sensor: shot + read noise in linear light, then the camera's tone curve, 8 bit, JPEG
    iso = rng.uniform(0.5, 3.0) / max(exposure, 0.3)
    noise = np.random.default_rng([spec.seed, spec.index, 1]).standard_normal(
        img.shape, dtype=np.float32)
    np.clip(img, 0, None, out=img)
    img += noise * np.sqrt(np.float32(0.00002 * iso) + np.float32(0.0004 * iso) * img)
    gamma = rng.uniform(1.8, 2.6)
    image = _tone(img, gamma)
    quality = int(rng.integers(30, 96)) if rng.random() < 0.85 else 0
    if quality:
        ok, buf = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, quality])
        image = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    conditions = dict(notes, exposure=round(float(exposure), 4), gamma=round(gamma, 3),
                      blur_px=round(float(blur), 3), motion_blur_px=round(float(motion), 2),
                      jpeg_quality=quality, table=table['style'],
                      lamp='narrow' if narrow else 'wide', vignetting=round(vig, 3),
                      cast=[round(float(v), 3) for v in cast],
                      tilt_deg=round(math.degrees(tilt), 2), noise_iso=round(float(iso), 3))
    return _frame(spec, scene, cam, image, conditions)


def _frame(spec: HardSpec, scene: _Scene, cam: CameraModel, image: np.ndarray,
           conditions: dict) -> HardFrame:
    cam_out = _scaled_camera(cam, spec.width, spec.height)
    if scene.seam3d is not None:
        seam_px = _visible_only_geometry(scene, cam_out)
        line = np.concatenate([seam_px[0], seam_px[-1]])
        gap_px = _gap_px(scene, cam_out)
    else:
        seam_px, line, gap_px = np.zeros((0, 2)), np.zeros(0), 0.0
    return HardFrame(image=image, seam_px=seam_px, line_px=line, gap_m=float(scene.gap_m),
                     gap_px=float(gap_px), joint_type=scene.joint_type,
                     has_seam=scene.seam3d is not None, kind=spec.kind, name=spec.name,
                     camera=cam_out, conditions=conditions)


def _tone(img: np.ndarray, gamma: float) -> np.ndarray:
    """8-bit image of linear radiance [0..1] through the tone curve x ** (1 / gamma): a
    4096-entry table indexed by sqrt(x), so that its steps near black stay below 0.2 of an
    8-bit level (sqrt is much cheaper than a power per pixel)."""
    lut = np.rint(255 * np.linspace(0, 1, 4096) ** (2 / gamma)).astype(np.uint8)
    idx = np.sqrt(np.clip(img, 0, 1)) * np.float32(4095) + np.float32(0.5)
    return lut[idx.astype(np.uint16)]


def _finish_clean(spec, scene, cam, img, notes) -> HardFrame:
    if (cam.width, cam.height) != (spec.width, spec.height):
        img = cv2.resize(img, (spec.width, spec.height), interpolation=cv2.INTER_LINEAR)
    image = _tone(img, 2.2)
    return _frame(spec, scene, cam, image, dict(notes, exposure=1.0, clean=True))


def _visible_only_geometry(scene: _Scene, cam: CameraModel) -> np.ndarray:
    """The visible seam [px]: points in front of the camera and inside the image, on a pipe
    only the side facing the camera; the longest such run. (Nothing in a scene stands between
    the camera and its seam: the upright plate of a fillet joint is seen from its front.)"""
    pts = scene.seam3d
    if scene.joint_type == sr.JOINT_BUTT and len(pts) > 300:     # pipe: only the near side
        centre = pts.mean(axis=0)
        facing = np.sum((pts - centre) * (cam.translation - pts), axis=1) > 0
        above = pts[:, 2] > 0.25 * centre[2]
        pts = pts[facing & above]
        if len(pts) < 2:
            return np.zeros((0, 2))
    cam_pts = (pts - cam.translation) @ cam.rotation
    if np.any(cam_pts[:, 2] <= 1e-3):
        pts = pts[cam_pts[:, 2] > 1e-3]
        if len(pts) < 2:
            return np.zeros((0, 2))
    px = cam.project(pts)
    m = 2.0
    inside = (px[:, 0] >= m) & (px[:, 0] <= cam.width - 1 - m) & (px[:, 1] >= m) \
        & (px[:, 1] <= cam.height - 1 - m)
    idx = np.nonzero(inside)[0]
    if len(idx) < 2:
        return np.zeros((0, 2))
    # the longest run of consecutive inside points
    splits = np.nonzero(np.diff(idx) > 1)[0] + 1
    runs = np.split(idx, splits)
    run = max(runs, key=len)
    return px[run]


def _seam_ok(seam_px: np.ndarray, cam: CameraModel) -> bool:
    """The visible seam is long enough and straight enough to be scored as a line."""
    long_side = max(cam.width, cam.height)
    chord = seam_px[-1] - seam_px[0]
    length = float(np.hypot(*chord))
    if length < MIN_SEAM_FRAC * long_side:
        return False
    rel = seam_px - seam_px[0]
    dev = np.abs(chord[0] * rel[:, 1] - chord[1] * rel[:, 0]) / length
    return float(dev.max()) * 1280 / long_side <= STRAIGHT_TOL_PX


def _gap_px(scene: _Scene, cam: CameraModel) -> float:
    if scene.gap_m <= 0:
        return 0.0
    pts = scene.seam3d
    k = len(pts) // 2
    if len(pts) > 300:                                       # pipe: across the seam = axis
        across = np.asarray(scene.surfaces[0].a)
        top = pts.mean(axis=0) + np.array([0, 0, scene.surfaces[0].rad])
        p = top
    else:
        tan = pts[min(k + 1, len(pts) - 1)] - pts[k - 1]
        across = np.array([-tan[1], tan[0], 0.0]) / np.linalg.norm(tan[:2])
        p = pts[k]
    a, b = cam.project(np.array([p - across * scene.gap_m / 2, p + across * scene.gap_m / 2]))
    return float(np.hypot(*(a - b)))


# --------------------------------------------------------------------------------------------
# the set on disk

def source_key() -> str:
    """12 hex digits of the sha256 of the code that renders the set (this module, the
    renderer's pieces, the camera model): a cache made by other code is never read."""
    from weld_perception import camera_model
    h = hashlib.sha256()
    for module in (sys.modules[__name__], sr, camera_model):
        h.update(pathlib.Path(module.__file__).read_bytes())
    h.update(f'{cv2.__version__} {np.__version__}'.encode())
    return h.hexdigest()[:12]


def cached_render(spec: HardSpec, cache_root: str | pathlib.Path) -> HardFrame:
    """render_hard(spec), kept in cache_root/<source_key()>/ (PNG + JSON, exact values): the
    same bytes and truth as a fresh render, without the seconds a 4K scene takes."""
    folder = pathlib.Path(cache_root) / source_key()
    stem = f'{spec.name}_s{spec.seed}_{spec.width}x{spec.height}{"_clean" if spec.clean else ""}'
    png, meta = folder / f'{stem}.png', folder / f'{stem}.json'
    if png.is_file() and meta.is_file():
        image = cv2.imread(str(png), cv2.IMREAD_COLOR)
        try:
            d = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError):
            d = None
        if image is not None and d is not None and image.shape[:2] == (spec.height, spec.width):
            cam = d['camera']
            camera = CameraModel(width=spec.width, height=spec.height,
                                 camera_matrix=np.array(cam['k']).reshape(3, 3),
                                 distortion=np.array(cam['d']),
                                 rotation=np.array(cam['r']).reshape(3, 3),
                                 translation=np.array(cam['t']), plate_surface_z=0.0,
                                 camera_name='hard_set')
            return HardFrame(image=image, seam_px=np.array(d['seam_px'], float).reshape(-1, 2),
                             line_px=np.array(d['line_px'], float), gap_m=d['gap_m'],
                             gap_px=d['gap_px'], joint_type=d['joint_type'],
                             has_seam=d['has_seam'], kind=spec.kind, name=spec.name,
                             camera=camera, conditions=d['conditions'])
    frame = render_hard(spec)
    folder.mkdir(parents=True, exist_ok=True)
    c = frame.camera
    d = {'seam_px': frame.seam_px.tolist(), 'line_px': frame.line_px.tolist(),
         'gap_m': frame.gap_m, 'gap_px': frame.gap_px, 'joint_type': frame.joint_type,
         'has_seam': frame.has_seam, 'conditions': frame.conditions,
         'camera': {'k': c.camera_matrix.ravel().tolist(), 'd': c.distortion.tolist(),
                    'r': c.rotation.ravel().tolist(), 't': c.translation.tolist()}}
    # written under temporary names and renamed: a reader never sees half a file
    tmp_png, tmp_meta = png.with_suffix('.tmp.png'), meta.with_suffix('.tmp.json')
    cv2.imwrite(str(tmp_png), frame.image)
    tmp_meta.write_text(json.dumps(d))
    tmp_png.replace(png)
    tmp_meta.replace(meta)
    return frame


def image_hash(frame: HardFrame) -> str:
    """sha256 of the image bytes and the ground truth JSON."""
    h = hashlib.sha256(frame.image.tobytes())
    h.update(json.dumps(frame.truth_dict(), sort_keys=True).encode())
    return h.hexdigest()


def write_set(out: pathlib.Path, specs: list[HardSpec], progress: bool = True) -> str:
    """Render specs into out/ (PNG images, truth.jsonl, sha256.txt); return the set's hash."""
    from tqdm import tqdm
    out.mkdir(parents=True, exist_ok=True)
    total = hashlib.sha256()
    lines, hashes = [], []
    for spec in tqdm(specs, desc='hard set', unit='image', disable=not progress):
        frame = render_hard(spec)
        cv2.imwrite(str(out / f'{spec.name}.png'), frame.image)
        truth = frame.truth_dict()
        truth['file'] = f'{spec.name}.png'
        lines.append(json.dumps(truth, sort_keys=True))
        digest = image_hash(frame)
        hashes.append(f'{digest}  {spec.name}')
        total.update(digest.encode())
    (out / 'truth.jsonl').write_text('\n'.join(lines) + '\n')
    (out / 'sha256.txt').write_text('\n'.join(hashes) + f'\n{total.hexdigest()}  SET\n')
    return total.hexdigest()


def set_hash(specs: list[HardSpec], progress: bool = False) -> str:
    """The hash write_set would report, without writing anything."""
    from tqdm import tqdm
    total = hashlib.sha256()
    for spec in tqdm(specs, desc='hashing hard set', unit='image', disable=not progress):
        total.update(image_hash(render_hard(spec)).encode())
    return total.hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m weld_sim.hard_scenes',
        description='Render the seeded hard set (photo-like seams and negatives with ground '
                    'truth) into a folder, or check it regenerates bit for bit.')
    parser.add_argument('--out', type=pathlib.Path, help='folder to write (PNG + truth.jsonl)')
    parser.add_argument('--seams', type=int, default=N_SEAMS, help='scenes with a seam')
    parser.add_argument('--negatives', type=int, default=N_NEGATIVES, help='scenes without')
    parser.add_argument('--seed', type=int, default=HARD_SET_SEED, help='set seed')
    parser.add_argument('--check', action='store_true',
                        help='render twice in this process and compare hashes (and, with '
                             '--out, against its sha256.txt)')
    args = parser.parse_args(argv)
    try:
        specs = hard_set(args.seams, args.negatives, args.seed)
    except SceneError as exc:
        print(f'hard_scenes: error: {exc}', file=sys.stderr)
        return 2
    if args.check:
        first = set_hash(specs, progress=True)
        again = set_hash(specs, progress=True)
        ok = first == again
        if args.out and (args.out / 'sha256.txt').is_file():
            stored = (args.out / 'sha256.txt').read_text().strip().splitlines()[-1].split()[0]
            ok &= stored == first
            print(f'{args.out}/sha256.txt: {stored}')
        print(f'set hash {first} ({"bit for bit" if ok else "DIFFERS"})')
        return 0 if ok else 1
    if not args.out:
        parser.error('give --out DIR or --check')
    digest = write_set(args.out, specs)
    print(f'{len(specs)} images in {args.out}, set hash {digest}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
