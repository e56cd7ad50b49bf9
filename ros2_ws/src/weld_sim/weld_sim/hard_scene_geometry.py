"""The hard set's world: random cameras and their rays, the analytic surfaces (plate boxes, an
upright plate, pipes), steel and table materials, and the scene of each kind."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from weld_perception.camera_model import CameraModel
from weld_sim import scene_renderer as sr

_GRID = 16                      # [px] undistortion grid step
TABLE_RADIUS_M = 1.0            # [m] the table's extent around the scene
FAR_M = 20.0                    # [m] distance of the far wall beyond it
MAX_TEXTURE_M = 2.2             # [m] largest texture extent of one surface
WIDE_GAP_M = (4.0e-3, 12.0e-3)  # [m] butt gap of a wide-gap scene: the gap a camera close to
                                # the plates sees, without widening every other line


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


def _build(rng, kind: str, wide_gap: bool = False) -> _Scene:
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
        gap_range = WIDE_GAP_M if wide_gap else (0.3e-3, 3.0e-3)
        gap = rng.uniform(*gap_range) if kind == 'butt' else 0.0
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
# edges from signed distances [px]

def _edge_px(sd: np.ndarray) -> np.ndarray:
    """Signed distance [m] to [px] by its image gradient (for antialiased coverage)."""
    if min(sd.shape) < 2:
        return np.sign(sd) * np.float32(9.0)
    gy, gx = np.gradient(sd)
    return sd / np.maximum(np.hypot(gx, gy), 1e-9)


def _coverage_px(sd_px: np.ndarray) -> np.ndarray:
    return np.clip(0.5 - sd_px, 0.0, 1.0).astype(np.float32)
