"""The arm description: one YAML file (config/arm.yaml) that every package of the stack reads.

Pure Python (no rclpy). ``load_arm()`` validates every value and raises ArmFileError naming the
key and the bad value, so a typo in the file never reaches the servos. The servo position
mapping lives here too, once for every package (driver, simulator, metrics):
``ticks = zero_offset_ticks + direction * q / rad_per_tick`` (``JointSpec.to_ticks``,
``ArmModel.to_ticks``). The forward kinematics of this model are in ``forward_kinematics``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import pathlib
from typing import Any, Sequence

import numpy as np
import yaml

from weld_geometry.errors import ArmFileError

#: Name of the environment variable that overrides the default arm file.
ARM_FILE_ENV = 'WELD_ARM_FILE'


@dataclasses.dataclass(frozen=True)
class JointSpec:
    """One joint of the arm and the Dynamixel servo that drives it."""

    name: str
    servo_id: int
    zero_offset_ticks: int        # [ticks] servo reading at theta = 0
    direction: int                # +1 or -1
    min_position: float           # [rad]
    max_position: float           # [rad]
    max_velocity: float           # [rad/s]
    max_acceleration: float       # [rad/s^2]
    ticks_per_revolution: int = 4096  # [ticks] servo resolution (one turn)

    @property
    def rad_per_tick(self) -> float:
        """[rad] one servo position step."""
        return 2.0 * math.pi / self.ticks_per_revolution

    def to_ticks(self, q: float) -> int:
        """Servo goal position [ticks], rounded to the nearest, for a joint angle q [rad]."""
        return int(round(self.zero_offset_ticks + self.direction * q / self.rad_per_tick))

    def to_rad(self, ticks: int) -> float:
        """Joint angle [rad] of a servo position [ticks]."""
        return (ticks - self.zero_offset_ticks) * self.direction * self.rad_per_tick

    def tick_limits(self) -> tuple[int, int]:
        """(min, max) position [ticks] matching the joint limits, clipped to one turn."""
        a, b = self.to_ticks(self.min_position), self.to_ticks(self.max_position)
        lo, hi = min(a, b), max(a, b)
        return max(0, lo), min(self.ticks_per_revolution - 1, hi)


@dataclasses.dataclass(frozen=True)
class ArmModel:
    """The 3-DOF weld arm: DH parameters, joints, home pose, torch and workspace."""

    name: str
    d1: float                     # [m] base_link to shoulder axis
    a2: float                     # [m] upper arm
    a3: float                     # [m] forearm to contact tip
    servo_model: str
    ticks_per_revolution: int
    joints: tuple[JointSpec, ...]
    home_position: np.ndarray     # [rad] shape (3,)
    elbow: str                    # 'up' or 'down'
    contact_tip_to_work: float    # [m]
    plate_surface_z: float        # [m]
    workspace_x: tuple[float, float]  # [m]
    workspace_y: tuple[float, float]  # [m]
    source: str = ''              # the file it was read from

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def lower_limits(self) -> np.ndarray:
        """[rad] shape (3,)."""
        return np.array([j.min_position for j in self.joints])

    @property
    def upper_limits(self) -> np.ndarray:
        """[rad] shape (3,)."""
        return np.array([j.max_position for j in self.joints])

    @property
    def max_velocities(self) -> np.ndarray:
        """[rad/s] shape (3,)."""
        return np.array([j.max_velocity for j in self.joints])

    @property
    def max_accelerations(self) -> np.ndarray:
        """[rad/s^2] shape (3,)."""
        return np.array([j.max_acceleration for j in self.joints])

    @property
    def torch_z(self) -> float:
        """[m] height of the contact tip in base_link while welding."""
        return self.plate_surface_z + self.contact_tip_to_work

    @property
    def rad_per_tick(self) -> float:
        """[rad] one servo position step."""
        return 2.0 * math.pi / self.ticks_per_revolution

    def to_ticks(self, q: np.ndarray) -> np.ndarray:
        """Servo positions [ticks] (..., 3), rounded to whole ticks (float), of q (..., 3) [rad].

        Vectorised ``JointSpec.to_ticks`` of every joint; not clipped to the tick limits.
        """
        offset = np.array([j.zero_offset_ticks for j in self.joints], dtype=float)
        direction = np.array([j.direction for j in self.joints], dtype=float)
        return np.rint(offset + direction * np.asarray(q, dtype=float) / self.rad_per_tick)

    def from_ticks(self, ticks: np.ndarray) -> np.ndarray:
        """Joint angles [rad] (..., 3) of servo positions [ticks] (..., 3)."""
        offset = np.array([j.zero_offset_ticks for j in self.joints], dtype=float)
        direction = np.array([j.direction for j in self.joints], dtype=float)
        return (np.asarray(ticks, dtype=float) - offset) * direction * self.rad_per_tick

    def check_plate_surface_z(self, value: float, source: str) -> None:
        """Refuse another file's plate height unless it is this arm file's.

        The arm file owns ``plate_surface_z`` (the plate top in base_link); a camera
        calibration also states the plane it saw, and the two must agree to 1 um.
        :raises ArmFileError: naming both files and both values
        """
        if not (isinstance(value, (int, float)) and math.isfinite(value)
                and abs(value - self.plate_surface_z) <= 1e-6):
            raise ArmFileError(f'{source}: plate_surface_z = {value!r} m does not match the arm '
                               f'file {self.source or "<arm>"} ({self.plate_surface_z} m), '
                               'which owns it; recalibrate, or correct one of the two')

    def geometry(self) -> dict[str, float]:
        """The values a kinematic model (e.g. a trained ANFIS) depends on."""
        return {'d1': self.d1, 'a2': self.a2, 'a3': self.a3, 'elbow': self.elbow}

    def geometry_hash(self) -> str:
        """A short fingerprint of geometry(), to refuse models trained for another arm."""
        text = json.dumps(self.geometry(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def default_arm_file() -> pathlib.Path:
    """The arm file in use: $WELD_ARM_FILE, else the installed or source config/arm.yaml."""
    env = os.environ.get(ARM_FILE_ENV)
    if env:
        return pathlib.Path(env)
    here = pathlib.Path(__file__).resolve().parent
    candidates = [here.parent / 'config' / 'arm.yaml']
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(pathlib.Path(get_package_share_directory('weld_geometry'))
                          / 'config' / 'arm.yaml')
    except (ImportError, LookupError, ValueError):
        pass
    for path in candidates:
        if path.is_file():
            return path
    return candidates[0]


def _number(data: dict, key: str, where: str, low: float = -math.inf,
            high: float = math.inf) -> float:
    if key not in data:
        raise ArmFileError(f'{where}: missing {key!r}')
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ArmFileError(f'{where}.{key} = {value!r}: expected a finite number')
    if not low <= value <= high:
        raise ArmFileError(f'{where}.{key} = {value!r}: must be in [{low}, {high}]')
    return float(value)


def _integer(data: dict, key: str, where: str, low: int, high: int) -> int:
    value = _number(data, key, where, low, high)
    if value != int(value):
        raise ArmFileError(f'{where}.{key} = {data[key]!r}: expected a whole number')
    return int(value)


def _pair(data: dict, key: str, where: str) -> tuple[float, float]:
    value = data.get(key)
    if (not isinstance(value, Sequence) or len(value) != 2
            or not all(isinstance(v, (int, float)) for v in value) or value[0] >= value[1]):
        raise ArmFileError(f'{where}.{key} = {value!r}: expected [low, high] with low < high')
    return float(value[0]), float(value[1])


def arm_from_dict(data: Any, source: str = '<dict>') -> ArmModel:
    """Build and validate an ArmModel from the parsed arm file.

    :param data: the mapping read from arm.yaml
    :param source: where it came from, for error messages
    :raises ArmFileError: naming the key and value that is wrong
    """
    if not isinstance(data, dict):
        raise ArmFileError(f'{source}: expected a mapping at the top level, got {type(data)}')
    dh = data.get('dh')
    if not isinstance(dh, dict):
        raise ArmFileError(f'{source}: missing the dh: section')
    d1 = _number(dh, 'd1', 'dh', 0.0, 2.0)
    a2 = _number(dh, 'a2', 'dh', 1e-3, 2.0)
    a3 = _number(dh, 'a3', 'dh', 1e-3, 2.0)
    ticks = _integer(data, 'ticks_per_revolution', source, 16, 1 << 20)
    raw_joints = data.get('joints')
    if not isinstance(raw_joints, list) or len(raw_joints) != 3:
        raise ArmFileError(f'{source}: joints must list exactly 3 joints (base_yaw, shoulder, '
                           f'elbow), got {raw_joints!r}')
    joints = []
    for i, j in enumerate(raw_joints):
        where = f'joints[{i}]'
        if not isinstance(j, dict) or not isinstance(j.get('name'), str):
            raise ArmFileError(f'{where}: expected a mapping with a name')
        direction = _integer(j, 'direction', where, -1, 1)
        if direction == 0:
            raise ArmFileError(f'{where}.direction = 0: must be +1 or -1')
        spec = JointSpec(
            name=j['name'],
            servo_id=_integer(j, 'servo_id', where, 0, 252),
            zero_offset_ticks=_integer(j, 'zero_offset_ticks', where, 0, ticks - 1),
            direction=direction,
            min_position=_number(j, 'min_position', where, -math.pi, math.pi),
            max_position=_number(j, 'max_position', where, -math.pi, math.pi),
            max_velocity=_number(j, 'max_velocity', where, 1e-3, 50.0),
            max_acceleration=_number(j, 'max_acceleration', where, 1e-3, 1000.0),
            ticks_per_revolution=ticks,
        )
        if spec.min_position >= spec.max_position:
            raise ArmFileError(f'{where}: min_position {spec.min_position} must be below '
                               f'max_position {spec.max_position}')
        joints.append(spec)
    if len({j.servo_id for j in joints}) != 3:
        raise ArmFileError(f'{source}: servo ids {[j.servo_id for j in joints]} must differ')
    home = data.get('home_position')
    if not isinstance(home, list) or len(home) != 3:
        raise ArmFileError(f'{source}: home_position = {home!r}: expected 3 angles [rad]')
    home_q = np.array([float(v) for v in home])
    for i, (q, j) in enumerate(zip(home_q, joints)):
        if not j.min_position <= q <= j.max_position:
            raise ArmFileError(f'home_position[{i}] = {q}: outside {j.name} limits '
                               f'[{j.min_position}, {j.max_position}]')
    elbow = data.get('elbow', 'up')
    if elbow not in ('up', 'down'):
        raise ArmFileError(f"{source}: elbow = {elbow!r}: expected 'up' or 'down'")
    torch = data.get('torch') or {}
    workspace = data.get('workspace') or {}
    return ArmModel(
        name=str(data.get('name', 'arm')),
        d1=d1, a2=a2, a3=a3,
        servo_model=str(data.get('servo_model', 'XM430-W350')),
        ticks_per_revolution=ticks,
        joints=tuple(joints),
        home_position=home_q,
        elbow=elbow,
        contact_tip_to_work=_number(torch, 'contact_tip_to_work', 'torch', 0.0, 0.1),
        plate_surface_z=_number(data, 'plate_surface_z', source, -1.0, 1.0),
        workspace_x=_pair(workspace, 'x', 'workspace'),
        workspace_y=_pair(workspace, 'y', 'workspace'),
        source=source,
    )


def load_arm(path: str | os.PathLike | None = None) -> ArmModel:
    """Read and validate the arm file.

    :param path: the YAML file; None for default_arm_file()
    :raises ArmFileError: when the file is missing, not YAML, or has a bad value
    """
    path = pathlib.Path(path) if path is not None else default_arm_file()
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ArmFileError(f'cannot read arm file {path}: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        raise ArmFileError(f'arm file {path} is not valid YAML: {exc}') from exc
    return arm_from_dict(data, str(path))
