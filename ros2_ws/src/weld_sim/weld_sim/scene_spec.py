"""The standard scenes of the simulated cell: what a scene is (plates, seam, noise; metres on the
plate plane in base_link), its checks, and the named scenes the bags are made from."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from weld_geometry.arm_model import default_arm_file, load_arm
from weld_perception.seam_result import JOINT_BUTT, JOINT_T, JOINT_UNKNOWN
from weld_sim.errors import SceneError

LAYOUTS = ('horizontal', 'vertical', 'oblique', 't_joint', 'curved', 'no_joint', 'empty_table')

GAP_RANGE_M = (0.3e-3, 3.0e-3)
SEAM_LENGTH_RANGE_M = (0.100, 0.200)
IMAGE_MARGIN_PX = 16.0          # seam ends must lie at least this far inside the image

N_SEAM_POINTS = 41              # ground-truth polyline samples, start to end


@functools.lru_cache(maxsize=4)
def _arm_workspace(path: str) -> tuple[tuple[float, float], tuple[float, float]]:
    arm = load_arm(path)
    return arm.workspace_x, arm.workspace_y


def workspace() -> tuple[tuple[float, float], tuple[float, float]]:
    """The plate area under the camera, (x range, y range) [m, base_link]: the workspace of the
    arm file in use (read once per file), where every scene's seam must lie."""
    return _arm_workspace(str(default_arm_file()))


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    """One scene: plates, seam and noise. Lengths in metres on the plate plane (base_link).

    The seam runs from ``seam_start`` to ``seam_end`` (x, y in base_link), straight or, with
    ``bulge_m`` != 0, along a circular arc whose sagitta is ``bulge_m`` (positive to the left of
    start -> end). Plate A lies left of the seam, plate B right; ``plate_width_m`` are their
    widths across the chord. Butt joints: both plates are exactly as long as the seam, so the
    joint begins and ends at the plates' end edges. T joint: plate A (the bar of the T) overhangs
    the seam by ``t_overhang_m`` before its start and after its end; plate B (the stem) butts
    against A's side. ``no_joint``: one plate over the footprint of the pair, no gap.
    ``empty_table``: no plates.
    """

    name: str
    layout: str
    gap_m: float = 1.0e-3                              # [m] butt gap width
    seam_start: tuple[float, float] = (0.25, 0.08)     # [m] base_link x, y
    seam_end: tuple[float, float] = (0.25, -0.08)      # [m] base_link x, y
    bulge_m: float = 0.0                               # [m] arc sagitta; 0 = straight
    plate_width_m: tuple[float, float] = (0.065, 0.065)  # [m] plate A (left), plate B (right)
    t_overhang_m: tuple[float, float] = (0.04, 0.04)   # [m] T joint bar beyond start / end
    flash: bool = False                                # arc flash in some frames
    flash_fraction: float = 0.4                        # [0..1] share of frames with a flash
    glare: bool = False                                # specular glare blobs
    spatter: bool = False                              # spatter streaks (in flash frames)
    rust: float = 0.2                                  # [0..1] rusty share of the plates
    mill_scale: float = 0.6                            # [0..1] mill-scale strength
    tack_welds: int = 3                                # tack welds bridging the gap
    marker_lines: bool = True                          # chalk and marker lines on the plates
    noise_sigma: float = 2.0                           # [DN] sensor read noise, 8-bit levels
    seed: int = 0
    fps: float = 5.0                                   # [Hz] (the bags: 5 fps)
    n_frames: int = 20                                 # the bags: 4 s
    description: str = ''

    def __post_init__(self):
        if self.layout not in LAYOUTS:
            raise SceneError(f'{self.name}: layout {self.layout!r} is not one of {LAYOUTS}')
        if self.has_seam and not GAP_RANGE_M[0] <= self.gap_m <= GAP_RANGE_M[1]:
            raise SceneError(f'{self.name}: gap_m {self.gap_m!r} outside {GAP_RANGE_M} m')
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise SceneError(f'{self.name}: fps {self.fps!r} must be a positive number [Hz]')
        if int(self.n_frames) != self.n_frames or self.n_frames < 1:
            raise SceneError(f'{self.name}: n_frames {self.n_frames!r} must be an integer >= 1')
        if not 0.0 <= self.flash_fraction <= 1.0:
            raise SceneError(f'{self.name}: flash_fraction {self.flash_fraction!r} not in 0..1')
        if min(self.plate_width_m) <= 0.0:
            raise SceneError(f'{self.name}: plate_width_m {self.plate_width_m!r} must be > 0')
        if self.layout == 't_joint' and self.bulge_m != 0.0:
            raise SceneError(f'{self.name}: a t_joint seam must be straight, bulge_m '
                             f'{self.bulge_m!r}')
        if self.layout == 'curved' and self.bulge_m == 0.0:
            raise SceneError(f'{self.name}: a curved layout needs bulge_m != 0')
        chord = float(np.hypot(*np.subtract(self.seam_end, self.seam_start)))
        if self.layout != 'empty_table' and chord < 1e-3:
            raise SceneError(f'{self.name}: seam_start {self.seam_start} and seam_end '
                             f'{self.seam_end} coincide')
        if self.has_seam:
            length = self.seam_length_m
            if not SEAM_LENGTH_RANGE_M[0] <= length <= SEAM_LENGTH_RANGE_M[1]:
                raise SceneError(f'{self.name}: seam length {length * 1e3:.1f} mm outside '
                                 f'{SEAM_LENGTH_RANGE_M[0] * 1e3:.0f}..'
                                 f'{SEAM_LENGTH_RANGE_M[1] * 1e3:.0f} mm')
            if abs(self.bulge_m) >= chord / 2:
                raise SceneError(f'{self.name}: bulge_m {self.bulge_m!r} must be below half the '
                                 f'chord ({chord / 2:.4f} m)')
            pts = self.seam_polyline()
            wx, wy = workspace()
            bad = ((pts[:, 0] < wx[0]) | (pts[:, 0] > wx[1])
                   | (pts[:, 1] < wy[0]) | (pts[:, 1] > wy[1]))
            if np.any(bad):
                p = pts[np.argmax(bad)]
                raise SceneError(f'{self.name}: seam point ({p[0]:.4f}, {p[1]:.4f}) m lies '
                                 f'outside the workspace x {wx} y {wy} of the arm file')

    @property
    def has_seam(self) -> bool:
        return self.layout not in ('no_joint', 'empty_table')

    @property
    def joint_type(self) -> int:
        if not self.has_seam:
            return JOINT_UNKNOWN
        return JOINT_T if self.layout == 't_joint' else JOINT_BUTT

    @property
    def seam_length_m(self) -> float:
        """[m] arc length of the seam centreline."""
        pts = self.seam_polyline(513)
        return float(np.sum(np.hypot(*np.diff(pts[:, :2], axis=0).T)))

    def _frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Chord frame: origin seam_start, unit d along the chord, unit n to its left, length."""
        p0 = np.asarray(self.seam_start, dtype=float)
        chord = np.asarray(self.seam_end, dtype=float) - p0
        length = float(np.hypot(*chord))
        d = chord / length
        return p0, d, np.array([-d[1], d[0]]), length

    def seam_polyline(self, n: int = N_SEAM_POINTS) -> np.ndarray:
        """(n, 2) [m] base_link x, y of the seam centreline, start to end (even in u)."""
        p0, d, nrm, length = self._frame()
        t = np.linspace(0.0, 1.0, n)
        if self.bulge_m == 0.0:
            u, v = t * length, np.zeros(n)
        else:
            h = self.bulge_m
            radius = (length ** 2 / 4 + h ** 2) / (2 * h)          # signed
            cu, cv = length / 2, h - radius
            a0 = math.atan2(-cv, -cu)
            a1 = math.atan2(-cv, length - cu)
            if abs(a1 - a0) > math.pi:                              # take the short way round
                a1 += -2 * math.pi if a1 > a0 else 2 * math.pi
            ang = a0 + t * (a1 - a0)
            u = cu + abs(radius) * np.cos(ang)
            v = cv + abs(radius) * np.sin(ang)
        return p0 + u[:, None] * d + v[:, None] * nrm


def standard_scenes() -> list[SceneSpec]:
    """The bundled scenes (the bags in bags/ are made from these), in a fixed order."""

    def along(centre, angle_deg, length):
        """Seam start/end through centre (x, y) [m] at an image angle (0 = image u axis)."""
        # image u = base -y, image v = base -x (down); image angle up from u (counter-clockwise
        # on screen) -> base direction (sin a, -cos a)
        a = math.radians(angle_deg)
        d = np.array([math.sin(a), -math.cos(a)])
        c = np.asarray(centre)
        return (tuple(float(v) for v in (c - d * length / 2).round(6)),
                tuple(float(v) for v in (c + d * length / 2).round(6)))

    s_h, e_h = along((0.255, 0.0), 2.0, 0.160)
    s_v, e_v = along((0.250, 0.012), 91.5, 0.150)
    s_o, e_o = along((0.250, 0.000), 35.0, 0.170)
    s_t, e_t = along((0.275, 0.000), -3.0, 0.120)
    s_c, e_c = along((0.250, 0.000), 6.0, 0.150)
    s_n, e_n = along((0.248, -0.004), -7.0, 0.165)
    s_p, e_p = along((0.252, 0.000), 12.0, 0.150)
    return [
        SceneSpec('horizontal', 'horizontal', gap_m=1.2e-3, seam_start=s_h, seam_end=e_h,
                  seed=101, description='butt joint along the image rows, 1.2 mm gap'),
        SceneSpec('vertical', 'vertical', gap_m=2.0e-3, seam_start=s_v, seam_end=e_v,
                  plate_width_m=(0.070, 0.075), rust=0.5, seed=102,
                  description='butt joint along the image columns, 2.0 mm gap, rusty plates'),
        SceneSpec('oblique', 'oblique', gap_m=0.8e-3, seam_start=s_o, seam_end=e_o,
                  plate_width_m=(0.050, 0.050), seed=103,
                  description='butt joint at 35 deg in the image, 0.8 mm gap'),
        SceneSpec('t_joint', 't_joint', gap_m=1.5e-3, seam_start=s_t, seam_end=e_t,
                  plate_width_m=(0.060, 0.100), t_overhang_m=(0.050, 0.055), seed=104,
                  description="T joint: the stem plate's end edge meets the bar plate's side"),
        SceneSpec('curved', 'curved', gap_m=1.0e-3, seam_start=s_c, seam_end=e_c,
                  bulge_m=0.014, plate_width_m=(0.060, 0.060), seed=105,
                  description='butt joint along a circular arc (14 mm sagitta), 1.0 mm gap'),
        SceneSpec('noisy_flash', 'horizontal', gap_m=1.5e-3, seam_start=s_n, seam_end=e_n,
                  flash=True, glare=True, spatter=True, rust=0.4, seed=106,
                  description='horizontal butt joint with arc flash, glare and spatter '
                              '(Figure 12 of the paper)'),
        SceneSpec('narrow_gap', 'oblique', gap_m=0.3e-3, seam_start=s_p, seam_end=e_p,
                  plate_width_m=(0.060, 0.055), mill_scale=0.9, seed=107,
                  description='butt joint at 12 deg, 0.3 mm gap (the narrowest)'),
        SceneSpec('no_joint', 'no_joint', seam_start=s_h, seam_end=e_h, seed=108,
                  description='negative: one plate with chalk and marker lines, no joint'),
        SceneSpec('empty_table', 'empty_table', seed=109,
                  description='negative: the welding table with no plates'),
    ]


def scene_by_name(name: str) -> SceneSpec:
    """The standard scene called name; SceneError naming the known ones otherwise."""
    for spec in standard_scenes():
        if spec.name == name:
            return spec
    raise SceneError(f'no standard scene {name!r}; known: '
                     f'{[s.name for s in standard_scenes()]}')
