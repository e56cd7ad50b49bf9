"""The annotated seam image, drawn like the paper's figures: the seam in red, plate edges, text.

Pure module (OpenCV): used by the seam_detector node (/weld/seam_image) and by ``weld-seam``.
"""

from __future__ import annotations

import cv2
import numpy as np

from weld_perception.seam_result import JOINT_NAMES, ORIENTATION_NAMES, SeamResult


def draw_overlay(image: np.ndarray, result: SeamResult, scale: float = 1.0,
                 extra: str = '') -> np.ndarray:
    """A bgr8 copy of image (resized by scale) with the detection drawn on it.

    Red: the seam centreline, with its start (circle) and end (square); green: the two plate
    edges; text: confidence, gap, orientation and joint type, or the reason for no seam.
    """
    img = np.asarray(image)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if scale != 1.0:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    else:
        img = img.copy()
    thick = max(1, int(round(2 * scale * max(img.shape[:2]) / 1024)))
    font = 0.5 * max(img.shape[:2]) / 640.0

    def pts(poly):
        return np.round((np.asarray(poly) + 0.5) * scale * 16 - 8).astype(np.int32).reshape(
            -1, 1, 2)

    if result.found:
        if result.edges_px is not None:
            for edge in result.edges_px:
                cv2.polylines(img, [pts(edge)], False, (0, 200, 0), max(1, thick // 2),
                              cv2.LINE_AA, shift=4)
        cv2.polylines(img, [pts(result.polyline_px)], False, (0, 0, 255), thick, cv2.LINE_AA,
                      shift=4)
        start, end = pts(result.polyline_px[[0, -1]]).reshape(2, 2) // 16
        cv2.circle(img, tuple(int(v) for v in start), 4 * thick, (0, 0, 255), thick)
        cv2.rectangle(img, tuple(int(v - 4 * thick) for v in end),
                      tuple(int(v + 4 * thick) for v in end), (0, 0, 255), thick)
        text = (f'seam {ORIENTATION_NAMES[result.orientation]} '
                f'{JOINT_NAMES[result.joint_type]}  confidence {result.confidence:.2f}  '
                f'gap {result.gap_px:.1f} px')
        colour = (0, 0, 255)
    else:
        text = f'no seam: {result.reason}'
        colour = (0, 165, 255)
    for k, line in enumerate([text] + ([extra] if extra else [])):
        org = (10, int(30 * font) + k * int(32 * font))
        cv2.putText(img, line, org, cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0),
                    3 * max(1, int(font)), cv2.LINE_AA)
        cv2.putText(img, line, org, cv2.FONT_HERSHEY_SIMPLEX, font, colour,
                    max(1, int(font)), cv2.LINE_AA)
    return img
