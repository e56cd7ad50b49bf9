"""ANFIS inverse kinematics of the weld arm: training data, the model file, and the solver.

Pure Python (no rclpy).

- One ANFIS per joint (weld_anfis.anfis), inputs the Cartesian target (x, y, z) [m] in
  base_link, used directly as the paper does: each ANFIS maps the trained volume affinely onto
  [-1, 1] and nothing else is done to the inputs, so the joint angles really come out of the
  fuzzy models (no closed form anywhere in the prediction path).
- Training data are forward-kinematics pairs (FK(q), q) of ONE elbow branch (arm.elbow): the
  joint samples q are placed so that FK(q) falls on a regular grid over the working volume (the
  plate area under the camera, arm.workspace_x/y, at torch height arm.torch_z, with a margin),
  and checking data on seeded random points of the same volume.
- The model file is JSON: a format name and version, the arm geometry (arm.geometry() and
  arm.geometry_hash()) it was trained for, the trained volume, the three ANFIS and the training
  history. Loading it for another geometry raises ModelFileError saying what differs.
- AnfisIK.solve: ANFIS joint angles, then refine_steps damped-least-squares Jacobian steps
  (weld_kinematics.kinematics.refine_dls; 0 = the paper's pure ANFIS), the position error
  |FK(q) - target| of each point, and a reason with coordinates for each refused point (outside
  the trained volume, out of reach, outside the joint limits).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import time
from typing import Callable, Sequence

import numpy as np

from weld_anfis import anfis
from weld_anfis.errors import ModelFileError, TrainingError
from weld_geometry.arm_model import ArmModel
from weld_geometry.forward_kinematics import (elbow_height, forward_position, reach_margin,
                                              within_limits)
from weld_geometry.polyline import as_polyline, resample_by_spacing
from weld_kinematics.kinematics import inverse_position, refine_dls

FORMAT = 'weld_anfis/ik_model'
FORMAT_VERSION = 1
#: Why AnfisIK refuses a point (IKSolution.kind).
NOT_FINITE = 'not a finite position'
OUTSIDE_VOLUME = 'outside the trained volume'
OUT_OF_REACH = 'out of reach of the arm'
OUTSIDE_LIMITS = 'outside the joint limits'
ELBOW_LOW = 'elbow below the plate surface'
MAX_ERROR = 'position error above max_position_error'
REFUSALS = (NOT_FINITE, OUTSIDE_VOLUME, OUT_OF_REACH, OUTSIDE_LIMITS, ELBOW_LOW)
#: Points this far [m] outside the trained volume still count as inside (rounding of inputs).
VOLUME_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Settings of weld-anfis-train; the defaults train the committed model."""

    n_mfs: tuple[int, int, int] = (8, 8, 2)      # MFs on x, y, z
    mf_type: str = 'gauss'                       # 'gauss' or 'gbell'
    width_factor: float = 2.0                    # MF width / centre spacing
    init: str = 'grid'                           # 'grid' (genfis1) or 'cluster' (genfis2)
    cluster_radius: float = 0.3                  # r_a of subtractive clustering [0..1]
    grid: tuple[int, int, int] = (41, 41, 5)     # training grid points on x, y, z
    n_check: int = 3000                          # random checking points
    margin_xy: float = 0.01                      # [m] beyond the workspace in x and y
    margin_z: float = 0.005                      # [m] above and below the torch height
    epochs: int = 6
    step_size: float = 0.01                      # initial premise step [normalised units]
    step_increase: float = 1.1
    step_decrease: float = 0.9
    ridge: float = 0.0                           # relative ridge of the consequent LSQ
    seed: int = 0

    def __post_init__(self):
        if len(self.n_mfs) != 3 or min(self.n_mfs) < 1:
            raise TrainingError(f'n_mfs = {self.n_mfs}: expected three counts >= 1 (x, y, z)')
        if len(self.grid) != 3 or min(self.grid) < 2:
            raise TrainingError(f'grid = {self.grid}: expected three counts >= 2 (x, y, z)')
        if self.init not in ('grid', 'cluster'):
            raise TrainingError(f"init = {self.init!r}: expected 'grid' or 'cluster'")
        if self.mf_type not in anfis.MF_TYPES:
            raise TrainingError(f'mf_type = {self.mf_type!r}: expected one of {anfis.MF_TYPES}')
        if self.margin_xy < 0 or self.margin_z < 0:
            raise TrainingError(f'margins ({self.margin_xy}, {self.margin_z}) m must be >= 0')
        if self.epochs < 1 or self.n_check < 1:
            raise TrainingError(f'epochs = {self.epochs}, n_check = {self.n_check}: need >= 1')

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}


@dataclasses.dataclass(frozen=True)
class Volume:
    """An axis-aligned box in base_link [m]: the volume a model was trained over."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    @classmethod
    def from_arm(cls, arm: ArmModel, margin_xy: float = 0.0, margin_z: float = 0.0) -> 'Volume':
        """The workspace under the camera at torch height, grown by the margins [m]."""
        return cls((arm.workspace_x[0] - margin_xy, arm.workspace_y[0] - margin_xy,
                    arm.torch_z - margin_z),
                   (arm.workspace_x[1] + margin_xy, arm.workspace_y[1] + margin_xy,
                    arm.torch_z + margin_z))

    def contains(self, p: np.ndarray, tol: float = VOLUME_TOLERANCE) -> np.ndarray:
        """True where points p (N, 3) [m] lie inside the box (within tol [m]), shape (N,)."""
        p = np.asarray(p, dtype=float)
        return np.all((p >= np.asarray(self.low) - tol) & (p <= np.asarray(self.high) + tol),
                      axis=-1)

    def describe(self) -> str:
        return ('x {:.4f}..{:.4f}, y {:.4f}..{:.4f}, z {:.4f}..{:.4f} m'
                .format(*[v for pair in zip(self.low, self.high) for v in pair]))


def reference_joints(arm: ArmModel, p: np.ndarray) -> np.ndarray:
    """Joint angles (N, 3) [rad] of arm.elbow for targets p (N, 3) [m]; the training labels.

    :raises TrainingError: naming the first point that is unreachable, singular, outside the
        joint limits or puts the elbow below the plates: the volume does not suit this arm
    """
    result = inverse_position(arm, p, elbow=arm.elbow)
    if not result.all_ok:
        raise TrainingError(f'the training volume is not all reachable on the elbow-{arm.elbow} '
                            f'branch: {result.first_failure()}')
    return result.q


def training_data(arm: ArmModel, volume: Volume, grid: Sequence[int]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Forward-kinematics pairs on a regular grid of the volume: (p (N, 3) [m], q (N, 3) [rad]).

    The joint angles of the grid points are placed on the arm's elbow branch and the inputs
    recomputed as FK(q), so every pair is exactly one forward-kinematics evaluation.
    """
    axes = [np.linspace(volume.low[i], volume.high[i], int(grid[i])) for i in range(3)]
    p = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, 3)
    q = reference_joints(arm, p)
    return forward_position(arm, q), q


def random_data(arm: ArmModel, volume: Volume, n: int, seed: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Forward-kinematics pairs at n seeded uniform random points of the volume."""
    rng = np.random.default_rng(seed)
    low, high = np.asarray(volume.low), np.asarray(volume.high)
    p = low + (high - low) * rng.random((int(n), 3))
    q = reference_joints(arm, p)
    return forward_position(arm, q), q


@dataclasses.dataclass
class IKModel:
    """Three trained ANFIS (one per joint) and what they were trained for."""

    arm_name: str
    geometry: dict
    geometry_hash: str
    volume: Volume
    joint_names: list[str]
    joints: list[anfis.Anfis]
    training: dict = dataclasses.field(default_factory=dict)

    def predict(self, p: np.ndarray) -> np.ndarray:
        """Joint angles (N, 3) [rad] from the ANFIS alone, for targets p (N, 3) [m]."""
        p = np.atleast_2d(np.asarray(p, dtype=float))
        return np.stack([model.predict(p) for model in self.joints], axis=-1)

    def check_arm(self, arm: ArmModel, source: str = 'the model') -> None:
        """Raise ModelFileError when arm is not the geometry this model was trained for."""
        if arm.geometry_hash() != self.geometry_hash:
            differ = ', '.join(f'{k}: model {self.geometry.get(k)!r} vs arm {v!r}'
                               for k, v in arm.geometry().items()
                               if self.geometry.get(k) != v)
            raise ModelFileError(
                f'{source} was trained for arm {self.arm_name!r} geometry {self.geometry} '
                f'(hash {self.geometry_hash}), but the arm file {arm.source or arm.name!r} has '
                f'geometry hash {arm.geometry_hash()} ({differ or "different values"}); '
                f'retrain it with: weld-anfis-train --arm-file {arm.source or "<arm.yaml>"}')

    def to_dict(self) -> dict:
        return {
            'format': FORMAT,
            'format_version': FORMAT_VERSION,
            'arm': {'name': self.arm_name, 'geometry': self.geometry,
                    'geometry_hash': self.geometry_hash},
            'features': 'x, y, z in base_link [m], each mapped affinely onto [-1, 1] over volume',
            'volume': {'low': list(self.volume.low), 'high': list(self.volume.high)},
            'joint_names': list(self.joint_names),
            'joints': [model.to_dict() for model in self.joints],
            'training': self.training,
        }

    def save(self, path: str | os.PathLike) -> pathlib.Path:
        """Write the model file (JSON, floats exact); returns the path."""
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1) + '\n')
        return path

    @classmethod
    def from_dict(cls, data: dict, source: str = '<dict>') -> 'IKModel':
        if not isinstance(data, dict) or data.get('format') != FORMAT:
            raise ModelFileError(f'{source} is not a weld_anfis IK model (format '
                                 f'{data.get("format") if isinstance(data, dict) else None!r}, '
                                 f'expected {FORMAT!r})')
        version = data.get('format_version')
        if version != FORMAT_VERSION:
            raise ModelFileError(f'{source} has format_version {version!r}; this weld_anfis '
                                 f'reads version {FORMAT_VERSION}: retrain with weld-anfis-train')
        try:
            arm = data['arm']
            joints = [anfis.Anfis.from_dict(j) for j in data['joints']]
            model = cls(arm_name=arm['name'], geometry=arm['geometry'],
                        geometry_hash=arm['geometry_hash'],
                        volume=Volume(tuple(data['volume']['low']),
                                      tuple(data['volume']['high'])),
                        joint_names=list(data['joint_names']), joints=joints,
                        training=data.get('training', {}))
        except (KeyError, TypeError, ValueError, anfis.AnfisError) as exc:
            raise ModelFileError(f'{source} is damaged: {exc!r}') from None
        if len(model.joints) != 3 or any(j.n_inputs != 3 for j in model.joints):
            raise ModelFileError(f'{source}: expected 3 joint models of 3 inputs each')
        return model

    @classmethod
    def load(cls, path: str | os.PathLike, arm: ArmModel | None = None) -> 'IKModel':
        """Read a model file; with arm, refuse it unless it was trained for arm's geometry.

        :raises ModelFileError: unreadable, not JSON, another format version, or another arm
        """
        path = pathlib.Path(path)
        try:
            data = json.loads(path.read_text())
        except OSError as exc:
            raise ModelFileError(f'cannot read model file {path}: {exc.strerror}') from None
        except json.JSONDecodeError as exc:
            raise ModelFileError(f'model file {path} is not JSON: {exc}') from None
        model = cls.from_dict(data, str(path))
        if arm is not None:
            model.check_arm(arm, f'model file {path}')
        return model


def default_model_file() -> pathlib.Path:
    """The committed default model: installed share/weld_anfis/models, else the source tree."""
    name = 'weld_arm_3dof.anfis.json'
    here = pathlib.Path(__file__).resolve().parent
    candidates = [here.parent / 'models' / name]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.insert(0, pathlib.Path(get_package_share_directory('weld_anfis'))
                          / 'models' / name)
    except (ImportError, LookupError, ValueError):
        pass
    for path in candidates:
        if path.is_file():
            return path
    return candidates[-1]


def train_ik_model(arm: ArmModel, config: TrainConfig = TrainConfig(),
                   on_epoch: Callable[[int, int, float, float | None], None] | None = None
                   ) -> IKModel:
    """Train one ANFIS per joint on forward-kinematics data of arm over its working volume.

    :param on_epoch: called as on_epoch(joint, epoch, train_rmse [rad], check_rmse [rad])
    :return: the model; model.training holds the settings and the per-epoch history
    """
    volume = Volume.from_arm(arm, config.margin_xy, config.margin_z)
    p_train, q_train = training_data(arm, volume, config.grid)
    p_check, q_check = random_data(arm, volume, config.n_check, config.seed)
    start = time.perf_counter()
    joints, history = [], []
    for j in range(3):
        if config.init == 'grid':
            init = anfis.grid_partition(volume.low, volume.high, config.n_mfs, config.mf_type,
                                        config.width_factor)
        else:
            init = anfis.cluster_init(p_train, q_train[:, j], config.cluster_radius,
                                      config.mf_type, volume.low, volume.high,
                                      seed=config.seed)

        def report(epoch, e_train, e_check, j=j):
            if on_epoch is not None:
                on_epoch(j, epoch, e_train, e_check)
        result = anfis.train(init, p_train, q_train[:, j], config.epochs, p_check,
                             q_check[:, j], config.step_size, config.step_increase,
                             config.step_decrease, config.ridge, on_epoch=report)
        joints.append(result.model)
        history.append({'joint': arm.joint_names[j], 'train_rmse_rad': result.train_rmse,
                        'check_rmse_rad': result.check_rmse, 'step_size': result.step_sizes,
                        'best_epoch': result.best_epoch})
    train_s = time.perf_counter() - start
    return IKModel(arm_name=arm.name, geometry=arm.geometry(),
                   geometry_hash=arm.geometry_hash(), volume=volume,
                   joint_names=arm.joint_names, joints=joints,
                   training={'config': config.to_dict(), 'n_train': int(p_train.shape[0]),
                             'n_check': int(p_check.shape[0]), 'train_s': round(train_s, 3),
                             'history': history})


@dataclasses.dataclass
class IKSolution:
    """What AnfisIK.solve found for each target.

    q: (N, 3) [rad]; position_error: (N,) |FK(q) - target| [m]; success: (N,) bool;
    reason: per point '' or why it was refused (with its coordinates); solver: e.g.
    'anfis+dls(2)'; kind: per point '' or which of REFUSALS it was.
    """

    q: np.ndarray
    position_error: np.ndarray
    success: np.ndarray
    reason: list[str]
    solver: str
    kind: list[str] = dataclasses.field(default_factory=list)   # per point: one of REFUSALS

    @property
    def all_ok(self) -> bool:
        return bool(np.all(self.success))

    def first_failure(self) -> str:
        return next((r for r in self.reason if r), '')

    def first_failure_kind(self) -> str:
        return next((k for k in self.kind if k), '')


class AnfisIK:
    """Inverse kinematics by the trained ANFIS, optionally refined by DLS Jacobian steps."""

    def __init__(self, model: IKModel, arm: ArmModel):
        """:raises ModelFileError: when model was trained for another arm geometry"""
        model.check_arm(arm)
        self.model = model
        self.arm = arm

    @staticmethod
    def solver_name(refine_steps: int) -> str:
        return 'anfis' if refine_steps == 0 else f'anfis+dls({refine_steps})'

    def solve(self, targets: np.ndarray, refine_steps: int = 2) -> IKSolution:
        """Joint angles for tool0 targets (N, 3) [m] in base_link.

        :param refine_steps: damped-least-squares steps after the ANFIS (0 = ANFIS alone)
        :return: IKSolution; a point outside the trained volume, out of reach or whose angles
            fall outside the joint limits is refused (success False, reason with coordinates)
        """
        if refine_steps < 0:
            raise ValueError(f'refine_steps = {refine_steps}: must be >= 0')
        p = np.atleast_2d(np.asarray(targets, dtype=float))
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f'targets of shape {p.shape}: expected (N, 3) [m]')
        finite = np.all(np.isfinite(p), axis=1)
        p_safe = np.where(finite[:, None], p, np.asarray(self.model.volume.low))
        inside = finite & self.model.volume.contains(p_safe)
        reachable = reach_margin(self.arm, p_safe) > 0
        q = self.model.predict(p_safe)
        q = refine_dls(self.arm, q, p_safe, refine_steps)
        err = np.linalg.norm(forward_position(self.arm, q) - p_safe, axis=1)
        in_limits = within_limits(self.arm, q)
        clear = elbow_height(self.arm, q) > self.arm.plate_surface_z
        success = inside & reachable & in_limits & clear
        reasons, kinds = [''] * p.shape[0], [''] * p.shape[0]
        for i in np.flatnonzero(~success):
            where = f'point {i} ({p[i, 0]:.4f}, {p[i, 1]:.4f}, {p[i, 2]:.4f}) m'
            if not finite[i]:
                kinds[i], detail = NOT_FINITE, ''
            elif not inside[i]:
                kinds[i], detail = OUTSIDE_VOLUME, f' ({self.model.volume.describe()})'
            elif not reachable[i]:
                kinds[i], detail = OUT_OF_REACH, ''
            elif not in_limits[i]:
                kinds[i], detail = OUTSIDE_LIMITS, f' (q = {np.round(q[i], 4).tolist()} rad)'
            else:
                kinds[i], detail = ELBOW_LOW, ''
            reasons[i] = f'{where}: {kinds[i]}{detail}'
        err = np.where(finite, err, math.nan)
        return IKSolution(q=q, position_error=err, success=success, reason=reasons,
                          solver=self.solver_name(refine_steps), kind=kinds)


@dataclasses.dataclass
class SeamSolution:
    """A seam solved for the torch: targets (M, 3) [m], q (M, 3) [rad], position_error (M,)
    [m]; ok False with reason (naming the first bad point and its coordinates) when refused.
    category names the kind of refusal ('' when ok) so that callers can log each kind once."""

    targets: np.ndarray
    q: np.ndarray
    position_error: np.ndarray
    solver: str
    ok: bool
    reason: str = ''
    category: str = ''


def solve_seam(ik: AnfisIK, seam_points: np.ndarray, point_spacing: float,
               refine_steps: int, max_position_error: float) -> SeamSolution:
    """Resample a seam on the plate, raise it to the torch and solve every point.

    :param seam_points: (N, 3) seam centreline on the plate surface [m] in base_link, start to
        end
    :param point_spacing: [m] between the solved points (the points between detections)
    :param refine_steps: DLS steps after the ANFIS (0 = ANFIS alone)
    :param max_position_error: [m] refuse the seam when any point's |FK(q) - target| exceeds it
    :return: SeamSolution; refused (ok False) when any point is outside the trained volume, the
        reach or the joint limits, or its error exceeds max_position_error
    :raises GeometryError: (a ValueError) for a bad spacing, no points or a non-finite point
    """
    targets = resample_by_spacing(as_polyline(seam_points, dim=3, name='seam'), point_spacing)
    targets[:, 2] += ik.arm.contact_tip_to_work
    sol = ik.solve(targets, refine_steps)
    if not sol.all_ok:
        bad = int(np.count_nonzero(~sol.success))
        first, category = sol.first_failure(), sol.first_failure_kind()
        return SeamSolution(targets, sol.q, sol.position_error, sol.solver, False,
                            f'{bad} of {targets.shape[0]} torch targets refused (seam z + CTWD '
                            f'{ik.arm.contact_tip_to_work} m); first: {first}', category)
    worst = int(np.argmax(sol.position_error))
    if sol.position_error[worst] > max_position_error:
        t = targets[worst]
        return SeamSolution(targets, sol.q, sol.position_error, sol.solver, False,
                            f'point {worst} ({t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}) m: position '
                            f'error {sol.position_error[worst]:.3e} m exceeds '
                            f'max_position_error {max_position_error:.3e} m ({sol.solver})',
                            MAX_ERROR)
    return SeamSolution(targets, sol.q, sol.position_error, sol.solver, True)
