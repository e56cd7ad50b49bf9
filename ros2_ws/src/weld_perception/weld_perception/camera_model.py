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
``load_camera_model`` still reads the two separate config files. Neither falls back to the
package's default camera: a missing, unreadable or incomplete file is a ``CameraModelError``
naming the file and what is wrong.

Intrinsics against an image (``fit_camera_to_image``): a camera is used only on images of its
own size, or of an exact integer binning of it (n x n, same aspect: the intrinsics are scaled,
and the caller says so once); any other size is refused with the reason. ``intrinsics_problem``
refuses a NaN or infinite value, a non-positive focal length, and a principal point outside the
central half of the image (more than 25 % of the width or height from the centre: real lenses
are within a few percent; a cx, cy of 0, or one written for another resolution, falls outside).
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
        """The intrinsics in the ROS camera_info YAML layout (camera_info_layout)."""
        return camera_info_layout(self.width, self.height, self.camera_matrix, self.distortion,
                                  self.camera_name)


def camera_info_layout(width: int, height: int, camera_matrix: np.ndarray,
                       distortion: np.ndarray, camera_name: str = 'camera') -> dict:
    """Intrinsics in the ROS camera_info YAML layout, as camera_calibration writes it: plumb_bob,
    no rectification (R = I), P = [K | 0]. The one source of camera_info content: the YAML files
    and the sensor_msgs/CameraInfo messages (fill_camera_info_msg) are made from it."""
    k = np.asarray(camera_matrix, dtype=float).reshape(3, 3)
    p = np.hstack([k, np.zeros((3, 1))])
    return {
        'image_width': int(width), 'image_height': int(height),
        'camera_name': str(camera_name),
        'camera_matrix': {'rows': 3, 'cols': 3, 'data': k.ravel().tolist()},
        'distortion_model': 'plumb_bob',
        'distortion_coefficients': {'rows': 1, 'cols': 5,
                                    'data': np.asarray(distortion, float).ravel()[:5].tolist()},
        'rectification_matrix': {'rows': 3, 'cols': 3, 'data': np.eye(3).ravel().tolist()},
        'projection_matrix': {'rows': 3, 'cols': 4, 'data': p.ravel().tolist()},
    }


def fill_camera_info_msg(msg, camera: CameraModel, frame_id: str):
    """Fill a sensor_msgs/CameraInfo (by duck typing: no ROS import here) with a camera's
    intrinsics (camera_info_layout) and header.frame_id; the stamp is the caller's. Returns msg.
    """
    info = camera.camera_info_dict()
    msg.header.frame_id = frame_id
    msg.width, msg.height = info['image_width'], info['image_height']
    msg.distortion_model = info['distortion_model']
    msg.d = info['distortion_coefficients']['data']
    msg.k = info['camera_matrix']['data']
    msg.r = info['rectification_matrix']['data']
    msg.p = info['projection_matrix']['data']
    return msg


PRINCIPAL_POINT_MAX_OFFSET = 0.25   # [1] of the width / height: |cx - w/2| and |cy - h/2| limit
DISAGREEMENT_GRID = 7               # [1] pixels per side of the grid two cameras are compared on


def intrinsics_problem(width: int, height: int, camera_matrix: np.ndarray,
                       distortion: np.ndarray | None = None) -> str:
    """Why these intrinsics cannot be right for a width x height [px] image ('' if plausible).

    Refused: a size that is not positive, any NaN or infinite value in K or the distortion, a
    focal length fx or fy <= 0, K's last row not (0, 0, 1), a principal point more than
    PRINCIPAL_POINT_MAX_OFFSET of the width / height from the image centre.
    """
    if not (width > 0 and height > 0):
        return f'image size {width}x{height} px is not positive'
    k = np.asarray(camera_matrix, dtype=float)
    if k.shape != (3, 3):
        return f'camera matrix has shape {k.shape}, expected 3 x 3'
    if not np.all(np.isfinite(k)):
        return f'camera matrix has a NaN or infinite value: {k.ravel().tolist()}'
    if distortion is not None and not np.all(np.isfinite(np.asarray(distortion, float))):
        return ('distortion has a NaN or infinite value: '
                f'{np.asarray(distortion, float).ravel().tolist()}')
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    if fx <= 0 or fy <= 0:
        return f'focal length fx {fx:g} px, fy {fy:g} px: must be positive'
    if not np.allclose(k[2], [0.0, 0.0, 1.0]):
        return f'camera matrix last row {k[2].tolist()} is not (0, 0, 1)'
    off_x, off_y = abs(cx - 0.5 * width) / width, abs(cy - 0.5 * height) / height
    if off_x > PRINCIPAL_POINT_MAX_OFFSET or off_y > PRINCIPAL_POINT_MAX_OFFSET:
        return (f'principal point ({cx:.1f}, {cy:.1f}) px is {100 * off_x:.0f} % / '
                f'{100 * off_y:.0f} % of the image off the centre of a {width}x{height} image '
                f'(at most {100 * PRINCIPAL_POINT_MAX_OFFSET:.0f} %): intrinsics for another '
                'camera or resolution?')
    return ''


@dataclasses.dataclass(frozen=True)
class CameraFit:
    """A camera checked against an image size: the camera to use, or why there is none."""

    camera: CameraModel | None    # for this image size (scaled for a binning); None: refused
    reason: str = ''              # why refused; '' when usable
    note: str = ''                # what was adapted (an exact binning), '' when nothing was

    @property
    def ok(self) -> bool:
        return self.camera is not None


def fit_camera_to_image(camera: CameraModel, width: int, height: int) -> CameraFit:
    """The camera for width x height [px] images, or the reason it does not fit them.

    Same size: the camera itself. An exact n x n binning (width = W / n, height = H / n for a
    whole n >= 2): the intrinsics scaled by 1 / n about pixel centres, with a note. Anything
    else (another aspect, a non-integer factor, an image larger than the calibration) is
    refused: scaling the intrinsics to it would weld millimetres off the joint.
    """
    problem = intrinsics_problem(camera.width, camera.height, camera.camera_matrix,
                                 camera.distortion)
    if problem:
        return CameraFit(None, f'calibration {camera.camera_name!r}: {problem}')
    if (camera.width, camera.height) == (width, height):
        return CameraFit(camera)
    n = camera.width // width if width > 0 else 0
    if n >= 2 and width * n == camera.width and height * n == camera.height:
        k = camera.camera_matrix.astype(float).copy()
        k[0, 0] /= n
        k[1, 1] /= n
        k[0, 1] /= n
        k[0, 2] = (k[0, 2] + 0.5) / n - 0.5         # pixel centres: u' + 0.5 = (u + 0.5) / n
        k[1, 2] = (k[1, 2] + 0.5) / n - 0.5
        binned = dataclasses.replace(camera, width=width, height=height, camera_matrix=k)
        return CameraFit(binned, note=f'image {width}x{height} is the {camera.width}x'
                         f'{camera.height} calibration binned {n}x{n}: intrinsics scaled by '
                         f'1/{n}')
    return CameraFit(None, f'image {width}x{height} px does not fit the calibration '
                     f'{camera.width}x{camera.height} px (neither the same size nor an exact '
                     'n x n binning of it): calibrate this resolution')


def camera_disagreement_px(a: CameraModel, b: CameraModel) -> float:
    """[px] largest distance between where two cameras' intrinsics put the same ray, over a
    DISAGREEMENT_GRID x DISAGREEMENT_GRID grid of a's pixels (inf for another image size)."""
    if (a.width, a.height) != (b.width, b.height):
        return float('inf')
    u = np.linspace(0.0, a.width - 1.0, DISAGREEMENT_GRID)
    v = np.linspace(0.0, a.height - 1.0, DISAGREEMENT_GRID)
    px = np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 1, 2)
    rays = cv2.undistortPointsIter(px, a.camera_matrix, a.distortion, None, None,
                                   (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12))
    rays3 = np.concatenate([rays.reshape(-1, 2), np.ones((len(px), 1))], axis=1)
    back, _ = cv2.projectPoints(rays3.reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                b.camera_matrix, b.distortion)
    return float(np.max(np.linalg.norm(back.reshape(-1, 2) - px.reshape(-1, 2), axis=1)))


def with_intrinsics(base: CameraModel, width: int, height: int, camera_matrix,
                    distortion, distortion_model: str = 'plumb_bob') -> CameraModel:
    """base's pose with other intrinsics (from a CameraInfo message).

    :raises CameraModelError: unsupported distortion model or coefficient count, or
        implausible intrinsics (``intrinsics_problem``), naming the value
    """
    k = np.asarray(camera_matrix, dtype=float).reshape(3, 3)
    d = np.asarray(distortion, dtype=float).ravel()
    if distortion_model not in ('plumb_bob', 'rational_polynomial', ''):
        raise CameraModelError(f'distortion model {distortion_model!r}: only plumb_bob is '
                               'supported')
    if d.size not in (0, 5, 8) or (d.size == 8 and np.any(d[5:] != 0)):
        raise CameraModelError(f'{d.size} distortion coefficients {d.tolist()}: expected 5 '
                               '(plumb_bob k1 k2 p1 p2 k3)')
    dist = np.zeros(5) if d.size == 0 else d[:5]
    problem = intrinsics_problem(int(width), int(height), k, dist)
    if problem:
        raise CameraModelError(problem)
    return dataclasses.replace(base, width=int(width), height=int(height), camera_matrix=k,
                               distortion=dist)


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
    if not path.exists():
        raise CameraModelError(f'calibration file {path} does not exist')
    if path.is_dir():
        raise CameraModelError(f'calibration file {path} is a folder, not a YAML file')
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise CameraModelError(f'cannot read calibration file {path}: {exc.strerror}') from exc
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise CameraModelError(f'calibration file {path} is not valid YAML: {exc}') from exc
    if not isinstance(data, dict):
        raise CameraModelError(f'calibration file {path}: expected a mapping (camera_info '
                               f'keys), found {type(data).__name__}'
                               + (' (the file is empty)' if data is None else ''))
    return data


def load_camera_model(camera_info: str | os.PathLike | None = None,
                      extrinsics: str | os.PathLike | None = None) -> CameraModel:
    """Read a camera_info YAML and a camera_extrinsics YAML (defaults: this package's config).

    A camera_info file with an ``extrinsics`` block (a calibration file) needs no second file.

    :raises CameraModelError: a file is missing, unreadable or not YAML, a key is missing, or
        a value is implausible (``intrinsics_problem``); the text names the file and the key
    """
    info_path = pathlib.Path(camera_info or config_dir() / 'camera_info.yaml')
    ext_path = pathlib.Path(extrinsics or config_dir() / 'camera_extrinsics.yaml')
    info = _read_yaml(info_path)
    if extrinsics is None and isinstance(info.get('extrinsics'), dict):
        ext = info['extrinsics']                     # a calibration file: one YAML for both
        ext_path = info_path
    else:
        ext = _read_yaml(ext_path)
    try:
        width, height = int(info['image_width']), int(info['image_height'])
    except (KeyError, TypeError, ValueError):
        raise CameraModelError(f'{info_path}: image_width / image_height missing or not '
                               'whole numbers') from None
    if width <= 0 or height <= 0:
        raise CameraModelError(f'{info_path}: image size {width}x{height} must be positive')
    if info.get('distortion_model', 'plumb_bob') != 'plumb_bob':
        raise CameraModelError(f"{info_path}: distortion_model {info['distortion_model']!r}: "
                               "only 'plumb_bob' is supported")
    k = _matrix(info, 'camera_matrix', 3, 3, str(info_path))
    block = info.get('distortion_coefficients', {'data': [0.0] * 5})
    try:
        dist = np.array(block['data'], dtype=float).ravel()
    except (KeyError, TypeError, ValueError):
        raise CameraModelError(f'{info_path}: distortion_coefficients.data missing or not '
                               'numeric') from None
    if dist.size != 5:
        raise CameraModelError(f'{info_path}: distortion_coefficients has {dist.size} values, '
                               'expected 5 (k1 k2 p1 p2 k3)')
    problem = intrinsics_problem(width, height, k, dist)
    if problem:
        raise CameraModelError(f'{info_path}: {problem}')
    try:
        rot = np.array(ext.get('rotation', []), dtype=float)
        trans = np.array(ext.get('translation', []), dtype=float)
        plate_z = float(ext.get('plate_surface_z', 0.0))
    except (TypeError, ValueError) as exc:
        raise CameraModelError(f'{ext_path}: extrinsics not numeric ({exc})') from None
    if rot.size != 9 or trans.size != 3:
        raise CameraModelError(f'{ext_path}: rotation needs 9 values and translation 3, got '
                               f'{rot.size} and {trans.size}')
    if not (np.all(np.isfinite(rot)) and np.all(np.isfinite(trans)) and np.isfinite(plate_z)):
        raise CameraModelError(f'{ext_path}: extrinsics have a NaN or infinite value')
    rot = rot.reshape(3, 3)
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise CameraModelError(f'{ext_path}: rotation {rot.tolist()} is not a proper rotation')
    return CameraModel(width=width, height=height, camera_matrix=k, distortion=dist,
                       rotation=rot, translation=trans, plate_surface_z=plate_z,
                       camera_name=str(info.get('camera_name', 'camera')))


CALIBRATION_KEYS = ('image_width', 'image_height', 'camera_matrix', 'distortion_coefficients')
EXTRINSICS_KEYS = ('translation', 'rotation', 'plate_surface_z')


def load_calibration(path: str | os.PathLike) -> CameraModel:
    """Read a calibration file (camera_info YAML with an ``extrinsics`` block, module doc).

    Nothing is taken from the package defaults: every camera_info key in CALIBRATION_KEYS and
    every extrinsics key in EXTRINSICS_KEYS must be in the file.

    :raises CameraModelError: the file is missing, unreadable, not YAML, lacks a key (named),
        or has an implausible value
    """
    path = pathlib.Path(path)
    data = _read_yaml(path)
    missing = [key for key in CALIBRATION_KEYS if key not in data]
    if missing:
        raise CameraModelError(f'calibration file {path}: missing {", ".join(missing)}; a '
                               'calibration file is a camera_info YAML plus extrinsics')
    ext = data.get('extrinsics')
    if not isinstance(ext, dict):
        raise CameraModelError(f'calibration file {path}: no extrinsics mapping; a calibration '
                               'file is a camera_info YAML plus extrinsics: {translation, '
                               'rotation, plate_surface_z} (write one with weld-seam calibrate '
                               'plate)')
    missing = [key for key in EXTRINSICS_KEYS if key not in ext]
    if missing:
        raise CameraModelError(f'calibration file {path}: extrinsics lack '
                               f'{", ".join(missing)}')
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
