"""Accuracy of a detected seam against ground truth, on the plate in base_link [m].

Pure module, used by the tests and bench/perception.py. The centreline error is measured across
the joint: for points sampled every ``step_px`` along the detected polyline, mapped onto the
plate, the distance to the true centreline, counting only points whose nearest true point lies
inside the true seam (an end that runs past the true end is the end-point error, reported
separately, not a centreline error).

Pixel scoring, for images without a metric camera (real photos, the hard set): ``line_match``
is the criterion of ../shared/real_seams/score.py (both truth points within 5 px, scaled to a
1280 px long side, of the detected line; direction within 5 deg), ``detection_correct`` applies
it to a detector's answer, ``reliability_table`` / ``precision_at`` say what confidence means.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from weld_geometry.polyline import project_to_polyline, resample_by_spacing


@dataclasses.dataclass(frozen=True)
class SeamError:
    """Errors of one detection [m]."""

    rms_m: float          # centreline RMS across the joint
    max_m: float          # centreline maximum across the joint
    end_m: float          # the larger of the two end-point distances
    coverage: float       # [0..1] share of the true seam the detection spans


def _nearest_on_polyline(points: np.ndarray, poly: np.ndarray):
    """Distance of each point to a polyline and the arc-length fraction [0..1] of its foot
    (kept for the detector tests that import it)."""
    proj = project_to_polyline(np.asarray(points, float), np.asarray(poly, float))
    return proj.distance, proj.fraction


def seam_error(polyline_px: np.ndarray, truth_base: np.ndarray, camera,
               step_px: float = 2.0) -> SeamError:
    """Errors [m] of a detected polyline (N, 2) [px] against the true seam (M, 3) [m]."""
    det = camera.pixel_to_plate(resample_by_spacing(np.asarray(polyline_px, float),
                                                    step_px))[:, :2]
    truth = np.asarray(truth_base, float)[:, :2]
    proj = project_to_polyline(det, truth)
    dist, s = proj.distance, proj.fraction
    interior = (s > 1e-6) & (s < 1 - 1e-6)
    across = dist[interior] if interior.any() else dist
    ends = det[[0, -1]]
    e1 = np.linalg.norm(ends - truth[[0, -1]], axis=1).max()
    e2 = np.linalg.norm(ends - truth[[-1, 0]], axis=1).max()
    s_ends = project_to_polyline(ends, truth).fraction
    return SeamError(rms_m=float(np.sqrt(np.mean(across ** 2))), max_m=float(across.max()),
                     end_m=float(min(e1, e2)), coverage=float(abs(s_ends[1] - s_ends[0])))


# --------------------------------------------------------------------------------------------
# the line criterion of ../shared/real_seams/score.py, one function for every set

TOL_PX_AT_1280 = 5.0       # [px] both truth points within this of the detected line, at 1280
TOL_DEG = 5.0              # [deg] direction tolerance


@dataclasses.dataclass(frozen=True)
class LineMatch:
    """A detection scored by the line criterion (pixels of the image scored)."""

    dist_px: float          # [px] the larger distance of the two truth points from the line
    angle_deg: float        # [deg] direction difference, 0..90
    tol_px: float           # [px] the distance tolerance at this image size
    ok: bool                # both within tolerance


def line_error(detected: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Largest distance [px] of the truth points from the detected line, and angle [deg].

    :param detected: [u1, v1, u2, v2] [px], two points of the detected seam (its ends)
    :param truth: [u1, v1, u2, v2] [px], two points on the true seam (need not be its ends)
    """
    x1, y1, x2, y2 = (float(v) for v in detected)
    n = float(np.hypot(x2 - x1, y2 - y1)) or 1e-9
    dist = max(abs((x2 - x1) * (y1 - py) - (x1 - px) * (y2 - y1)) / n
               for px, py in ((truth[0], truth[1]), (truth[2], truth[3])))
    ang_d = np.degrees(np.arctan2(y2 - y1, x2 - x1))
    ang_t = np.degrees(np.arctan2(truth[3] - truth[1], truth[2] - truth[0]))
    return float(dist), float(abs((ang_d - ang_t + 90) % 180 - 90))


def line_match(detected: np.ndarray, truth: np.ndarray, image_size: tuple[int, int],
               tol_px_at_1280: float = TOL_PX_AT_1280, tol_deg: float = TOL_DEG) -> LineMatch:
    """Score a detection as ../shared/real_seams/score.py does.

    Right when both truth points lie within ``tol_px_at_1280`` (scaled to the image's long
    side over 1280 px) of the detected line and its direction is within ``tol_deg``.

    :param detected: [u1, v1, u2, v2] [px] of the detection (a found seam's end points)
    :param truth: [u1, v1, u2, v2] [px], two points on the true seam centreline
    :param image_size: (width, height) [px] of the image
    """
    det = np.asarray(detected, float).ravel()
    lab = np.asarray(truth, float).ravel()
    if det.size != 4 or lab.size != 4:
        raise ValueError(f'line_match needs 4 numbers each, got {det.size} detected and '
                         f'{lab.size} truth values')
    tol = tol_px_at_1280 * max(image_size) / 1280.0
    dist, ang = line_error(det, lab)
    return LineMatch(dist_px=dist, angle_deg=ang, tol_px=tol, ok=dist <= tol and ang <= tol_deg)


def detection_correct(result, truth_line_px: np.ndarray | None,
                      image_size: tuple[int, int]) -> bool:
    """Whether one detector answer is right: a seam found and matching the truth line, or
    nothing found when there is no seam (truth_line_px None or empty).

    :param result: a SeamResult (``found``, ``endpoints_px``)
    """
    has_seam = truth_line_px is not None and len(truth_line_px) == 4
    if not has_seam:
        return not result.found
    if not result.found or len(result.endpoints_px) != 4:
        return False
    return line_match(result.endpoints_px, truth_line_px, image_size).ok


def reliability_table(confidences: np.ndarray, correct: np.ndarray,
                      edges: tuple[float, ...] = (0.0, 0.2, 0.4, 0.5, 0.6, 0.8, 0.9, 1.0)
                      ) -> list[dict]:
    """Per confidence bin [lo, hi): count and fraction correct (the last bin includes 1.0).

    :param confidences: (N,) [0..1] of the answers that said found
    :param correct: (N,) bool, whether each was right
    """
    conf = np.asarray(confidences, float)
    ok = np.asarray(correct, bool)
    rows = []
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        last = i == len(edges) - 2
        m = (conf >= lo) & ((conf <= hi) if last else (conf < hi))
        n = int(m.sum())
        rows.append({'lo': lo, 'hi': hi, 'count': n,
                     'fraction_correct': round(float(ok[m].mean()), 4) if n else None,
                     'mean_confidence': round(float(conf[m].mean()), 4) if n else None})
    return rows


def precision_at(confidences: np.ndarray, correct: np.ndarray, threshold: float = 0.5):
    """Of the found answers with confidence >= threshold, the fraction right (None if none)."""
    conf = np.asarray(confidences, float)
    ok = np.asarray(correct, bool)
    m = conf >= threshold
    return round(float(ok[m].mean()), 4) if m.any() else None
