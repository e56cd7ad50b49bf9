"""The calibrated camera: intrinsics (camera_info YAML), pose over base_link, the plate plane.

Pure numpy/OpenCV, no rclpy. Maps base_link points to pixels (with lens distortion) and pixels
back onto the plate plane in base_link. The renderer of the bag scenes and the seam detector
both use this, so ground truth and detections agree on one camera.

The calibration file: ONE YAML that is a ROS camera_info file (image_width, image_height,
camera_name, camera_matrix, distortion_model, distortion_coefficients, rectification_matrix,
projection_matrix) with one more mapping, ``extrinsics``, in the layout of
config/camera_extrinsics.yaml (parent_frame, child_frame, translation [m], rotation row-major
base_link <- camera_optical_frame, plate_surface_z [m]). ROS tools that read camera_info ignore
the extra key. ``load_calibration`` reads it, ``save_calibration`` writes it;
``load_camera_model`` still reads the two separate config files.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import cv2
import numpy as np
import yaml


from weld_perception.errors import PerceptionError


class CameraModelError(PerceptionError):
    """A calibration file is missing or has a bad value (named in the text)."""


CONFIG_DIR = pathlib.Path(__file__).resolve().parent.parent / 'config'


def config_dir() -> pathlib.Path:
    """weld_perception's config folder: the source tree's, else the installed share folder."""
    if CONFIG_DIR.is_dir():
        return CONFIG_DIR
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory('weld_perception')) / 'config'


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """Pinhole camera with plumb_bob distortion, fixed over the plate plane."""

    width: int                    # [px]
    height: int                   # [px]
    camera_matrix: np.ndarray     # K, (3, 3) [px]
    distortion: np.ndarray        # plumb_bob k1 k2 p1 p2 k3, (5,)
    rotation: np.ndarray          # base_link <- camera_optical_frame, (3, 3)
    translation: np.ndarray       # optical centre in base_link, (3,) [m]
    plate_surface_z: float        # [m]
    camera_name: str = 'camera'

    @property
    def fx(self) -> float:
        return float(self.camera_matrix[0, 0])

    def metres_per_pixel(self) -> float:
        """[m/px] on the plate plane at the image centre."""
        return (self.translation[2] - self.plate_surface_z) / self.fx

    def project(self, points_base: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) [px] of base_link points (N, 3) [m], lens distortion applied."""
        pts = np.asarray(points_base, dtype=float).reshape(-1, 3)
        cam = (pts - self.translation) @ self.rotation        # base -> optical: R^T (p - t)
        rvec = np.zeros(3)
        tvec = np.zeros(3)
        px, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), rvec, tvec, self.camera_matrix,
                                  self.distortion)
        return px.reshape(-1, 2)

    def pixel_to_plate(self, pixels: np.ndarray, z: float | None = None) -> np.ndarray:
        """base_link points (N, 3) [m] where the rays of pixels (N, 2) [px] meet the plane z.

        :param z: plane height in base_link [m]; None for the plate surface
        """
        z = self.plate_surface_z if z is None else z
        px = np.asarray(pixels, dtype=float).reshape(-1, 1, 2)
        norm = cv2.undistortPointsIter(px, self.camera_matrix, self.distortion, None, None,
                                       (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
                                        40, 1e-12)).reshape(-1, 2)
        rays = np.column_stack([norm, np.ones(len(norm))]) @ self.rotation.T
        scale = (z - self.translation[2]) / rays[:, 2]
        return self.translation + rays * scale[:, None]

    def camera_info_dict(self) -> dict:
        """The intrinsics in the ROS camera_info YAML layout."""
        k = self.camera_matrix
        p = np.hstack([k, np.zeros((3, 1))])
        return {
            'image_width': self.width, 'image_height': self.height,
            'camera_name': self.camera_name,
            'camera_matrix': {'rows': 3, 'cols': 3, 'data': k.ravel().tolist()},
            'distortion_model': 'plumb_bob',
            'distortion_coefficients': {'rows': 1, 'cols': 5,
                                        'data': self.distortion.ravel().tolist()},
            'rectification_matrix': {'rows': 3, 'cols': 3, 'data': np.eye(3).ravel().tolist()},
            'projection_matrix': {'rows': 3, 'cols': 4, 'data': p.ravel().tolist()},
        }


def _matrix(data: dict, key: str, rows: int, cols: int, source: str) -> np.ndarray:
    try:
        block = data[key]
        values = np.array(block['data'], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise CameraModelError(f'{source}: {key} missing or not numeric ({exc})') from None
    if values.size != rows * cols or not np.all(np.isfinite(values)):
        raise CameraModelError(f'{source}: {key}.data has {values.size} values {values.tolist()}'
                               f', expected {rows * cols} finite numbers')
    return values.reshape(rows, cols)


def _read_yaml(path: pathlib.Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise CameraModelError(f'cannot read {path}: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        raise CameraModelError(f'{path} is not valid YAML: {exc}') from exc
    if not isinstance(data, dict):
        raise CameraModelError(f'{path}: expected a mapping')
    return data


def load_camera_model(camera_info: str | os.PathLike | None = None,
                      extrinsics: str | os.PathLike | None = None) -> CameraModel:
    """Read a camera_info YAML and a camera_extrinsics YAML (defaults: this package's config)."""
    info_path = pathlib.Path(camera_info or config_dir() / 'camera_info.yaml')
    ext_path = pathlib.Path(extrinsics or config_dir() / 'camera_extrinsics.yaml')
    info = _read_yaml(info_path)
    if extrinsics is None and isinstance(info.get('extrinsics'), dict):
        ext = info['extrinsics']                     # a calibration file: one YAML for both
    else:
        ext = _read_yaml(ext_path)
    try:
        width, height = int(info['image_width']), int(info['image_height'])
    except (KeyError, TypeError, ValueError):
        raise CameraModelError(f'{info_path}: image_width / image_height missing') from None
    if width <= 0 or height <= 0:
        raise CameraModelError(f'{info_path}: image size {width}x{height} must be positive')
    if info.get('distortion_model', 'plumb_bob') != 'plumb_bob':
        raise CameraModelError(f"{info_path}: distortion_model {info['distortion_model']!r}: "
                               "only 'plumb_bob' is supported")
    k = _matrix(info, 'camera_matrix', 3, 3, str(info_path))
    dist = np.array(info.get('distortion_coefficients', {}).get('data', [0.0] * 5), dtype=float)
    if dist.size != 5:
        raise CameraModelError(f'{info_path}: distortion_coefficients has {dist.size} values, '
                               'expected 5 (k1 k2 p1 p2 k3)')
    rot = np.array(ext.get('rotation', []), dtype=float)
    trans = np.array(ext.get('translation', []), dtype=float)
    if rot.size != 9 or trans.size != 3:
        raise CameraModelError(f'{ext_path}: rotation needs 9 values and translation 3, got '
                               f'{rot.size} and {trans.size}')
    rot = rot.reshape(3, 3)
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise CameraModelError(f'{ext_path}: rotation {rot.tolist()} is not a proper rotation')
    return CameraModel(width=width, height=height, camera_matrix=k, distortion=dist,
                       rotation=rot, translation=trans,
                       plate_surface_z=float(ext.get('plate_surface_z', 0.0)),
                       camera_name=str(info.get('camera_name', 'camera')))


def load_calibration(path: str | os.PathLike) -> CameraModel:
    """Read a calibration file (camera_info YAML with an ``extrinsics`` block, module doc)."""
    path = pathlib.Path(path)
    if not isinstance(_read_yaml(path).get('extrinsics'), dict):
        raise CameraModelError(f'{path}: no extrinsics mapping; a calibration file is a '
                               'camera_info YAML plus extrinsics: {translation, rotation, '
                               'plate_surface_z}')
    return load_camera_model(camera_info=path)


def save_calibration(model: CameraModel, path: str | os.PathLike,
                     comment: str = '') -> pathlib.Path:
    """Write a model as one calibration file that ``load_calibration`` reads back."""
    path = pathlib.Path(path)
    data = model.camera_info_dict()
    data['extrinsics'] = {
        'parent_frame': 'base_link', 'child_frame': 'camera_optical_frame',
        'translation': [float(v) for v in model.translation],
        'rotation': [float(v) for v in np.asarray(model.rotation).ravel()],
        'plate_surface_z': float(model.plate_surface_z),
    }
    header = ''.join(f'# {line}\n' for line in comment.splitlines())
    path.write_text(header + '# weld_perception calibration file: camera_info (ROS layout) + '
                    'extrinsics (camera pose in base_link, plate plane)\n'
                    + yaml.safe_dump(data, sort_keys=False))
    return path
