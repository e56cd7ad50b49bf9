"""The weld report from records of a weld executed exactly as planned (pure: no process, no
DDS): the executed error is the plan's own, the speed is the planned one, the arc time is the
torch's, and a run that never executed is refused with the reason."""

from __future__ import annotations

import json

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import Header
from weld_msgs.msg import ExecutionState, SeamPath, TorchState

from weld_geometry.arm_model import load_arm
from weld_kinematics.kinematics import inverse_position
from weld_kinematics.trajectory_planner import PlannerConfig, plan_weld
from weld_kinematics.trajectory_planner_node import plan_to_message
from weld_supervisor.errors import ReportError
from weld_supervisor.records import Records
from weld_supervisor.report import format_summary, write_report

T0_NS = 1_700_000_000 * 1_000_000_000     # wall clock of the trajectory start
SPEED = 0.02                              # [m/s]


def time_of(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seam_msg(points: np.ndarray, frame_id: str = 'base_link') -> SeamPath:
    return SeamPath(header=Header(stamp=time_of(T0_NS - 10**9), frame_id=frame_id), found=True,
                    points=[Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points],
                    confidence=0.9, frames_used=9)


@pytest.fixture(scope='module')
def weld():
    """Records of a 60 mm straight weld executed exactly as planned, and its seam."""
    arm = load_arm()
    n = 61
    seam = np.stack([np.linspace(0.20, 0.26, n), np.linspace(0.0, 0.0, n),
                     np.full(n, arm.plate_surface_z)], axis=-1)
    q_path = inverse_position(arm, seam + [0.0, 0.0, arm.contact_tip_to_work]).q
    plan = plan_weld(arm, q_path, PlannerConfig(), travel_speed=SPEED)
    stamp = time_of(T0_NS - 10**9)
    msg = plan_to_message(plan, arm, Header(stamp=stamp, frame_id='base_link'))
    records = Records()
    records.add_plan(msg)
    records.ground_truth = seam_msg(seam)
    for k, t in enumerate(plan.time):
        ns = T0_NS + int(round(t * 1e9))
        if k % 5 == 0:
            state = ExecutionState(header=Header(stamp=time_of(ns)),
                                   state=ExecutionState.STATE_EXECUTING,
                                   time_from_start=float(t), progress=float(t / plan.duration),
                                   plan_stamp=stamp)
            records.add_execution(state)
        records.add_joints(time_of(ns), plan.positions[k])
    for t, on in ((plan.arc_on_time, True), (plan.arc_off_time, False)):
        records.add_torch(TorchState(header=Header(stamp=time_of(T0_NS + int(t * 1e9))),
                                     state=TorchState.STATE_ARC_ON if on else
                                     TorchState.STATE_IDLE, arc_on=on))
    return records, seam_msg(seam), plan


def test_a_weld_executed_as_planned_reports_the_plan(weld, tmp_path):
    records, detected, plan = weld
    summary = write_report(records, detected, tmp_path / 'out', T0_NS - 1)
    assert summary['reference'] == 'ground truth'
    assert summary['executed_rms_mm'] < 0.05, summary
    assert summary['achieved_travel_speed_mm_s'] == pytest.approx(SPEED * 1e3, rel=0.02)
    assert summary['planned_travel_speed_mm_s'] == pytest.approx(SPEED * 1e3)
    assert summary['arc_on_s'] == pytest.approx(plan.arc_off_time - plan.arc_on_time, abs=1e-3)
    assert summary['seam_length_mm'] == pytest.approx(60.0, abs=0.1)
    assert summary['detection_rms_mm'] == pytest.approx(0.0, abs=1e-6)
    assert json.loads((tmp_path / 'out' / 'summary.json').read_text()) == summary
    assert (tmp_path / 'out' / 'report.png').stat().st_size > 10_000
    text = format_summary(summary)
    assert 'seam length          60.0 mm (confidence 0.90)' in text
    assert summary['seam_confidence'] == pytest.approx(0.9)
    assert 'vs ground truth' in text


def test_without_ground_truth_the_detected_seam_is_the_reference(weld, tmp_path):
    records, detected, _ = weld
    saved, records.ground_truth = records.ground_truth, None
    try:
        summary = write_report(records, detected, tmp_path, T0_NS - 1)
    finally:
        records.ground_truth = saved
    assert summary['reference'] == 'detected seam (no ground truth)'
    assert summary['detection_rms_mm'] is None
    assert 'no ground truth to compare with' in format_summary(summary)


def test_a_run_that_never_executed_is_refused_with_the_reason(weld, tmp_path):
    records, detected, _ = weld
    with pytest.raises(ReportError, match='never reported executing'):
        write_report(records, detected, tmp_path, T0_NS + 10**12)
    assert not (tmp_path / 'summary.json').exists()


def test_the_figure_image_comes_through_the_one_image_conversion():
    from sensor_msgs.msg import Image
    from weld_perception.image_conversion import fill_image_msg
    from weld_supervisor.report import _image_array
    bgr = np.zeros((4, 6, 3), np.uint8)
    bgr[..., 0] = 200                                   # blue
    rgb = _image_array(fill_image_msg(Image(), bgr, 'bgr8'))
    assert rgb.shape == (4, 6, 3) and (rgb[..., 2] == 200).all() and (rgb[..., 0] == 0).all()
    mono = _image_array(fill_image_msg(Image(), bgr[..., 0].copy(), 'mono8'))
    assert mono.shape == (4, 6)
    odd = Image(height=1, width=1, encoding='yuv422', step=2, data=b'\x00\x00')
    assert _image_array(odd) is None and _image_array(None) is None
