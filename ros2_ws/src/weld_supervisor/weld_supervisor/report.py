"""The report of one weld: what was planned, what the servos really did, how far the torch tip
was from the seam, and when the arc was on. Writes summary.json and report.png.

The executed error is the distance from each measured tool position (FK of the joint positions
read back from the servos, /joint_states) to the ground-truth seam (/ground_truth/seam from the
bag, or the live simulated camera's, which moves with the plates: each sample is compared with
the ground truth of its moment, see tracking_report) raised to the contact-tip height, over the
weld segment [weld_start_time, weld_end_time] of the executed trajectory. Without ground truth
(a live camera) the detected seam stands in, and the summary says so. A run that tracked the
seam during the weld also gets the error of the first plan (what an untracked weld executes)
and what the corrections did.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import forward_position
from weld_geometry.path_metrics import quantization_floor_rms
from weld_geometry.polyline import distance_to_polyline, project_to_polyline
from weld_msgs.msg import ExecutionState, SeamPath

from weld_supervisor.errors import ReportError
from weld_supervisor.records import Records, stamp_ns
from weld_supervisor.tracking_report import analyse_moving, ground_truth_index, tracking_summary

EXECUTING_OR_AFTER = (ExecutionState.STATE_EXECUTING, ExecutionState.STATE_DONE)
MOVED_MM = 0.05      # [mm] a ground truth that moved more than this gets the bottom row


def _seconds(duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


def _points(seam) -> np.ndarray:
    return np.array([[p.x, p.y, p.z] for p in seam.points], dtype=float).reshape(-1, 3)


def arc_on_seconds(torch: list[tuple[int, int, bool]],
                   relay_switches: list[tuple[int, int, bool]],
                   started_at_ns: int) -> tuple[float | None, str]:
    """[s] the arc was on since started_at_ns, and where that comes from.

    relay_guard's log of the trigger relay (relay 1) at the board comes first: it also holds
    the openings the driver could not report (it was killed with the arc on). Without it, the
    driver's TorchState messages; when they end with the arc on, its end is unknown: None.
    """
    trigger = [(t, on) for t, relay, on in relay_switches if relay == 1]
    if trigger:
        total, since = 0.0, None
        for t, on in trigger:
            if on and since is None:
                since = max(t, started_at_ns)
            elif not on and since is not None:
                total += max(0, t - since) * 1e-9
                since = None
        if since is None:
            return total, 'relay_guard'
    if torch and torch[-1][2]:
        return None, 'torch state (ends with the arc on: its end is unknown)'
    total = 0.0
    for (t0, _, on), (t1, _, _) in zip(torch, torch[1:]):
        if on and t0 >= started_at_ns:
            total += (t1 - t0) * 1e-9
    return total, 'torch state'


def analyse(records: Records, weld_seam: SeamPath, started_at_ns: int) -> dict:
    """Everything the report shows, as arrays and numbers; raises ReportError when unable."""
    arm = load_arm()
    with records.lock:
        execution = [e for e in records.execution if e[0] >= started_at_ns]
        joints = list(records.joint_states)
        torch = list(records.torch)
        trajectories = dict(records.trajectories)
        ground_truth = records.ground_truth
        ground_truths = list(records.ground_truths)
        corrections = list(records.corrections)
        tracked = list(records.tracked)
        seam_image = records.seam_image
    running = [e for e in execution if e[1] in EXECUTING_OR_AFTER]
    if not running:
        raise ReportError('the driver never reported executing a trajectory')
    plan_stamp = running[0][4]
    plan = trajectories.get(plan_stamp)
    if plan is None:
        raise ReportError('the executed trajectory was not received by the monitor')
    executing = np.array([(e[0], e[2]) for e in running
                          if e[4] == plan_stamp and e[1] == ExecutionState.STATE_EXECUTING])
    if len(executing) < 2:
        raise ReportError('too few execution-state messages to place the joint states in time')

    # Joint states -> time from trajectory start, through the driver's execution states.
    js_t = np.array([j[0] for j in joints], dtype=float)
    js_q = np.array([j[1][:3] for j in joints], dtype=float).reshape(-1, 3)
    inside = (js_t >= executing[0, 0]) & (js_t <= executing[-1, 0])
    js_t, js_q = js_t[inside], js_q[inside]
    tfs = np.interp(js_t, executing[:, 0].astype(float), executing[:, 1])
    weld = (tfs >= plan.weld_start_time) & (tfs <= plan.weld_end_time)
    if weld.sum() < 10:
        raise ReportError(f'only {int(weld.sum())} joint states inside the weld segment')
    tool = forward_position(arm, js_q)

    planned_t = np.array([_seconds(p.time_from_start) for p in plan.trajectory.points])
    planned_q = np.array([list(p.positions)[:3] for p in plan.trajectory.points])
    planned_tool = forward_position(arm, planned_q)
    planned_weld = (planned_t >= plan.weld_start_time) & (planned_t <= plan.weld_end_time)

    moving = None
    if ground_truths:            # every ground truth heard, each sample against its moment's
        moving = analyse_moving(ground_truths, arm.contact_tip_to_work, js_t, tool, tfs,
                                planned_t, planned_tool, planned_weld, weld)
        error, along = moving['error'][weld], moving['along'][weld]
        at_detection = ground_truth_index(moving['stamps'], np.array([stamp_ns(
            weld_seam.header.stamp)]))[0]
        truth = moving['truths'][at_detection]          # the seam when it was detected
        reference = truth + [0.0, 0.0, arm.contact_tip_to_work]
        reference_name = 'ground truth'
    elif ground_truth is not None and ground_truth.found and len(ground_truth.points) >= 2:
        truth = _points(ground_truth)
        reference = truth + [0.0, 0.0, arm.contact_tip_to_work]
        reference_name = 'ground truth'
    else:
        reference = _points(weld_seam) + [0.0, 0.0, arm.contact_tip_to_work]
        reference_name = 'detected seam (no ground truth)'
    if moving is None:
        projection = project_to_polyline(tool[weld], reference)
        error, along = projection.distance, projection.arc_length
    speed = float(np.polyfit((js_t[weld] - js_t[weld][0]) * 1e-9, along, 1)[0])

    with records.lock:
        relay_switches = list(records.relay_switches)
    arc_on_s, arc_source = arc_on_seconds(torch, relay_switches, started_at_ns)
    floor = quantization_floor_rms(arm, planned_q[planned_weld], planned_tool[planned_weld])
    detected = _points(weld_seam)
    detection_rms_mm = None      # unknown without ground truth
    if reference_name == 'ground truth':
        detection_error = distance_to_polyline(detected, truth)
        detection_rms_mm = round(float(np.sqrt(np.mean(detection_error ** 2))) * 1e3, 4)
    summary_tracking = None
    if corrections or tracked:
        summary_tracking = tracking_summary(corrections, tracked, moving, weld)
    return {
        'moving': moving, 'corrections': corrections, 'tracking': summary_tracking,
        'arm': arm, 'plan': plan, 'reference': reference, 'reference_name': reference_name,
        'tool': tool, 'tfs': tfs, 'weld': weld, 'js_q': js_q, 'error': error, 'along': along,
        'planned_tool': planned_tool, 'planned_weld': planned_weld, 'planned_t': planned_t,
        'torch': torch, 'executing': executing, 'seam_image': seam_image, 'detected': detected,
        'summary': {
            'seam_length_mm': round(plan.seam_length * 1e3, 3),
            'seam_confidence': round(float(weld_seam.confidence), 3),   # P(right) welded on
            'planned_travel_speed_mm_s': round(plan.travel_speed * 1e3, 4),
            'achieved_travel_speed_mm_s': round(speed * 1e3, 4),
            'arc_on_s': round(arc_on_s, 3) if arc_on_s is not None else None,
            'arc_on_source': arc_source,
            'planned_arc_on_s': round(plan.arc_off_time - plan.arc_on_time, 3),
            'executed_rms_mm': round(float(np.sqrt(np.mean(error ** 2))) * 1e3, 4),
            'executed_max_mm': round(float(np.max(error)) * 1e3, 4),
            'quantization_floor_rms_mm': round(floor * 1e3, 4),
            'detection_rms_mm': detection_rms_mm,
            'reference': reference_name,
            'weld_samples': int(weld.sum()),
            'solver_note': plan.note,
            **({'seam_moved_mm': moving['moved_mm']} if moving is not None else {}),
            **({'tracking': summary_tracking} if summary_tracking is not None else {}),
        },
    }


def _image_array(msg) -> np.ndarray | None:
    """The annotated image for matplotlib: (H, W) mono or (H, W, 3) RGB; None when there is none
    or it cannot be converted (weld_perception.image_conversion names why; not worth a report
    failure)."""
    if msg is None:
        return None
    from weld_perception.errors import ImageConversionError
    from weld_perception.image_conversion import image_to_array, to_bgr8
    try:
        pixels = image_to_array(msg)
        return pixels if pixels.ndim == 2 else to_bgr8(pixels, msg.encoding)[..., ::-1]
    except ImageConversionError:
        return None


def load_plotting():
    """matplotlib.pyplot on the Agg backend (imported on first use: ~1 s)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def write_figure(result: dict, path: pathlib.Path) -> None:
    plt = load_plotting()
    moving = result['moving']
    rows = 3 if moving is not None and (result['tracking'] is not None
                                        or moving['moved_mm'] > MOVED_MM) else 2
    fig, axes = plt.subplots(rows, 2, figsize=(14, 5 * rows))
    ax = axes[0, 0]
    img = _image_array(result['seam_image'])
    if img is not None:
        ax.imshow(img, cmap='gray' if img.ndim == 2 else None)
        ax.set_title('camera image and detected seam (/weld/seam_image)')
    else:
        ax.text(0.5, 0.5, 'no annotated image received', ha='center')
    ax.axis('off')

    ax = axes[0, 1]
    ref, tool, weld = result['reference'], result['tool'], result['weld']
    pt = result['planned_tool']
    ax.plot(ref[:, 1] * 1e3, ref[:, 0] * 1e3, 'k-', lw=3, alpha=0.3,
            label=result['reference_name'])
    ax.plot(pt[:, 1] * 1e3, pt[:, 0] * 1e3, 'b--', lw=1, label='planned (whole trajectory)')
    ax.plot(tool[weld, 1] * 1e3, tool[weld, 0] * 1e3, 'r.', ms=2,
            label='executed (FK of measured joints)')
    ax.set_xlabel('base_link y [mm]')
    ax.set_ylabel('base_link x [mm]')
    ax.invert_xaxis()
    ax.set_aspect('equal', adjustable='datalim')
    ax.legend(loc='best', fontsize=8)
    ax.set_title('tool path in base_link (seen from above)')

    ax = axes[1, 0]
    s = result['summary']
    order = np.argsort(result['along'])
    ax.plot(result['along'][order] * 1e3, result['error'][order] * 1e3, 'r-', lw=0.8)
    ax.axhline(s['executed_rms_mm'], color='r', ls=':', label=f"RMS {s['executed_rms_mm']} mm")
    ax.axhline(s['quantization_floor_rms_mm'], color='g', ls='--',
               label=f"servo resolution floor {s['quantization_floor_rms_mm']} mm")
    ax.set_xlabel('position along the seam [mm]')
    ax.set_ylabel('distance of the torch tip from the seam [mm]')
    ax.legend(fontsize=8)
    ax.set_title(f"executed error vs {result['reference_name']}")

    ax = axes[1, 1]
    plan = result['plan']
    names = list(plan.trajectory.joint_names) or ['q1', 'q2', 'q3']
    for k in range(3):
        line, = ax.plot(result['planned_t'], np.array([list(p.positions)[k] for p in
                                                       plan.trajectory.points]), lw=0.8,
                        ls='--')
        ax.plot(result['tfs'], result['js_q'][:, k], color=line.get_color(), lw=1.5,
                label=f'{names[k]} measured')
    ax.axvspan(plan.arc_on_time, plan.arc_off_time, color='orange', alpha=0.2,
               label='arc on (planned)')
    ax.set_xlabel('time from trajectory start [s]')
    ax.set_ylabel('joint angle [rad] (dashed: planned)')
    ax.legend(fontsize=8)
    ax.set_title(f"joints and arc; arc on {s['arc_on_s']} s")
    if rows == 3:
        _moving_seam_axes(result, axes[2, 0], axes[2, 1])
    fig.suptitle(f"weld report: seam {s['seam_length_mm']} mm at "
                 f"{s['achieved_travel_speed_mm_s']} mm/s, executed RMS {s['executed_rms_mm']} "
                 f"mm, max {s['executed_max_mm']} mm")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _moving_seam_axes(result: dict, ax_offset, ax_error) -> None:
    """Bottom row of a weld on plates that moved: where the seam went and where the torch went,
    both relative to the first plan, and the error with and without tracking."""
    moving, weld = result['moving'], result['weld']
    along = moving['along'][weld] * 1e3
    order = np.argsort(along)
    ax_offset.plot(along[order], moving['gt_lateral'][weld][order] * 1e3, 'k-', lw=3,
                   alpha=0.3, label='ground truth when the torch was there')
    ax_offset.plot(along[order], moving['executed_lateral'][weld][order] * 1e3, 'r-', lw=1,
                   label='executed (FK of measured joints)')
    corrections = [c for c in result['corrections'] if c.accepted]
    if corrections:
        plan = result['plan']
        start = [c.time_from_start for c in corrections]
        ax_offset.plot((np.array(start) - plan.weld_start_time) * plan.travel_speed * 1e3,
                       [c.applied_offset * 1e3 for c in corrections], 'b.', ms=3,
                       label=f'corrections ({len(corrections)}), offset at hand-over')
    ax_offset.axhline(0.0, color='b', ls='--', lw=0.8, label='first plan')
    ax_offset.set_xlabel('position along the seam [mm]')
    ax_offset.set_ylabel('lateral offset from the first plan [mm] (left +)')
    ax_offset.legend(fontsize=8)
    ax_offset.set_title('the seam moved while it was welded')
    tracked = result['tracking'] is not None
    ax_error.plot(along[order], moving['error'][weld][order] * 1e3, 'r-', lw=0.8,
                  label='executed' + (' (tracking)' if tracked else ' (no tracking)'))
    ax_error.plot(along[order], moving['plan_error'][weld][order] * 1e3, 'b-', lw=0.8,
                  label='first plan, as planned (what no tracking executes)')
    ax_error.set_xlabel('position along the seam [mm]')
    ax_error.set_ylabel('distance of the torch tip from the moving seam [mm]')
    ax_error.legend(fontsize=8)
    ax_error.set_title('error against the ground truth of the moment')


def correction_record(msg) -> dict:
    """One TrackingCorrection as a line of corrections.jsonl (SI units, stamp in ns)."""
    return {'stamp_ns': stamp_ns(msg.header.stamp), 'accepted': msg.accepted,
            'reason': msg.reason, 'weld_ended': msg.weld_ended,
            'time_from_start': msg.time_from_start, 'measured_offset': msg.measured_offset,
            'applied_offset': msg.applied_offset, 'latency': msg.latency}


def write_report(records: Records, weld_seam: SeamPath, out_dir: pathlib.Path,
                 started_at_ns: int) -> dict:
    """Analyse the recorded weld, write summary.json and report.png into out_dir (and, when
    the seam was tracked, corrections.jsonl: every TrackingCorrection of the run)."""
    result = analyse(records, weld_seam, started_at_ns)
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'summary.json').write_text(json.dumps(result['summary'], indent=2) + '\n')
    if result['corrections']:
        (out_dir / 'corrections.jsonl').write_text(''.join(
            json.dumps(correction_record(c)) + '\n' for c in result['corrections']))
    write_figure(result, out_dir / 'report.png')
    return result['summary']


def format_summary(summary: dict) -> str:
    return '\n'.join([
        'weld summary',
        f"  seam length          {summary['seam_length_mm']:.1f} mm (confidence "
        f"{summary['seam_confidence']:.2f})",
        f"  travel speed         {summary['achieved_travel_speed_mm_s']:.3f} mm/s achieved, "
        f"{summary['planned_travel_speed_mm_s']:.3f} mm/s planned",
        (f"  arc on               {summary['arc_on_s']:.2f} s "
         f"(planned {summary['planned_arc_on_s']:.2f} s)"
         if summary['arc_on_s'] is not None else
         f"  arc on               unknown: {summary.get('arc_on_source', '')} "
         f"(planned {summary['planned_arc_on_s']:.2f} s)"),
        f"  tool-path error      RMS {summary['executed_rms_mm']:.3f} mm, "
        f"max {summary['executed_max_mm']:.3f} mm vs {summary['reference']}",
        f"  servo resolution     RMS floor {summary['quantization_floor_rms_mm']:.3f} mm",
        (f"  seam detection       RMS {summary['detection_rms_mm']:.3f} mm vs ground truth"
         if summary['detection_rms_mm'] is not None else
         '  seam detection       no ground truth to compare with'),
        *_tracking_lines(summary),
    ])


def _tracking_lines(summary: dict) -> list[str]:
    lines = []
    if summary.get('seam_moved_mm', 0.0) > MOVED_MM:
        lines.append(f"  seam moved           up to {summary['seam_moved_mm']:.2f} mm from the "
                     'first plan during the weld')
    tracking = summary.get('tracking')
    if tracking is None:
        return lines
    lines.append(f"  tracking             {tracking['corrections_accepted']} corrections "
                 f"(refused {tracking['corrections_refused']}), largest offset "
                 f"{tracking['max_applied_offset_mm']:.2f} mm, latency p50/p99 "
                 f"{tracking['correction_latency_p50_ms']}/"
                 f"{tracking['correction_latency_p99_ms']} ms")
    lines.append(f"  frames tracked       {tracking['tracked_frames']}, flash rejected "
                 f"{tracking['flash_frames_rejected']}, seam not found "
                 f"{tracking['tracking_lost_frames']}")
    if tracking.get('first_plan_rms_mm') is not None:
        lines.append(f"  without tracking     RMS {tracking['first_plan_rms_mm']:.3f} mm, max "
                     f"{tracking['first_plan_max_mm']:.3f} mm (the first plan vs the moving "
                     'seam)')
    if tracking['ended_by_tracking']:
        lines.append(f"  ended by tracking    {tracking['ended_by_tracking']}")
    return lines
