"""The report of a weld on plates that move (pure: no process, no DDS): each torch sample is
compared with the ground truth of its moment; a weld that followed the moving seam has the
plan's own error and the first plan the drift; one that did not, the drift."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import Header
from weld_msgs.msg import ExecutionState, SeamPath, TorchState, TrackingCorrection

from weld_geometry.arm_model import load_arm
from weld_kinematics.kinematics import inverse_position
from weld_kinematics.trajectory_planner import PlannerConfig, plan_weld
from weld_kinematics.trajectory_planner_node import plan_to_message
from weld_supervisor.records import Records
from weld_supervisor.report import format_summary, write_report
from weld_supervisor.tracking_report import ground_truth_index, signed_lateral

T0_NS = 1_700_000_000 * 1_000_000_000
SPEED = 0.02          # [m/s]
DRIFT = 0.002         # [m] the seam moves this far to the left (+y) by the weld's end


def time_of(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seam_msg(points: np.ndarray, ns: int) -> SeamPath:
    return SeamPath(header=Header(stamp=time_of(ns), frame_id='base_link'), found=True,
                    points=[Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points],
                    confidence=1.0, frames_used=1)


def drift_at(t: float, plan) -> float:
    """[m] lateral drift of the whole seam at plan time t: 0 before the arc, DRIFT at its end."""
    return DRIFT * float(np.clip((t - plan.arc_on_time) / (plan.weld_end_time - plan.arc_on_time),
                                 0.0, 1.0))


def records_of(followed: bool):
    """Records of a 60 mm weld along x while the seam drifts in +y; the joints either follow
    the drifting seam (tracking) or the plan made before it moved."""
    arm = load_arm()
    n = 61
    seam = np.stack([np.linspace(0.20, 0.26, n), np.zeros(n), np.full(n, arm.plate_surface_z)],
                    axis=-1)
    q_path = inverse_position(arm, seam + [0.0, 0.0, arm.contact_tip_to_work]).q
    plan = plan_weld(arm, q_path, PlannerConfig(), travel_speed=SPEED)
    stamp = time_of(T0_NS - 10**9)
    records = Records()
    records.add_plan(plan_to_message(plan, arm, Header(stamp=stamp, frame_id='base_link')))
    detected = seam_msg(seam, T0_NS - 10**9)
    records.add_ground_truth(seam_msg(seam, T0_NS - 2 * 10**9))
    from weld_geometry.forward_kinematics import forward_position
    planned_tool = forward_position(arm, plan.positions)
    for k, t in enumerate(plan.time):
        ns = T0_NS + int(round(t * 1e9))
        drift = drift_at(t, plan)
        if k % 3 == 0:
            records.add_ground_truth(seam_msg(seam + [0.0, drift, 0.0], ns))
        if k % 5 == 0:
            records.add_execution(ExecutionState(
                header=Header(stamp=time_of(ns)), state=ExecutionState.STATE_EXECUTING,
                time_from_start=float(t), progress=float(t / plan.duration), plan_stamp=stamp))
        q = plan.positions[k]
        if followed and plan.weld_start_time <= t <= plan.weld_end_time:
            q = inverse_position(arm, (planned_tool[k] + [0.0, drift, 0.0])[None]).q[0]
        records.add_joints(time_of(ns), q)
    for t, on in ((plan.arc_on_time, True), (plan.arc_off_time, False)):
        records.add_torch(TorchState(header=Header(stamp=time_of(T0_NS + int(t * 1e9))),
                                     state=TorchState.STATE_ARC_ON if on else
                                     TorchState.STATE_IDLE, arc_on=on))
    if followed:
        records.run_id = ''
        records.add_correction(TrackingCorrection(
            header=Header(stamp=time_of(T0_NS)), accepted=True, time_from_start=5.0,
            applied_offset=0.001, latency=0.012))
        records.add_tracked(SeamPath(header=Header(stamp=time_of(T0_NS)), found=False,
                                     reason='flash frame rejected: brightness 2.1 x'))
    return records, detected


def test_a_weld_that_follows_the_moving_seam_has_the_plan_error_and_the_first_plan_the_drift(
        tmp_path):
    records, detected = records_of(followed=True)
    summary = write_report(records, detected, tmp_path, T0_NS - 1)
    assert summary['executed_rms_mm'] < 0.02, summary
    assert summary['seam_moved_mm'] == pytest.approx(DRIFT * 1e3, abs=0.05)
    tracking = summary['tracking']
    assert tracking['first_plan_max_mm'] == pytest.approx(DRIFT * 1e3, abs=0.05)
    assert tracking['first_plan_rms_mm'] > 10 * summary['executed_rms_mm']
    assert tracking['corrections_accepted'] == 1 and tracking['flash_frames_rejected'] == 1
    assert tracking['correction_latency_p50_ms'] == pytest.approx(12.0)
    assert summary['detection_rms_mm'] == pytest.approx(0.0, abs=1e-6)  # vs the truth then
    text = format_summary(summary)
    assert 'without tracking' in text and 'flash rejected 1' in text
    assert (tmp_path / 'report.png').stat().st_size > 10_000
    lines = (tmp_path / 'corrections.jsonl').read_text().splitlines()
    assert len(lines) == 1 and '"applied_offset": 0.001' in lines[0]


def test_a_weld_that_does_not_follow_has_the_drift_as_its_error(tmp_path):
    records, detected = records_of(followed=False)
    summary = write_report(records, detected, tmp_path, T0_NS - 1)
    assert summary['executed_max_mm'] == pytest.approx(DRIFT * 1e3, abs=0.05)
    assert 'tracking' not in summary
    assert 'seam moved' in format_summary(summary)


def test_the_ground_truth_of_a_moment_is_the_newest_at_or_before_it():
    stamps = np.array([10, 20, 30])
    assert list(ground_truth_index(stamps, np.array([5, 10, 15, 20, 35]))) == [0, 0, 0, 1, 2]


def test_lateral_offsets_are_positive_left_of_travel():
    path = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert signed_lateral(np.array([[0.5, 0.1], [0.5, -0.2]]), path) == pytest.approx([0.1, -0.2])
