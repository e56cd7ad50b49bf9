"""Live cell scenarios: a scene, its camera, how the plates move while they are welded.

Pure (no rclpy). A scenario file (YAML, ``config/scenarios/*.yaml``) names

- ``scene``: a butt joint in the terms the bags use (weld_sim.scene_spec.SceneSpec fields), or
  ``base: <standard scene>`` with the fields to change;
- ``camera``: ``calibration_file`` ('' = weld_perception's default camera, the one
  seam_detector uses by default; a relative path is taken from the scenario's folder);
- ``motion``: the plates' motion in the plate plane over *heat time* t (seconds since the torch
  first reported arc_on; 0 before): a lateral drift of the seam start and of the seam end
  (``start_drift``, ``end_drift`` [m], positive towards plate A, i.e. to the left of
  start -> end) and a ``gap_opening`` [m] (extra gap at the seam end, 0 at the start, linear
  along the seam), each ramping from 0 to its final value over ``ramp_time`` [s] with a
  trapezoidal rate (it eases in and out over ``ramp_blend`` of ramp_time at each end);
- ``arc``: what the arc does to the image while it is on (flash share, spatter, glare, bead);
- ``torch``: the torch's and arm's size as drawn, and the lamp that casts its shadow.

Each plate moves rigidly: plate A (left) rotates about the seam start by
asin((end_drift - start_drift + gap_opening / 2) / L) and shifts by start_drift along the chord's
left normal; plate B the same with -gap_opening / 2 (L: the chord length; t-scaled by the
ramp). The ground-truth seam at heat time t is the centre line between the two moved plate
edges, start to end (``Scenario.seam_at``).

Every error names the file, the key and the bad value (ScenarioError).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import pathlib
from typing import Any, Mapping

import numpy as np
import yaml

from weld_sim.errors import SceneError
from weld_sim.scene_spec import (GAP_RANGE_M, IMAGE_MARGIN_PX, N_SEAM_POINTS, SceneSpec,
                                 scene_by_name, standard_scenes)

#: Scene layouts a live scenario may use: butt joints between two plates.
LIVE_LAYOUTS = ('horizontal', 'vertical', 'oblique', 'curved')

#: The scenarios that ship with weld_sim (config/scenarios/<name>.yaml).
SHIPPED = ('still', 'drift_1mm', 'drift_3mm_gap', 'flash_heavy')

MAX_DRIFT_M = 0.010             # [m] a drift beyond this is not heat distortion
MAX_GAP_OPENING_M = 0.003       # [m]


class ScenarioError(SceneError):
    """A scenario file that cannot be used: names the file, the key and the bad value."""


@dataclasses.dataclass(frozen=True)
class PlateMotion:
    """How the joint moves over heat time. Lengths [m] in the plate plane, times [s]."""

    start_drift: float = 0.0    # [m] final lateral drift of the seam start (+ towards plate A)
    end_drift: float = 0.0      # [m] final lateral drift of the seam end
    gap_opening: float = 0.0    # [m] final extra gap at the seam end (0 at the start)
    ramp_time: float = 20.0     # [s] heat time at which every motion reaches its final value
    ramp_blend: float = 0.1     # [1] share of ramp_time over which the rate eases in / out

    @property
    def is_still(self) -> bool:
        """True when nothing ever moves."""
        return self.start_drift == 0.0 and self.end_drift == 0.0 and self.gap_opening == 0.0

    def ramp(self, heat_time_s: float) -> float:
        """[0..1] share of the final motion reached at heat_time_s [s].

        Trapezoidal rate: the rate grows linearly over the first ramp_blend of ramp_time,
        stays constant, and falls back to 0 over the last ramp_blend; 0 for t <= 0, exactly 1
        for t >= ramp_time. Continuous with a continuous first derivative.
        """
        tau = float(heat_time_s) / self.ramp_time
        if not tau > 0.0:               # also NaN
            return 0.0
        if tau >= 1.0:
            return 1.0
        b = self.ramp_blend
        if b == 0.0:
            return tau
        v = 1.0 / (1.0 - b)             # peak rate [1 / ramp_time]
        if tau < b:
            return v * tau * tau / (2.0 * b)
        if tau <= 1.0 - b:
            return v * (tau - b / 2.0)
        return 1.0 - v * (1.0 - tau) ** 2 / (2.0 * b)

    def time_at(self, ramp: float) -> float:
        """[s] the first heat time at which ramp() reaches ramp (0..1): ramp's inverse."""
        r = min(1.0, max(0.0, float(ramp)))
        b = self.ramp_blend
        if b == 0.0:
            return r * self.ramp_time
        v = 1.0 / (1.0 - b)
        edge = v * b / 2.0                  # the ramp where the rate stops growing
        if r <= edge:
            tau = math.sqrt(2.0 * b * r / v)
        elif r <= 1.0 - edge:
            tau = r / v + b / 2.0
        else:
            tau = 1.0 - math.sqrt(max(0.0, 2.0 * b * (1.0 - r) / v))
        return tau * self.ramp_time


@dataclasses.dataclass(frozen=True)
class ArcEffects:
    """What the arc does to the image while it is on."""

    flash_fraction: float = 0.05    # [1] share of arc-on frames with an arc flash
    spatter: float = 1.0            # [1] spatter strength: streak count scale (0 = none)
    glare_radius: float = 0.006     # [m] radius around the arc that saturates
    bead_width: float = 0.005       # [m] width of the bead left behind the torch


@dataclasses.dataclass(frozen=True)
class TorchShape:
    """The torch and arm as drawn (cylinders along the forearm), and the lamp's direction."""

    nozzle_radius: float = 0.008    # [m] gas nozzle around the contact tip
    nozzle_length: float = 0.025    # [m] from the tip up the torch axis
    body_radius: float = 0.011      # [m] torch neck above the nozzle
    body_length: float = 0.110      # [m] from the tip to the end of the neck
    arm_radius: float = 0.018       # [m] forearm and upper arm links
    shadow_strength: float = 0.45   # [1] share of the light the torch's shadow takes away
    light_direction: tuple[float, float, float] = (0.35, 0.45, 0.82)  # towards the lamp, unit


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One live scenario (module docstring); ``load_scenario`` builds and checks it."""

    name: str
    description: str
    path: str                       # the file it came from ('' for a dict)
    scene: SceneSpec
    camera: Any                     # weld_perception.camera_model.CameraModel
    camera_file: str                # '' = weld_perception's default camera
    motion: PlateMotion
    arc: ArcEffects
    torch: TorchShape
    n_points: int = N_SEAM_POINTS   # ground-truth samples, start to end

    # -- geometry at rest ---------------------------------------------------------------------
    @property
    def plate_surface_z(self) -> float:
        """[m] the plate plane in base_link (the camera's, checked against the arm file's)."""
        return float(self.camera.plate_surface_z)

    def chord(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Chord frame of the seam at rest: start (2,), unit direction d, left normal n [m]
        and length L [m]."""
        return self.scene._frame()

    def _rest_edges(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(n, 2) [m] plate A's and plate B's joint edges at rest, start to end."""
        centre = self.scene.seam_polyline(n)
        if self.scene.bulge_m == 0.0:
            nrm = np.broadcast_to(self.chord()[2], centre.shape)
        else:
            tan = np.gradient(self.scene.seam_polyline(4 * n - 3), axis=0)[::4]
            tan = tan / np.linalg.norm(tan, axis=1)[:, None]
            nrm = np.column_stack([-tan[:, 1], tan[:, 0]])
        half = self.scene.gap_m / 2
        return centre + nrm * half, centre - nrm * half

    # -- motion -----------------------------------------------------------------------------
    def ramp(self, heat_time_s: float) -> float:
        """[0..1] share of the final motion at heat_time_s [s] (PlateMotion.ramp)."""
        return self.motion.ramp(heat_time_s)

    def is_moving(self, heat_time_s: float) -> bool:
        """True while the plates move (0 < t < ramp_time and some motion is not 0)."""
        return not self.motion.is_still and 0.0 < heat_time_s < self.motion.ramp_time

    def plate_transforms(self, heat_time_s: float) -> np.ndarray:
        """(2, 2, 3) rigid transforms of plate A and plate B at heat_time_s [s]: a point
        p (x, y) [m] of a plate at rest is at ``T[:, :2] @ p + T[:, 2]``."""
        r = self.ramp(heat_time_s)
        p0, _d, nrm, length = self.chord()
        m = self.motion
        out = np.zeros((2, 2, 3))
        for i, sign in enumerate((1.0, -1.0)):
            lateral = r * (m.end_drift - m.start_drift + sign * m.gap_opening / 2)
            theta = math.asin(max(-1.0, min(1.0, lateral / length)))
            c, s = math.cos(theta), math.sin(theta)
            rot = np.array([[c, -s], [s, c]])
            out[i, :, :2] = rot
            out[i, :, 2] = p0 - rot @ p0 + r * m.start_drift * nrm
        return out

    def edges_at(self, heat_time_s: float, n: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(n, 2) [m] base_link x, y of plate A's and plate B's moved joint edges, start to
        end, at heat_time_s [s]."""
        n = self.n_points if n is None else int(n)
        a, b = self._rest_edges(n)
        ta, tb = self.plate_transforms(heat_time_s)
        return a @ ta[:, :2].T + ta[:, 2], b @ tb[:, :2].T + tb[:, 2]

    def seam_at(self, heat_time_s: float, n: int | None = None) -> np.ndarray:
        """(n, 3) [m] the ground-truth seam at heat_time_s [s]: the centre line between the
        moved plate edges, base_link, from the (moved) start to the (moved) end, z = the plate
        surface. n: samples (default n_points)."""
        a, b = self.edges_at(heat_time_s, n)
        xy = (a + b) / 2
        return np.column_stack([xy, np.full(len(xy), self.plate_surface_z)])

    def gap_at(self, heat_time_s: float, n: int | None = None) -> np.ndarray:
        """(n,) [m] gap width between the moved plate edges along the seam, start to end
        (across the centre line, along its normal)."""
        a, b = self.edges_at(heat_time_s, n)
        tan = np.gradient((a + b) / 2, axis=0)
        tan /= np.linalg.norm(tan, axis=1)[:, None]
        return np.abs((a - b)[:, 0] * -tan[:, 1] + (a - b)[:, 1] * tan[:, 0])

    def lateral_offset_at(self, heat_time_s: float, n: int | None = None) -> np.ndarray:
        """(n,) [m] offset of the moved seam from the seam at rest along the chord's left
        normal (towards plate A), start to end (arc-length stations of the seam at rest)."""
        rest = self.seam_at(0.0, n)[:, :2]
        moved = self.seam_at(heat_time_s, n)[:, :2]
        return (moved - rest) @ self.chord()[2]

    def seam_px_at(self, heat_time_s: float, n: int | None = None) -> np.ndarray:
        """(n, 2) [px] the ground-truth seam in the (distorted) camera image."""
        return self.camera.project(self.seam_at(heat_time_s, n))

    def gap_px_at(self, heat_time_s: float, n: int | None = None) -> np.ndarray:
        """(n,) [px] the gap width in the image along the seam."""
        a, b = self.edges_at(heat_time_s, n)
        z = np.full((len(a), 1), self.plate_surface_z)
        pa = self.camera.project(np.hstack([a, z]))
        pb = self.camera.project(np.hstack([b, z]))
        return np.hypot(*(pa - pb).T)


# --- loading ---------------------------------------------------------------------------------

_TOP_KEYS = ('name', 'description', 'scene', 'camera', 'motion', 'arc', 'torch',
             'ground_truth_points')
#: SceneSpec fields a scenario may set, with their kind.
_SCENE_KEYS = {'base': 'str', 'layout': 'str', 'description': 'str', 'gap_m': 'float',
               'seam_start': 'pair', 'seam_end': 'pair', 'bulge_m': 'float',
               'plate_width_m': 'pair', 'rust': 'float', 'mill_scale': 'float',
               'tack_welds': 'int', 'marker_lines': 'bool', 'noise_sigma': 'float',
               'seed': 'int'}
#: SceneSpec fields of the bags that the live camera replaces, and by what.
_SCENE_REPLACED = {'flash': 'arc.flash_fraction', 'flash_fraction': 'arc.flash_fraction',
                   'spatter': 'arc.spatter', 'glare': 'arc.glare_radius (the arc glare)',
                   'fps': "camera_sim's fps parameter", 'n_frames': 'the run length',
                   't_overhang_m': 'nothing (butt joints only)', 'name': 'the top-level name'}
# key: (default, low, high, unit)
_MOTION = {'start_drift': (0.0, -MAX_DRIFT_M, MAX_DRIFT_M, 'm'),
           'end_drift': (0.0, -MAX_DRIFT_M, MAX_DRIFT_M, 'm'),
           'gap_opening': (0.0, 0.0, MAX_GAP_OPENING_M, 'm'),
           'ramp_time': (20.0, 0.1, 3600.0, 's'),
           'ramp_blend': (0.1, 0.0, 0.5, '1')}
_ARC = {'flash_fraction': (0.05, 0.0, 1.0, '1'),
        'spatter': (1.0, 0.0, 5.0, '1'),
        'glare_radius': (0.006, 0.001, 0.03, 'm'),
        'bead_width': (0.005, 0.001, 0.02, 'm')}
_TORCH = {'nozzle_radius': (0.008, 0.003, 0.03, 'm'),
          'nozzle_length': (0.025, 0.005, 0.1, 'm'),
          'body_radius': (0.011, 0.003, 0.05, 'm'),
          'body_length': (0.110, 0.02, 0.3, 'm'),
          'arm_radius': (0.018, 0.005, 0.08, 'm'),
          'shadow_strength': (0.45, 0.0, 1.0, '1')}


def scenario_dir() -> pathlib.Path:
    """weld_sim's config/scenarios folder: the source tree's, else the installed share one."""
    here = pathlib.Path(__file__).resolve().parent.parent / 'config' / 'scenarios'
    if here.is_dir():
        return here
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory('weld_sim')) / 'config' / 'scenarios'


def shipped_scenario(name: str) -> pathlib.Path:
    """The path of a shipped scenario (SHIPPED); ScenarioError naming the known ones."""
    if name not in SHIPPED:
        raise ScenarioError(f'no shipped scenario {name!r}; shipped: {list(SHIPPED)}')
    return scenario_dir() / f'{name}.yaml'


def _unknown(keys, allowed, where: str, extra: Mapping[str, str] | None = None) -> None:
    for key in keys:
        if key in allowed:
            continue
        if extra and key in extra:
            raise ScenarioError(f'{where}.{key}: not a key of a live scenario (replaced by '
                                f'{extra[key]})')
        close = difflib.get_close_matches(str(key), list(allowed), n=1, cutoff=0.6)
        hint = f' (did you mean {close[0]!r}?)' if close else ''
        raise ScenarioError(f'{where}: unknown key {key!r}{hint}; known: {list(allowed)}')


def _number(value: Any, where: str, low: float, high: float, unit: str) -> float:
    u = f' {unit}' if unit and unit != '1' else ''
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise ScenarioError(f'{where} = {value!r}: expected a finite number'
                            + (f' [{unit}]' if unit else ''))
    if not low <= value <= high:
        raise ScenarioError(f'{where} = {value!r}{u}: out of range {low}..{high}{u}')
    return float(value)


def _section(data: Mapping, key: str, where: str) -> dict:
    body = data.get(key, {})
    if body is None:
        return {}
    if not isinstance(body, dict):
        raise ScenarioError(f'{where}.{key} = {body!r}: expected a mapping of keys')
    return body


def _numbers(body: Mapping, table: Mapping, where: str) -> dict[str, float]:
    _unknown(body, table, where)
    return {key: _number(body.get(key, default), f'{where}.{key}', low, high, unit)
            for key, (default, low, high, unit) in table.items()}


def _scene(body: Mapping, name: str, where: str) -> SceneSpec:
    _unknown(body, _SCENE_KEYS, where, _SCENE_REPLACED)
    fields: dict[str, Any] = {}
    for key, value in body.items():
        kind, at = _SCENE_KEYS[key], f'{where}.{key}'
        if kind == 'str' and not isinstance(value, str):
            raise ScenarioError(f'{at} = {value!r}: expected a string')
        if kind == 'float':
            value = _number(value, at, -math.inf, math.inf, '')
        elif kind == 'int' and (isinstance(value, bool) or not isinstance(value, int)
                                or value < 0):
            raise ScenarioError(f'{at} = {value!r}: expected a whole number >= 0')
        elif kind == 'bool' and not isinstance(value, bool):
            raise ScenarioError(f'{at} = {value!r}: expected true or false')
        elif kind == 'pair':
            if not isinstance(value, (list, tuple)) or len(value) != 2:
                raise ScenarioError(f'{at} = {value!r}: expected two numbers [m]')
            value = tuple(_number(v, at, -math.inf, math.inf, 'm') for v in value)
        fields[key] = value
    base_name = fields.pop('base', None)
    if base_name is not None:
        known = [s.name for s in standard_scenes()]
        if base_name not in known:
            raise ScenarioError(f'{where}.base = {base_name!r}: not a standard scene; known: '
                                f'{known}')
        base = dataclasses.asdict(scene_by_name(base_name))
    elif 'layout' not in fields:
        raise ScenarioError(f'{where}: give a layout (one of {LIVE_LAYOUTS}) or a base scene')
    else:
        base = {}
    base.update(fields)
    base['name'] = name
    # the arc's effects are drawn by the live camera (arc block), never by the bag renderer
    base.update(flash=False, glare=False, spatter=False)
    layout = base.get('layout')
    if layout not in LIVE_LAYOUTS:
        raise ScenarioError(f'{where}.layout = {layout!r}'
                            f'{f" (of base {base_name!r})" if base_name else ""}: a live '
                            f'scenario needs a butt joint, one of {LIVE_LAYOUTS}')
    try:
        return SceneSpec(**base)
    except SceneError as exc:
        raise ScenarioError(f'{where}: {exc}') from None


def _camera(body: Mapping, where: str, folder: pathlib.Path | None):
    from weld_geometry.arm_model import load_arm
    from weld_perception.camera_model import CameraModelError, load_camera_model
    _unknown(body, ('calibration_file',), where)
    calib = body.get('calibration_file', '')
    if calib is None:
        calib = ''
    if not isinstance(calib, str):
        raise ScenarioError(f'{where}.calibration_file = {calib!r}: expected a path or \'\'')
    path = calib
    if calib and folder is not None and not os.path.isabs(calib):
        path = str(folder / calib)
    try:
        camera = load_camera_model(camera_info=path or None)
    except CameraModelError as exc:
        raise ScenarioError(f'{where}.calibration_file = {calib!r}: {exc}') from None
    try:
        load_arm().check_plate_surface_z(camera.plate_surface_z,
                                         path or "weld_perception's camera_extrinsics.yaml")
    except Exception as exc:            # the arm model's own error, naming both files
        raise ScenarioError(f'{where}.calibration_file = {calib!r}: {exc}') from None
    return camera, path


def scenario_from_dict(data: Any, source: str = '<dict>') -> Scenario:
    """A Scenario from the parsed YAML of a scenario file (checked; module docstring).

    :param source: the file name used in errors and as the relative-path folder
    :raises ScenarioError: naming source, the key and the bad value
    """
    if not isinstance(data, dict):
        raise ScenarioError(f'{source}: expected a mapping of scenario keys, found '
                            f'{type(data).__name__}' + (' (the file is empty)'
                                                        if data is None else ''))
    _unknown(data, _TOP_KEYS, source)
    name = data.get('name', pathlib.Path(source).stem)
    if not isinstance(name, str) or not name:
        raise ScenarioError(f'{source}: name = {name!r}: expected a non-empty string')
    description = data.get('description', '')
    if not isinstance(description, str):
        raise ScenarioError(f'{source}: description = {description!r}: expected a string')
    folder = pathlib.Path(source).resolve().parent if source != '<dict>' else None
    scene = _scene(_section(data, 'scene', source), name, f'{source}: scene')
    motion = PlateMotion(**_numbers(_section(data, 'motion', source), _MOTION,
                                    f'{source}: motion'))
    arc = ArcEffects(**_numbers(_section(data, 'arc', source), _ARC, f'{source}: arc'))
    torch_body = dict(_section(data, 'torch', source))
    light = torch_body.pop('light_direction', TorchShape.light_direction)
    where = f'{source}: torch.light_direction'
    if not isinstance(light, (list, tuple)) or len(light) != 3:
        raise ScenarioError(f'{where} = {light!r}: expected three numbers (x, y, z towards '
                            'the lamp, base_link)')
    light = np.array([_number(v, where, -1e6, 1e6, '') for v in light])
    norm = float(np.linalg.norm(light))
    if norm == 0.0 or light[2] / norm < 0.2:
        raise ScenarioError(f'{where} = {light.tolist()!r}: the lamp must be above the '
                            'plates (z / |v| >= 0.2)')
    torch = TorchShape(**_numbers(torch_body, _TORCH, f'{source}: torch'),
                       light_direction=tuple(float(v) for v in light / norm))
    if torch.body_length <= torch.nozzle_length:
        raise ScenarioError(f'{source}: torch.body_length = {torch.body_length!r} m must be '
                            f'longer than torch.nozzle_length = {torch.nozzle_length!r} m')
    n_points = data.get('ground_truth_points', N_SEAM_POINTS)
    if isinstance(n_points, bool) or not isinstance(n_points, int) or \
            not 2 <= n_points <= 1001:
        raise ScenarioError(f'{source}: ground_truth_points = {n_points!r}: expected a whole '
                            'number 2..1001')
    widest = scene.gap_m + motion.gap_opening
    if widest > GAP_RANGE_M[1]:
        raise ScenarioError(f'{source}: motion.gap_opening = {motion.gap_opening!r} m opens '
                            f'the gap to {widest * 1e3:.2f} mm, beyond '
                            f'{GAP_RANGE_M[1] * 1e3:.1f} mm')
    if arc.bead_width < widest:
        raise ScenarioError(f'{source}: arc.bead_width = {arc.bead_width!r} m is narrower '
                            f'than the widest gap ({widest!r} m)')
    if not motion.is_still and scene.tack_welds:
        raise ScenarioError(f'{source}: scene.tack_welds = {scene.tack_welds!r}: the live '
                            'camera does not move tack welds with the plates; a scenario '
                            'whose plates move needs tack_welds: 0')
    camera, camera_file = _camera(_section(data, 'camera', source), f'{source}: camera',
                                  folder)
    scenario = Scenario(name=name, description=description,
                        path=source if source != '<dict>' else '', scene=scene, camera=camera,
                        camera_file=camera_file, motion=motion, arc=arc, torch=torch,
                        n_points=n_points)
    m = IMAGE_MARGIN_PX
    for t, when in ((0.0, 'at rest'), (motion.ramp_time, 'after the motion')):
        px = scenario.seam_px_at(t)
        inside = ((px[:, 0] >= m) & (px[:, 0] <= camera.width - 1 - m)
                  & (px[:, 1] >= m) & (px[:, 1] <= camera.height - 1 - m))
        if not np.all(inside):
            p = px[np.argmin(inside)]
            raise ScenarioError(f'{source}: the seam {when} reaches pixel ({p[0]:.1f}, '
                                f'{p[1]:.1f}), outside the {camera.width}x{camera.height} '
                                f'image (margin {m} px): check scene.seam_start / seam_end '
                                'and motion')
    return scenario


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and check a scenario file (module docstring).

    :raises ScenarioError: the file is missing, not YAML, or a key has a bad value (named)
    """
    path = pathlib.Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f'scenario file {path}: cannot be read ({exc.strerror or exc})') \
            from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f'scenario file {path} is not valid YAML: {exc}') from None
    return scenario_from_dict(data, str(path))
