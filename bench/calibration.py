"""Benchmark of the checkerboard calibration on 18 real photographs, against the old behaviour.

Input: ../shared/real_checkerboards/left01.jpg ... left18.jpg beside the repository (one real
640x480 camera, 6 x 5 inner corners, 30 mm squares). Two sets: the photos as they are, and the
same photos downscaled to 202x151 (cv2.INTER_AREA: what a coarser sensor of the same optics
would record), where the corners are only 10-14 px apart.

On each set, in the same run:
- ``calibrate_checkerboard`` (weld_perception.calibration): cornerSubPix window scaled to each
  view's corner spacing, per-view reprojection errors, outlier views dropped by name;
- the baseline, the old behaviour: OpenCV's tutorial sequence (findChessboardCorners,
  cornerSubPix with a fixed 5 x 5 half-window, calibrateCamera on all views).
Both are scored against the reference calibration in ../shared/real_checkerboards/README.md
(copied below); for the small set the reference is scaled to 202x151.

Where ../shared is absent the JSON says so and the program exits 0. The last line printed is one
JSON object.

  tools/env.sh python bench/calibration.py
"""

from __future__ import annotations

import json
import pathlib
import sys
import time

import cv2
import numpy as np
from tqdm import tqdm

from weld_perception.calibration import board_points, calibrate_checkerboard

ROOT = pathlib.Path(__file__).resolve().parents[1]
REAL = ROOT / '..' / 'shared' / 'real_checkerboards'
BOARD = (6, 5)                 # inner corners (columns, rows)
SQUARE_M = 0.030               # [m]
FULL_SIZE = (640, 480)         # [px]
SMALL_SIZE = (202, 151)        # [px]
# Reference calibration of the 18 photos, from ../shared/real_checkerboards/README.md
# (OpenCV tutorial procedure with an 11x11 window, all 18 views, RMS 0.148 px) [px]:
REF_FX, REF_FY, REF_CX, REF_CY = 972.9, 972.3, 349.8, 235.5


def reference_for(size: tuple[int, int]) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) [px] of the reference camera for images resized to size (w, h)."""
    sx, sy = size[0] / FULL_SIZE[0], size[1] / FULL_SIZE[1]
    # resize maps pixel centres: u' + 0.5 = (u + 0.5) * s
    return (REF_FX * sx, REF_FY * sy, (REF_CX + 0.5) * sx - 0.5, (REF_CY + 0.5) * sy - 0.5)


def baseline(images: list[np.ndarray]) -> tuple[np.ndarray, float, int]:
    """The old behaviour: tutorial sequence, fixed 5 x 5 cornerSubPix half-window, all views.

    :return: (camera matrix (3, 3) [px], RMS [px], views used)
    """
    obj = board_points(BOARD, SQUARE_M)
    obj_points, img_points = [], []
    for image in images:
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        found, corners = cv2.findChessboardCorners(
            gray, BOARD, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not found:
            continue
        corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4))
        obj_points.append(obj)
        img_points.append(corners)
    rms, k, _, _, _ = cv2.calibrateCamera(obj_points, img_points,
                                          images[0].shape[1::-1], None, None)
    return k, float(rms), len(obj_points)


def errors(k: np.ndarray, size: tuple[int, int]) -> dict:
    """cx, cy errors [px] and the worse of the fx, fy errors [%] against the reference."""
    fx, fy, cx, cy = reference_for(size)
    return {'cx_error_px': round(abs(float(k[0, 2]) - cx), 3),
            'cy_error_px': round(abs(float(k[1, 2]) - cy), 3),
            'f_error_pct': round(100 * max(abs(k[0, 0] / fx - 1), abs(k[1, 1] / fy - 1)), 3),
            'fx': round(float(k[0, 0]), 2), 'fy': round(float(k[1, 1]), 2),
            'cx': round(float(k[0, 2]), 2), 'cy': round(float(k[1, 2]), 2)}


def run_set(images: list[np.ndarray], names: list[str], size: tuple[int, int]) -> dict:
    """Ours and the baseline on one set of views."""
    t0 = time.perf_counter()
    ours = calibrate_checkerboard(images, BOARD, SQUARE_M, names=names)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    k_base, rms_base, used_base = baseline(images)
    t_base = time.perf_counter() - t0
    return {'ours': {**errors(ours.camera_matrix, size), 'rms_px': round(ours.rms_px, 4),
                     'views_used': ours.views_used, 'views_dropped': ours.dropped_names,
                     'worst_used_view_px': round(max(v.rms_px for v in ours.views
                                                     if v.status == 'used'), 4),
                     'time_s': round(t_ours, 3)},
            'baseline': {**errors(k_base, size), 'rms_px': round(rms_base, 4),
                         'views_used': used_base, 'time_s': round(t_base, 3)}}


def main() -> int:
    paths = sorted(REAL.glob('left*.jpg')) if REAL.is_dir() else []
    if not paths:
        print(json.dumps({'skipped': f'{REAL.resolve()} is absent: no real checkerboard '
                                     'photographs to benchmark on'}))
        return 0
    images = [cv2.imread(str(p), cv2.IMREAD_COLOR) for p in tqdm(paths, desc='reading',
                                                                  disable=not sys.stderr.isatty())]
    names = [p.name for p in paths]
    full = run_set(images, names, FULL_SIZE)
    small_images = [cv2.resize(img, SMALL_SIZE, interpolation=cv2.INTER_AREA) for img in images]
    small = run_set(small_images, names, SMALL_SIZE)
    summary = {
        'views': len(images),
        'calibration_cx_error_px': full['ours']['cx_error_px'],
        'calibration_cy_error_px': full['ours']['cy_error_px'],
        'calibration_f_error_pct': full['ours']['f_error_pct'],
        'views_used': full['ours']['views_used'],
        'views_dropped': full['ours']['views_dropped'],
        'rms_px': full['ours']['rms_px'],
        'baseline_cx_error_px': full['baseline']['cx_error_px'],
        'baseline_cy_error_px': full['baseline']['cy_error_px'],
        'baseline_f_error_pct': full['baseline']['f_error_pct'],
        'baseline_rms_px': full['baseline']['rms_px'],
        'small_size': list(SMALL_SIZE),
        'small_f_error_pct': small['ours']['f_error_pct'],
        'small_cx_error_px': small['ours']['cx_error_px'],
        'small_cy_error_px': small['ours']['cy_error_px'],
        'small_views_used': small['ours']['views_used'],
        'small_views_dropped': small['ours']['views_dropped'],
        'small_baseline_f_error_pct': small['baseline']['f_error_pct'],
        'small_baseline_cx_error_px': small['baseline']['cx_error_px'],
        'small_baseline_cy_error_px': small['baseline']['cy_error_px'],
        'full': full, 'small': small,
        'reference': {'fx': REF_FX, 'fy': REF_FY, 'cx': REF_CX, 'cy': REF_CY,
                      'source': '../shared/real_checkerboards/README.md'},
        'goal': 'cx, cy within 2 px and fx, fy within 0.5 % of the reference',
    }
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
