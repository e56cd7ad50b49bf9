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
the same spec gives the same bytes (``python -m weld_sim.hard_set_files --check`` hashes the set).

  python -m weld_sim.hard_set_files --out DIR [--seams 200] [--negatives 40] [--seed 12]
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from weld_perception.camera_model import CameraModel
from weld_sim import scene_renderer as sr
from weld_sim.errors import SceneError
from weld_sim.hard_scene_geometry import (_Scene, _build, _camera, _rays, _scaled_camera,
                                          _table)
from weld_sim.hard_scene_shading import _clutter, _draw_marks, _shade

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
WIDE_MAX_GAP_PX_AT_1280 = 64.0  # [px at 1280 long side] the same for a wide-gap scene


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
    wide_gap: bool = False      # a butt gap of hard_scene_geometry.WIDE_GAP_M (4-12 mm), up to
                                # WIDE_MAX_GAP_PX_AT_1280 in the image: the seam network's
                                # training scenes only (the hard set has none)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise SceneError(f'hard scene {self.index}: kind {self.kind!r} is not one of '
                             f'{KINDS}')
        if self.wide_gap and self.kind != 'butt':
            raise SceneError(f'hard scene {self.index}: a wide gap needs a butt joint, not '
                             f'{self.kind!r}')
        if not (64 <= self.width <= 8192 and 64 <= self.height <= 8192):
            raise SceneError(f'hard scene {self.index}: size {self.width}x{self.height} px '
                             'outside 64..8192')

    @property
    def has_seam(self) -> bool:
        return self.kind in SEAM_KINDS

    @property
    def name(self) -> str:
        return f'hard_{self.index:04d}_{self.kind}{"_wide" if self.wide_gap else ""}'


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


def wide_gap_set(n: int, seed: int) -> list[HardSpec]:
    """n butt joints with a wide gap (HardSpec.wide_gap), each at the size hard_set(n, 0, seed)
    draws for its index: scenes for training and fitting, never in the hard set."""
    return [dataclasses.replace(spec, kind='butt', wide_gap=True)
            for spec in hard_set(n, 0, seed=seed)]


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
        widest = WIDE_MAX_GAP_PX_AT_1280 if spec.wide_gap else MAX_GAP_PX_AT_1280
        wide = _gap_px(scene, cam_out) * 1280 / max(spec.width, spec.height) > widest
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
    scene = _build(rng, spec.kind, spec.wide_gap)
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
