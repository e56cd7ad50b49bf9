"""The result of a seam detector, and the codes it carries (pure: numpy only).

``SeamResult`` is what ``SeamDetector`` and ``PaperPipeline`` return for one image; a detector
never raises on a bad scene: ``found`` is False and ``reason`` says why. Orientation and joint
type codes are the generated ``weld_msgs/SeamPath`` constants, so they exist once.

Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel [px].
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
from weld_msgs.msg import SeamPath

ORIENTATION_UNKNOWN = SeamPath.ORIENTATION_UNKNOWN
ORIENTATION_HORIZONTAL = SeamPath.ORIENTATION_HORIZONTAL
ORIENTATION_VERTICAL = SeamPath.ORIENTATION_VERTICAL
ORIENTATION_OBLIQUE = SeamPath.ORIENTATION_OBLIQUE
ORIENTATION_CURVED = SeamPath.ORIENTATION_CURVED
JOINT_UNKNOWN = SeamPath.JOINT_UNKNOWN
JOINT_BUTT = SeamPath.JOINT_BUTT
JOINT_T = SeamPath.JOINT_T
ORIENTATION_NAMES = {ORIENTATION_UNKNOWN: 'unknown', ORIENTATION_HORIZONTAL: 'horizontal',
                     ORIENTATION_VERTICAL: 'vertical', ORIENTATION_OBLIQUE: 'oblique',
                     ORIENTATION_CURVED: 'curved'}
JOINT_NAMES = {JOINT_UNKNOWN: 'unknown', JOINT_BUTT: 'butt', JOINT_T: 't_joint'}


@dataclasses.dataclass
class SeamResult:
    """What a detector found in one image (all image quantities in full-resolution pixels)."""

    found: bool
    reason: str = ''                          # why nothing was found, or a note
    polyline_px: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros((0, 2)))   # (N, 2) [px] centreline, start to end
    gap_px: float = 0.0                       # [px] mean gap width
    orientation: int = ORIENTATION_UNKNOWN
    joint_type: int = JOINT_UNKNOWN
    confidence: float = 0.0                   # [0..1]
    edges_px: tuple[np.ndarray, np.ndarray] | None = None   # the two plate edges (N, 2) [px]
    branches_px: list[np.ndarray] = dataclasses.field(default_factory=list)  # T-joint stems
    detector: str = ''

    @property
    def endpoints_px(self) -> np.ndarray:
        """[u1, v1, u2, v2] [px] where the joint starts and ends (empty when not found)."""
        if not self.found or len(self.polyline_px) < 2:
            return np.zeros(0)
        return np.concatenate([self.polyline_px[0], self.polyline_px[-1]])

    @property
    def length_px(self) -> float:
        """[px] length along the polyline."""
        if len(self.polyline_px) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.polyline_px, axis=0).T)))

    @property
    def angle_deg(self) -> float:
        """Direction of the chord start -> end [deg] in the image, in [0, 180)."""
        if len(self.polyline_px) < 2:
            return float('nan')
        d = self.polyline_px[-1] - self.polyline_px[0]
        return float(np.degrees(np.arctan2(d[1], d[0])) % 180.0)

    def to_dict(self) -> dict:
        """JSON-ready summary (pixels)."""
        return {
            'found': bool(self.found),
            'reason': self.reason,
            'endpoints_px': [round(float(v), 2) for v in self.endpoints_px],
            'polyline_px': [[round(float(u), 2), round(float(v), 2)] for u, v in
                            self.polyline_px],
            'gap_px': round(float(self.gap_px), 3),
            'orientation': ORIENTATION_NAMES[self.orientation],
            'joint_type': JOINT_NAMES[self.joint_type],
            'confidence': round(float(self.confidence), 3),
            'detector': self.detector,
        }


def no_seam(reason: str, detector: str) -> SeamResult:
    """A result that says nothing was found, and why."""
    return SeamResult(found=False, reason=reason, detector=detector)


def classify_orientation(polyline_px: np.ndarray, straight_tol_px: float = 2.0,
                         axis_tol_deg: float = 10.0) -> int:
    """ORIENTATION_* of a polyline: CURVED when it leaves its chord by more than straight_tol."""
    if len(polyline_px) < 2:
        return ORIENTATION_UNKNOWN
    p0, p1 = polyline_px[0], polyline_px[-1]
    d = p1 - p0
    length = float(np.hypot(*d))
    if length == 0:
        return ORIENTATION_UNKNOWN
    rel = polyline_px - p0
    dev = np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / length
    if dev.max() > straight_tol_px:
        return ORIENTATION_CURVED
    angle = math.degrees(math.atan2(abs(d[1]), abs(d[0])))
    if angle <= axis_tol_deg:
        return ORIENTATION_HORIZONTAL
    if angle >= 90.0 - axis_tol_deg:
        return ORIENTATION_VERTICAL
    return ORIENTATION_OBLIQUE


def order_start_to_end(poly: np.ndarray) -> np.ndarray:
    """Start to end: left to right, or bottom to top for a seam within 45 deg of vertical."""
    d = poly[-1] - poly[0]
    if abs(d[0]) >= abs(d[1]):
        return poly if d[0] >= 0 else poly[::-1].copy()
    return poly if d[1] <= 0 else poly[::-1].copy()


def to_gray(image: np.ndarray) -> np.ndarray:
    """A uint8 (H, W) image from mono or BGR input."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3:
        return cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2GRAY)
    return image


def rescaled(result: SeamResult, factor: float) -> SeamResult:
    """A result in pixels of an image ``factor`` times larger (pixel centres kept)."""
    if factor == 1 or not result.found:
        return result

    def up(p):
        return (np.asarray(p, float) + 0.5) * factor - 0.5
    edges = None if result.edges_px is None else (up(result.edges_px[0]),
                                                  up(result.edges_px[1]))
    return dataclasses.replace(result, polyline_px=up(result.polyline_px),
                               gap_px=result.gap_px * factor, edges_px=edges,
                               branches_px=[up(b) for b in result.branches_px])
