"""The seam detector of AL-Karkhi et al. 2022 as published: the baseline (pure: OpenCV, numpy).

Median filter, grayscale, top-hat (black for a dark gap, white for a bright bead), Otsu
binarisation and morphology, Canny, the 3 x 3 convolution line filters (horizontal, vertical,
+-45 deg) that pick the seam's orientation and suppress other edges, Hough lines; the seam is
the centreline between the two strongest parallel lines (the plate edges). It has no notion of
where the joint starts or ends, of curves, or of "no seam"; it is kept to measure the improved
detector against (bench/perception.py, ``weld-seam detect --paper``).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from weld_perception.seam_result import (JOINT_BUTT, SeamResult, classify_orientation,
                                         no_seam, to_gray)


@dataclasses.dataclass(frozen=True)
class PaperConfig:
    """Parameters of the paper's sequence (sizes in full-resolution pixels)."""

    median_ksize: int = 5             # [px] median filter against flash and spatter
    tophat_ksize: int = 31            # [px] top-hat structuring element
    polarity: str = 'dark'            # 'dark' gap (black top-hat) or 'bright' bead (white)
    morph_ksize: int = 3              # [px] opening/closing after binarisation
    canny_low: float = 50.0
    canny_high: float = 150.0
    hough_threshold: int = 120        # [votes]
    min_separation_px: float = 2.0    # [px] plate edges closer than this are one edge


# The classic 3 x 3 line detection masks (Gonzalez & Woods), one per orientation [deg].
LINE_MASKS = {
    0: np.array([[-1, -1, -1], [2, 2, 2], [-1, -1, -1]], np.float32),
    90: np.array([[-1, 2, -1], [-1, 2, -1], [-1, 2, -1]], np.float32),
    # image v points down: the main diagonal runs at +45 deg, the anti-diagonal at 135 deg
    45: np.array([[2, -1, -1], [-1, 2, -1], [-1, -1, 2]], np.float32),
    135: np.array([[-1, -1, 2], [-1, 2, -1], [2, -1, -1]], np.float32),
}


class PaperPipeline:
    """The seam detector of AL-Karkhi et al. 2022, step by step (the baseline)."""

    name = 'paper'

    def __init__(self, config: PaperConfig | None = None):
        self.config = config or PaperConfig()

    def detect(self, image: np.ndarray) -> SeamResult:
        """Run the paper's sequence on one image (mono or BGR) and return the seam."""
        cfg = self.config
        if image is None or np.size(image) == 0:
            return no_seam('empty image', self.name)
        filtered = cv2.medianBlur(np.ascontiguousarray(image), cfg.median_ksize)
        gray = to_gray(filtered)
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.tophat_ksize, cfg.tophat_ksize))
        op = cv2.MORPH_BLACKHAT if cfg.polarity == 'dark' else cv2.MORPH_TOPHAT
        tophat = cv2.morphologyEx(gray, op, kernel)
        _, binary = cv2.threshold(tophat, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        small = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.morph_ksize, cfg.morph_ksize))
        binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, small)
        binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, small)
        edges = cv2.Canny(binary, cfg.canny_low, cfg.canny_high)
        if not edges.any():
            return no_seam('no edges after top-hat and binarisation', self.name)
        # Line filter: the orientation whose mask responds most is the seam's; keep its edges.
        responses = {a: cv2.filter2D(edges.astype(np.float32) / 255.0, -1, m)
                     for a, m in LINE_MASKS.items()}
        energy = {a: float(np.maximum(r, 0).sum()) for a, r in responses.items()}
        best_angle = max(energy, key=energy.get)
        line_edges = ((responses[best_angle] > 0) & (edges > 0)).astype(np.uint8) * 255
        lines = cv2.HoughLines(line_edges, 1, np.pi / 180, cfg.hough_threshold)
        if lines is None:
            return no_seam(f'Hough found no line with {cfg.hough_threshold} votes', self.name)
        lines = lines.reshape(-1, 2)
        # Hough theta is the normal's angle: a line at image angle a has theta = a + 90 deg.
        normal = math.radians((best_angle + 90) % 180)
        dtheta = np.abs(((lines[:, 1] - normal) + np.pi / 2) % np.pi - np.pi / 2)
        lines = lines[dtheta < math.radians(25)]
        if len(lines) == 0:
            return no_seam(f'no Hough line along the line filter orientation {best_angle} deg',
                           self.name)
        first = lines[0]
        rho0, theta0 = float(first[0]), float(first[1])
        second = None
        for rho, theta in lines[1:]:
            # same direction: compare rho after aligning theta
            r = rho if abs(theta - theta0) < np.pi / 2 else -rho
            if abs(r - rho0) >= cfg.min_separation_px and abs(r - rho0) < cfg.tophat_ksize:
                second = (float(r), float(theta0))
                break
        h, w = gray.shape
        if second is None:
            centre_rho, gap = rho0, 0.0
        else:
            centre_rho, gap = 0.5 * (rho0 + second[0]), abs(second[0] - rho0)
        poly = clip_line(centre_rho, theta0, w, h)
        if poly is None:
            return no_seam('Hough line lies outside the image', self.name)
        edges_px = None
        if second is not None:
            a, b = clip_line(rho0, theta0, w, h), clip_line(second[0], theta0, w, h)
            if a is not None and b is not None:
                edges_px = (a, b)
        return SeamResult(found=True, polyline_px=poly, gap_px=gap,
                          orientation=classify_orientation(poly), joint_type=JOINT_BUTT,
                          confidence=1.0 if second is not None else 0.5, edges_px=edges_px,
                          detector=self.name)


def clip_line(rho: float, theta: float, width: int, height: int) -> np.ndarray | None:
    """The segment (2, 2) [px] of the Hough line (rho, theta) inside a width x height image."""
    c, s = math.cos(theta), math.sin(theta)
    pts = []
    if abs(s) > 1e-9:
        for u in (0.0, width - 1.0):
            v = (rho - u * c) / s
            if -1e-6 <= v <= height - 1 + 1e-6:
                pts.append((u, v))
    if abs(c) > 1e-9:
        for v in (0.0, height - 1.0):
            u = (rho - v * s) / c
            if -1e-6 <= u <= width - 1 + 1e-6:
                pts.append((u, v))
    pts = sorted(set((round(u, 6), round(v, 6)) for u, v in pts))
    if len(pts) < 2:
        return None
    return np.array([pts[0], pts[-1]], dtype=float)
