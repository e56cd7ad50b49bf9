"""The weld against a seam that moves: the error of the executed path and of the first plan
against the ground truth of the moment, the lateral offsets, and what tracking did (pure: no
rclpy; numpy arrays from the Records).

The ground truth moves while the plates are welded (the live simulated camera publishes it
with every frame). A torch-tip sample taken at wall time t is compared with the newest ground
truth stamped at or before t, raised to the contact-tip height. The first plan (the trajectory
as planned before the arc struck, without corrections) at the same plan time is what an
untracked weld would have executed (within the servo floor), so one tracked run gives both
errors; bench/tracking.py also runs the untracked weld itself.
"""

from __future__ import annotations

import numpy as np

from weld_geometry.polyline import project_to_polyline
from weld_msgs.tracking import END_OF_SEAM_PREFIX, FLASH_PREFIX


def ground_truth_index(stamps_ns: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    """For each time t_ns, the index of the newest ground truth stamped at or before it (the
    first one for times before it). stamps_ns must increase."""
    return np.clip(np.searchsorted(stamps_ns, t_ns, side='right') - 1, 0, len(stamps_ns) - 1)


def distance_to_moving(points: np.ndarray, index: np.ndarray,
                       references: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] of each point to its own reference polyline (references[index[k]]) and the
    arc length [m] of its foot along it."""
    distance = np.empty(len(points))
    along = np.empty(len(points))
    for i in np.unique(index):
        rows = index == i
        projection = project_to_polyline(points[rows], references[i])
        distance[rows] = projection.distance
        along[rows] = projection.arc_length
    return distance, along


def signed_lateral(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Signed distance [m] in the plate plane of each point from path (N >= 2, ordered in the
    travel direction): positive left of travel, as TrackingCorrection's offsets."""
    path_xy = np.asarray(path, float)[:, :2]
    projection = project_to_polyline(np.asarray(points, float)[:, :2], path_xy)
    seg = np.clip(projection.segment, 0, len(path_xy) - 2)
    tangent = path_xy[seg + 1] - path_xy[seg]
    rel = np.asarray(points, float)[:, :2] - projection.foot
    sign = np.sign(tangent[:, 0] * rel[:, 1] - tangent[:, 1] * rel[:, 0])
    return projection.distance * np.where(sign == 0, 1.0, sign)


def _rms_mm(values: np.ndarray) -> float:
    return round(float(np.sqrt(np.mean(values ** 2))) * 1e3, 4) if len(values) else None


def _percentile_ms(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)) * 1e3, 2) if values else None


def analyse_moving(ground_truths: list[tuple[int, list]], ctwd: float, js_t: np.ndarray,
                   tool: np.ndarray, tfs: np.ndarray, planned_t: np.ndarray,
                   planned_tool: np.ndarray, planned_weld: np.ndarray,
                   weld: np.ndarray) -> dict:
    """Errors of the executed and of the first-plan tool positions against the ground truth
    of the moment.

    :param ground_truths: (stamp_ns, points [m]) in arrival order, plate plane
    :param ctwd: [m] contact tip to work distance (the reference is raised by it)
    :param js_t: (K,) [ns] wall time of each executed sample; tool: (K, 3) [m] its FK
    :param tfs: (K,) [s] plan time of each sample; planned_t (P,) [s], planned_tool (P, 3) [m]
    :param planned_weld: (P,) mask of the plan's weld segment
    :param weld: (K,) mask of the samples inside it (how far the seam moved is taken there)
    :return: per sample error, along, plan_error, gt_lateral, executed_lateral; moved_mm; the
        ground truths in stamp order (stamps [ns], truths (N, 3) [m])
    """
    order = np.argsort([g[0] for g in ground_truths], kind='stable')
    stamps = np.array([ground_truths[i][0] for i in order], dtype=np.int64)
    truths = [np.asarray(ground_truths[i][1], float) for i in order]
    references = [truth + [0.0, 0.0, ctwd] for truth in truths]
    index = ground_truth_index(stamps, js_t.astype(np.int64))
    error, along = distance_to_moving(tool, index, references)
    first_plan = np.stack([np.interp(tfs, planned_t, planned_tool[:, k]) for k in range(3)],
                          axis=-1)
    plan_error, _ = distance_to_moving(first_plan, index, references)
    plan_path = planned_tool[planned_weld]
    # Where the seam was, relative to the first plan, at the foot of each sample's projection.
    gt_points = np.empty_like(tool)
    for i in np.unique(index):
        rows = index == i
        gt_points[rows] = project_to_polyline(tool[rows], references[i]).foot
    gt_lateral = signed_lateral(gt_points, plan_path)
    return {
        'error': error, 'along': along, 'plan_error': plan_error, 'gt_lateral': gt_lateral,
        'executed_lateral': signed_lateral(tool, plan_path),
        'moved_mm': (round(float(np.max(np.abs(gt_lateral[weld]))) * 1e3, 4)
                     if weld.any() else 0.0),
        'stamps': stamps, 'truths': truths,       # in stamp order, plate plane
    }


def tracking_summary(corrections: list, tracked: list[tuple[int, bool, str]],
                     moving: dict | None, weld: np.ndarray) -> dict:
    """The tracking keys of summary.json: corrections accepted and refused, their latency, the
    largest applied offset, flash frames rejected, how the weld ended if tracking ended it, and
    with a moving ground truth the errors with and without tracking.

    :param corrections: TrackingCorrection messages of the run, in arrival order
    :param tracked: (stamp_ns, found, reason) of every seam measured during the weld
    :param moving: analyse_moving's result, or None without ground truth
    :param weld: mask of the samples inside the weld segment (for the errors)
    """
    accepted = [c for c in corrections if c.accepted]
    ended = [c for c in corrections if c.weld_ended]
    latencies = [c.latency for c in accepted if np.isfinite(c.latency) and c.latency >= 0]
    summary = {
        'corrections_accepted': len(accepted),
        'corrections_refused': len(corrections) - len(accepted),
        'correction_latency_p50_ms': _percentile_ms(latencies, 50),
        'correction_latency_p99_ms': _percentile_ms(latencies, 99),
        'max_applied_offset_mm': (round(max(abs(c.applied_offset) for c in accepted) * 1e3, 4)
                                  if accepted else 0.0),
        'tracked_frames': sum(1 for _, found, _ in tracked if found),
        'tracking_lost_frames': sum(1 for _, found, reason in tracked if not found and not
                                    reason.startswith((FLASH_PREFIX, END_OF_SEAM_PREFIX))),
        'end_of_seam_frames': sum(1 for _, found, reason in tracked
                                  if not found and reason.startswith(END_OF_SEAM_PREFIX)),
        'flash_frames_rejected': sum(1 for _, found, reason in tracked
                                     if not found and reason.startswith(FLASH_PREFIX)),
        'ended_by_tracking': ended[0].reason if ended else '',
    }
    if moving is not None:
        summary.update({
            'seam_moved_mm': moving['moved_mm'],
            'first_plan_rms_mm': _rms_mm(moving['plan_error'][weld]),
            'first_plan_max_mm': (round(float(np.max(moving['plan_error'][weld])) * 1e3, 4)
                                  if weld.any() else None),
        })
    return summary
