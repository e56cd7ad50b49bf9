"""Camera calibration: pixels to millimetres, intrinsics, and the plate plane in base_link.

Pure module (OpenCV and numpy, no rclpy). Three methods, from quick to complete:

- ``rectangle_scale``: the paper's method. A rectangle of known size dx x dy [m] lying parallel
  to the image plane at a known distance dz [m] gives the scale [m/px] (and the focal length it
  implies [px]) from one image of it.
- ``calibrate_checkerboard``: intrinsics and plumb_bob distortion from several checkerboard views
  (OpenCV ``calibrateCamera``), written with ``write_camera_info`` in the ROS camera_info layout.
- ``plate_pose``: the camera pose over base_link from reference points on the plate whose
  base_link coordinates are known (``solvePnP``), which fixes where the plate plane is; and
  ``plate_homography`` for the pixel -> plate (x, y) map when only a homography is wanted.

The result of all of them is stored in ONE file, the calibration file (see
``weld_perception.camera_model``): a camera_info YAML in ROS layout with an ``extrinsics`` block.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
from collections.abc import Sequence

import cv2
import numpy as np
import yaml

from weld_perception.camera_model import CameraModel
from weld_perception.errors import CalibrationError


# ---------------------------------------------------------------------------------------------
# The paper's rectangle method
@dataclasses.dataclass(frozen=True)
class RectangleScale:
    """Scale found from a rectangle of known size in one image."""

    metres_per_px_x: float        # [m/px] along the rectangle's dx side
    metres_per_px_y: float        # [m/px] along the rectangle's dy side
    corners_px: np.ndarray        # (4, 2) [px] corners found in the image
    side_px: tuple[float, float]  # (dx side, dy side) [px]
    focal_px: float               # [px] focal length implied by dz: f = side_px * dz / dx

    @property
    def metres_per_px(self) -> float:
        """[m/px] mean of both directions."""
        return 0.5 * (self.metres_per_px_x + self.metres_per_px_y)


def find_rectangle(gray: np.ndarray) -> np.ndarray:
    """Corners (4, 2) [px] of the largest rectangle standing out from its background.

    :raises CalibrationError: when no four-cornered outline covers at least 1 % of the image
    """
    gray = _gray(gray)
    blur = cv2.GaussianBlur(gray, (5, 5), 0)
    _, mask = cv2.threshold(blur, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    best = None
    for candidate in (mask, 255 - mask):              # a dark object on light, or the reverse
        contours, _ = cv2.findContours(candidate, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        for contour in contours:
            area = cv2.contourArea(contour)
            if area < 0.01 * gray.size or area > 0.95 * gray.size:
                continue
            approx = cv2.approxPolyDP(contour, 0.02 * cv2.arcLength(contour, True), True)
            if len(approx) == 4 and cv2.isContourConvex(approx):
                if best is None or area > best[0]:
                    best = (area, contour)
    if best is None:
        raise CalibrationError('no rectangle found: need one object with four straight sides '
                               'covering at least 1 % of the image, contrasting with its '
                               'background')
    # Sub-pixel corners: fit a line to each side of the outline, intersect neighbours.
    return _refine_quad(best[1])


def _refine_quad(contour: np.ndarray) -> np.ndarray:
    pts = contour.reshape(-1, 2).astype(float)
    approx = cv2.approxPolyDP(contour, 0.02 * cv2.arcLength(contour, True), True).reshape(-1, 2)
    approx = approx.astype(float)
    # Assign every outline point to the nearest side, fit each side, intersect neighbours.
    lines = []
    for k in range(4):
        a, b = approx[k], approx[(k + 1) % 4]
        d = b - a
        length = np.hypot(*d)
        t = ((pts - a) @ d) / length ** 2
        rel = pts - a
        dist = np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / length
        sel = pts[(t > 0.1) & (t < 0.9) & (dist < 3.0)]
        if len(sel) < 2:
            sel = np.array([a, b])
        vx, vy, x0, y0 = cv2.fitLine(sel.astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01).ravel()
        lines.append((np.array([x0, y0], float), np.array([vx, vy], float)))
    corners = []
    for k in range(4):
        (p1, d1), (p2, d2) = lines[k - 1], lines[k]
        mat = np.column_stack([d1, -d2])
        s = np.linalg.solve(mat, p2 - p1)
        corners.append(p1 + s[0] * d1)
    return np.array(corners)


def rectangle_scale(image: np.ndarray, dx_m: float, dy_m: float, dz_m: float) -> RectangleScale:
    """The paper's calibration: the scale [m/px] from an image of a dx x dy rectangle at dz.

    :param image: image of the rectangle (mono or BGR), its faces parallel to the image plane
    :param dx_m: the rectangle's longer side [m]
    :param dy_m: its shorter side [m]
    :param dz_m: its distance from the camera's optical centre [m]
    """
    for name, value in (('dx', dx_m), ('dy', dy_m), ('dz', dz_m)):
        if not np.isfinite(value) or value <= 0:
            raise CalibrationError(f'{name} = {value!r} m must be a positive length')
    corners = find_rectangle(image)
    sides = np.hypot(*(np.roll(corners, -1, axis=0) - corners).T)
    pair_a, pair_b = 0.5 * (sides[0] + sides[2]), 0.5 * (sides[1] + sides[3])
    long_px, short_px = max(pair_a, pair_b), min(pair_a, pair_b)
    dx_px, dy_px = (long_px, short_px) if dx_m >= dy_m else (short_px, long_px)
    mx, my = dx_m / dx_px, dy_m / dy_px
    focal = 0.5 * (dx_px * dz_m / dx_m + dy_px * dz_m / dy_m)
    return RectangleScale(metres_per_px_x=mx, metres_per_px_y=my, corners_px=corners,
                          side_px=(float(dx_px), float(dy_px)), focal_px=float(focal))


# ---------------------------------------------------------------------------------------------
# Checkerboard intrinsics
@dataclasses.dataclass(frozen=True)
class IntrinsicsResult:
    """Intrinsics found from checkerboard views."""

    width: int                    # [px]
    height: int                   # [px]
    camera_matrix: np.ndarray     # (3, 3) [px]
    distortion: np.ndarray        # (5,) plumb_bob k1 k2 p1 p2 k3
    rms_px: float                 # [px] RMS reprojection error over all corners
    views_used: int               # [1] images where the board was found
    views_rejected: tuple[int, ...]   # indices of images where it was not


def find_checkerboard(image: np.ndarray, inner_corners: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 2) [px] of a checkerboard, or None when it is not seen.

    :param inner_corners: (columns, rows) of inner corners, e.g. (9, 6)
    """
    gray = _gray(image)
    found, corners = cv2.findChessboardCorners(
        gray, inner_corners, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        return None
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4))
    return corners.reshape(-1, 2)


def board_points(inner_corners: tuple[int, int], square_m: float) -> np.ndarray:
    """Board-frame corner positions (N, 3) [m], row by row as OpenCV finds them."""
    cols, rows = inner_corners
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    return np.column_stack([grid, np.zeros(len(grid))]).astype(np.float32)


def calibrate_checkerboard(images: Sequence[np.ndarray], inner_corners: tuple[int, int],
                           square_m: float) -> IntrinsicsResult:
    """Intrinsics and plumb_bob distortion from checkerboard images (OpenCV calibrateCamera).

    :param images: at least 3 views of the board (mono or BGR), all the same size
    :param inner_corners: (columns, rows) of inner corners
    :param square_m: side of one square [m]
    :raises CalibrationError: sizes differ, or the board was found in fewer than 3 images
    """
    if square_m <= 0:
        raise CalibrationError(f'square size {square_m!r} m must be positive')
    sizes = {np.shape(img)[:2] for img in images}
    if len(sizes) != 1:
        raise CalibrationError(f'images differ in size: {sorted(sizes)}')
    height, width = sizes.pop()
    obj = board_points(inner_corners, square_m)
    obj_points, img_points, rejected = [], [], []
    for index, image in enumerate(images):
        corners = find_checkerboard(image, inner_corners)
        if corners is None:
            rejected.append(index)
            continue
        obj_points.append(obj)
        img_points.append(corners.astype(np.float32).reshape(-1, 1, 2))
    if len(obj_points) < 3:
        raise CalibrationError(f'checkerboard {inner_corners} found in {len(obj_points)} of '
                               f'{len(images)} images; need at least 3')
    rms, k, dist, _, _ = cv2.calibrateCamera(obj_points, img_points, (width, height), None, None)
    return IntrinsicsResult(width=width, height=height, camera_matrix=k,
                            distortion=dist.ravel()[:5], rms_px=float(rms),
                            views_used=len(obj_points), views_rejected=tuple(rejected))


def camera_info_dict(width: int, height: int, camera_matrix: np.ndarray,
                     distortion: np.ndarray, camera_name: str = 'camera') -> dict:
    """The ROS camera_info YAML layout (as camera_calibration writes it) of intrinsics."""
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


def write_camera_info(path: str | os.PathLike, result: IntrinsicsResult,
                      camera_name: str = 'weld_camera') -> pathlib.Path:
    """Write intrinsics as a ROS camera_info YAML; return the path."""
    path = pathlib.Path(path)
    data = camera_info_dict(result.width, result.height, result.camera_matrix,
                            result.distortion, camera_name)
    path.write_text(f'# checkerboard calibration: {result.views_used} views, RMS reprojection '
                    f'error {result.rms_px:.3f} px\n' + yaml.safe_dump(data, sort_keys=False))
    return path


# ---------------------------------------------------------------------------------------------
# The plate plane in base_link
@dataclasses.dataclass(frozen=True)
class PlatePose:
    """Camera pose over base_link found from reference points on the plate."""

    rotation: np.ndarray          # base_link <- camera_optical_frame (3, 3)
    translation: np.ndarray       # optical centre in base_link (3,) [m]
    rms_px: float                 # [px] reprojection RMS of the reference points
    rms_m: float                  # [m] RMS of the reference points re-mapped onto the plate


def plate_pose(pixels: np.ndarray, base_points: np.ndarray, camera_matrix: np.ndarray,
               distortion: np.ndarray) -> PlatePose:
    """The camera pose over base_link from >= 4 plate points seen at known pixels.

    :param pixels: (N, 2) [px] where each reference point is seen (distorted image)
    :param base_points: (N, 3) [m] the same points in base_link (on the plate, any height)
    :raises CalibrationError: fewer than 4 points, mismatched counts, or a degenerate layout
    """
    px = np.asarray(pixels, dtype=float).reshape(-1, 2)
    pts = np.asarray(base_points, dtype=float).reshape(-1, 3)
    if len(px) != len(pts):
        raise CalibrationError(f'{len(px)} pixels but {len(pts)} base_link points')
    if len(px) < 4:
        raise CalibrationError(f'{len(px)} reference points; need at least 4')
    if np.linalg.matrix_rank(pts[:, :2] - pts[:, :2].mean(axis=0), tol=1e-6) < 2:
        raise CalibrationError('reference points are collinear; spread them over the plate')
    k = np.asarray(camera_matrix, float)
    dist = np.asarray(distortion, float).ravel()
    method = cv2.SOLVEPNP_IPPE if len(px) >= 4 and np.ptp(pts[:, 2]) < 1e-9 else \
        cv2.SOLVEPNP_ITERATIVE
    ok, rvec, tvec = cv2.solvePnP(pts, px, k, dist, flags=method)
    if not ok:
        raise CalibrationError('solvePnP failed on the reference points')
    rvec, tvec = cv2.solvePnPRefineLM(pts, px, k, dist, rvec, tvec)
    r_cam_base, _ = cv2.Rodrigues(rvec)               # base -> camera
    rotation = r_cam_base.T
    translation = -rotation @ tvec.ravel()
    reproj, _ = cv2.projectPoints(pts, rvec, tvec, k, dist)
    rms_px = float(np.sqrt(np.mean(np.sum((reproj.reshape(-1, 2) - px) ** 2, axis=1))))
    model = CameraModel(width=1, height=1, camera_matrix=k, distortion=dist, rotation=rotation,
                        translation=translation, plate_surface_z=float(np.mean(pts[:, 2])))
    back = model.pixel_to_plate(px)
    rms_m = float(np.sqrt(np.mean(np.sum((back[:, :2] - pts[:, :2]) ** 2, axis=1))))
    return PlatePose(rotation=rotation, translation=translation, rms_px=rms_px, rms_m=rms_m)


def plate_homography(pixels: np.ndarray, plate_xy: np.ndarray, camera_matrix: np.ndarray,
                     distortion: np.ndarray) -> np.ndarray:
    """Homography (3, 3) from undistorted pixels to plate (x, y) [m] in base_link.

    Apply it to pixels first undistorted with ``cv2.undistortPoints(..., P=camera_matrix)``.
    """
    px = np.asarray(pixels, dtype=float).reshape(-1, 1, 2)
    xy = np.asarray(plate_xy, dtype=float).reshape(-1, 2)
    if len(px) < 4 or len(px) != len(xy):
        raise CalibrationError(f'homography needs >= 4 matching points, got {len(px)} pixels '
                               f'and {len(xy)} plate points')
    und = cv2.undistortPoints(px, camera_matrix, distortion, P=camera_matrix).reshape(-1, 2)
    hom, _ = cv2.findHomography(und, xy, 0)
    if hom is None:
        raise CalibrationError('homography is degenerate for these reference points')
    return hom


def _gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim != 2 or image.size == 0:
        raise CalibrationError(f'expected a mono or BGR image, got shape {image.shape}')
    return image.astype(np.uint8, copy=False)
