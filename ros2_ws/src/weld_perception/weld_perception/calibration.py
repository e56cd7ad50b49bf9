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

from weld_perception.camera_model import CameraModel, camera_info_layout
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
#
# The corner refinement window is sized from each view's own corner spacing: a fixed window is
# too small on a large board (one corner caught on a reflection streak drags the whole
# calibration) and too large on a small image (it reaches the neighbouring corners). Each
# view's reprojection error is reported, and views far worse than the others are dropped one
# at a time, by name, and the camera re-calibrated without them.
WINDOW_FRACTION = 0.35        # [1] half-window of cornerSubPix / smallest corner spacing
MIN_HALF_WINDOW_PX = 2        # [px] smallest half-window (a 5 x 5 px window)
OUTLIER_FACTOR = 3.0          # [1] a view is an outlier above this x the median view RMS ...
OUTLIER_FLOOR_PX = 0.3        # [px] ... and above this RMS
MIN_VIEWS = 3                 # [1] views calibrateCamera needs; never drop below this
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


@dataclasses.dataclass(frozen=True)
class ViewError:
    """One checkerboard view: how it was refined and how well the calibration explains it."""

    name: str                     # image file name, or 'image <index>'
    status: str                   # 'used', 'dropped' (outlier) or 'not_found' (no board)
    rms_px: float                 # [px] RMS reprojection error against the final intrinsics
    #                               (dropped views: pose fitted by solvePnP); nan if not found
    spacing_px: float             # [px] smallest distance between neighbouring corners
    half_window_px: int           # [px] cornerSubPix half-window used (window 2 w + 1)
    dropped_rms_px: float = float('nan')  # [px] its RMS in the calibration that dropped it

    def to_dict(self) -> dict:
        """Plain-type record for YAML/JSON (nan -> None)."""
        def num(value: float) -> float | None:
            return None if not np.isfinite(value) else round(float(value), 4)
        record = {'image': self.name, 'status': self.status, 'rms_px': num(self.rms_px),
                  'spacing_px': num(self.spacing_px), 'half_window_px': self.half_window_px}
        if self.status == 'dropped':
            record['dropped_rms_px'] = num(self.dropped_rms_px)
        return record


@dataclasses.dataclass(frozen=True)
class IntrinsicsResult:
    """Intrinsics found from checkerboard views."""

    width: int                    # [px]
    height: int                   # [px]
    camera_matrix: np.ndarray     # (3, 3) [px]
    distortion: np.ndarray        # (5,) plumb_bob k1 k2 p1 p2 k3
    rms_px: float                 # [px] RMS reprojection error over all corners of used views
    views_used: int               # [1] views in the final calibration
    views_rejected: tuple[int, ...]   # indices of images where the board was not found
    views_dropped: tuple[int, ...] = ()   # indices of outlier views dropped, in drop order
    views: tuple[ViewError, ...] = ()     # one record per input image, input order
    outlier_rule: str = ''        # the rule the dropped views failed, in words

    @property
    def dropped_names(self) -> list[str]:
        """Names of the dropped outlier views, in drop order."""
        return [self.views[i].name for i in self.views_dropped]

    @property
    def not_found_names(self) -> list[str]:
        """Names of the views where the board was not found."""
        return [self.views[i].name for i in self.views_rejected]


def check_board(inner_corners: tuple[int, int], square_m: float) -> None:
    """Refuse an impossible board: fewer than 3 inner corners a side, or a bad square size.

    :param inner_corners: (columns, rows) of inner corners [1]
    :param square_m: side of one square [m]
    :raises CalibrationError: naming the bad value
    """
    cols, rows = inner_corners
    for name, value in (('columns', cols), ('rows', rows)):
        if isinstance(value, bool) or int(value) != value or value < 3:
            raise CalibrationError(f'checkerboard inner {name} = {value!r}: need a whole '
                                   'number >= 3 (count the inner corners, not the squares)')
    if not isinstance(square_m, (int, float)) or not np.isfinite(square_m) or square_m <= 0:
        raise CalibrationError(f'square size {square_m!r} m must be a positive finite length')


def corner_spacing(corners: np.ndarray, inner_corners: tuple[int, int]) -> float:
    """[px] smallest distance between neighbouring corners (along rows and columns) of a view.

    :param corners: (cols * rows, 2) [px] corners row by row as OpenCV finds them
    """
    cols, rows = inner_corners
    grid = np.asarray(corners, float).reshape(rows, cols, 2)
    along = np.linalg.norm(np.diff(grid, axis=1), axis=2)
    across = np.linalg.norm(np.diff(grid, axis=0), axis=2)
    return float(min(along.min(), across.min()))


def subpix_half_window(spacing_px: float) -> int:
    """[px] cornerSubPix half-window for corners spacing_px apart (module constants)."""
    return max(MIN_HALF_WINDOW_PX, int(WINDOW_FRACTION * spacing_px))


def detect_checkerboard(image: np.ndarray, inner_corners: tuple[int, int]
                        ) -> tuple[np.ndarray, float, int] | None:
    """Sub-pixel corners of a checkerboard with a window scaled to the view's corner spacing.

    :param inner_corners: (columns, rows) of inner corners, e.g. (9, 6)
    :return: (corners (N, 2) [px], corner spacing [px], half-window [px]), or None when the
        board is not seen
    """
    gray = _gray(image)
    found, corners = cv2.findChessboardCorners(
        gray, inner_corners, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        return None
    spacing = corner_spacing(corners.reshape(-1, 2), inner_corners)
    half = subpix_half_window(spacing)
    corners = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), _SUBPIX_CRITERIA)
    return corners.reshape(-1, 2), spacing, half


def find_checkerboard(image: np.ndarray, inner_corners: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 2) [px] of a checkerboard, or None when it is not seen.

    :param inner_corners: (columns, rows) of inner corners, e.g. (9, 6)
    """
    found = detect_checkerboard(image, inner_corners)
    return None if found is None else found[0]


def board_points(inner_corners: tuple[int, int], square_m: float) -> np.ndarray:
    """Board-frame corner positions (N, 3) [m], row by row as OpenCV finds them."""
    cols, rows = inner_corners
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    return np.column_stack([grid, np.zeros(len(grid))]).astype(np.float32)


def _view_rms(obj: np.ndarray, img: np.ndarray, rvec: np.ndarray, tvec: np.ndarray,
              k: np.ndarray, dist: np.ndarray) -> float:
    proj, _ = cv2.projectPoints(obj, rvec, tvec, k, dist)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img.reshape(-1, 2)) ** 2,
                                        axis=1))))


def check_image_sizes(images: Sequence[np.ndarray], names: Sequence[str]) -> tuple[int, int]:
    """(width, height) [px] shared by all images; refuse mixed sizes naming the odd files.

    :raises CalibrationError: the images are not all one size (names the majority size and
        every file of another size)
    """
    sizes = [tuple(np.shape(img)[:2]) for img in images]
    counts: dict[tuple, int] = {}
    for size in sizes:
        counts[size] = counts.get(size, 0) + 1
    majority = max(counts, key=lambda s: (counts[s], s))
    odd = [f'{name} ({size[1]}x{size[0]})' for name, size in zip(names, sizes)
           if size != majority]
    if odd:
        raise CalibrationError(
            f'images differ in size: {counts[majority]} of {len(sizes)} are '
            f'{majority[1]}x{majority[0]} px, these are not: {", ".join(odd)}; calibrate one '
            'camera resolution at a time')
    return int(majority[1]), int(majority[0])


def calibrate_checkerboard(images: Sequence[np.ndarray], inner_corners: tuple[int, int],
                           square_m: float, names: Sequence[str] | None = None,
                           outlier_factor: float = OUTLIER_FACTOR,
                           outlier_floor_px: float = OUTLIER_FLOOR_PX,
                           progress: bool = False) -> IntrinsicsResult:
    """Intrinsics and plumb_bob distortion from checkerboard images (OpenCV calibrateCamera).

    Corners are refined with a window scaled to each view's corner spacing; then, while the
    worst view's RMS reprojection error exceeds max(outlier_factor x median view RMS,
    outlier_floor_px) and more than 3 views remain, that view is dropped and the camera
    calibrated again.

    :param images: at least 3 views of the board (mono or BGR), all the same size
    :param inner_corners: (columns, rows) of inner corners, each >= 3
    :param square_m: side of one square [m]
    :param names: one name per image for the messages and the per-view table (file names)
    :param outlier_factor: [1] times the median view RMS above which a view is an outlier
    :param outlier_floor_px: [px] a view at or under this RMS is never an outlier
    :param progress: show a tqdm progress bar on stderr (corner search, re-calibrations)
    :raises CalibrationError: bad board, sizes differ, or the board was found in fewer than 3
        images
    """
    check_board(inner_corners, square_m)
    if len(images) == 0:
        raise CalibrationError('no checkerboard images given')
    names = [f'image {i}' for i in range(len(images))] if names is None else list(names)
    if len(names) != len(images):
        raise CalibrationError(f'{len(names)} names for {len(images)} images')
    width, height = check_image_sizes(images, names)
    obj = board_points(inner_corners, square_m)
    found: dict[int, tuple[np.ndarray, float, int]] = {}
    from tqdm import tqdm                        # a dependency; imported where it is used
    for index, image in enumerate(tqdm(images, desc='checkerboard corners', unit='view',
                                       disable=not progress, leave=False)):
        view = detect_checkerboard(image, inner_corners)
        if view is not None:
            found[index] = view
    if len(found) < MIN_VIEWS:
        raise CalibrationError(f'checkerboard {inner_corners} found in {len(found)} of '
                               f'{len(images)} images; need at least {MIN_VIEWS}')
    used = sorted(found)
    dropped: list[int] = []
    dropped_rms: dict[int, float] = {}
    bar = tqdm(desc='calibrating', unit='round', disable=not progress, leave=False)
    while True:
        obj_points = [obj] * len(used)
        img_points = [found[i][0].astype(np.float32).reshape(-1, 1, 2) for i in used]
        rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(obj_points, img_points,
                                                         (width, height), None, None)
        bar.update()
        errors = np.array([_view_rms(obj, found[i][0], r, t, k, dist)
                           for i, r, t in zip(used, rvecs, tvecs)])
        limit = max(outlier_factor * float(np.median(errors)), outlier_floor_px)
        worst = int(np.argmax(errors))
        if errors[worst] <= limit or len(used) <= MIN_VIEWS:
            break
        dropped.append(used[worst])
        dropped_rms[used[worst]] = float(errors[worst])
        used = used[:worst] + used[worst + 1:]
    bar.close()
    final = dict(zip(used, errors))
    records = []
    for index, name in enumerate(names):
        if index not in found:
            records.append(ViewError(name, 'not_found', float('nan'), float('nan'), 0))
            continue
        corners, spacing, half = found[index]
        if index in final:
            records.append(ViewError(name, 'used', float(final[index]), spacing, half))
            continue
        ok, rvec, tvec = cv2.solvePnP(obj, corners.astype(np.float64), k, dist)
        err = _view_rms(obj, corners, rvec, tvec, k, dist) if ok else float('nan')
        records.append(ViewError(name, 'dropped', err, spacing, half, dropped_rms[index]))
    rule = (f'view RMS > max({outlier_factor:g} x median view RMS, {outlier_floor_px:g} px), '
            'worst first, re-calibrated after each')
    return IntrinsicsResult(width=width, height=height, camera_matrix=k,
                            distortion=dist.ravel()[:5], rms_px=float(rms),
                            views_used=len(used),
                            views_rejected=tuple(i for i in range(len(images)) if i not in found),
                            views_dropped=tuple(dropped), views=tuple(records),
                            outlier_rule=rule)


def calibration_report(result: IntrinsicsResult) -> dict:
    """The per-view record of a checkerboard calibration (plain types, for YAML and JSON)."""
    return {'rms_px': round(result.rms_px, 4), 'views_used': result.views_used,
            'views_dropped': result.dropped_names, 'views_not_found': result.not_found_names,
            'outlier_rule': result.outlier_rule,
            'views': [v.to_dict() for v in result.views]}


def write_camera_info(path: str | os.PathLike, result: IntrinsicsResult,
                      camera_name: str = 'weld_camera') -> pathlib.Path:
    """Write intrinsics as a ROS camera_info YAML; return the path.

    The per-view errors go into a ``checkerboard_calibration`` mapping (tools that read
    camera_info ignore the extra key, as they do ``extrinsics``) and the header comment.
    """
    path = pathlib.Path(path)
    data = camera_info_layout(result.width, result.height, result.camera_matrix,
                              result.distortion, camera_name)
    data['checkerboard_calibration'] = calibration_report(result)
    dropped = ', '.join(result.dropped_names) or 'none'
    path.write_text(f'# checkerboard calibration: {result.views_used} views, RMS reprojection '
                    f'error {result.rms_px:.3f} px; dropped as outliers: {dropped}\n'
                    + yaml.safe_dump(data, sort_keys=False))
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
