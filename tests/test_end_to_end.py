"""The whole stack over DDS between separate processes: bag -> seam -> joints -> trajectory ->
software servo bus and simulated welder, started by weld_stack.py as a user would."""

from __future__ import annotations

import json
import pathlib
import re
import subprocess
import sys
import time

import pytest

from weld_supervisor.background_run import BackgroundRun

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAGS = ROOT / 'bags'
NEGATIVE = ('no_joint', 'empty_table')
FAST = ['--travel-speed', '0.06', '--timeout', '90']

pytestmark = pytest.mark.e2e


def bundled_bags() -> list[pathlib.Path]:
    return sorted(BAGS.glob('*.mcap'))


def run_stack(*args, timeout: float = 150.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / 'weld_stack.py'), *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def started_pids(output: str) -> list[int]:
    return [int(p) for p in re.findall(r'started \S+ \(pid (\d+)\)', output)]


def assert_all_stopped(output: str):
    pids = started_pids(output)
    assert pids, output
    for pid in pids:
        assert not pathlib.Path(f'/proc/{pid}').exists() or \
            'zombie' in pathlib.Path(f'/proc/{pid}/status').read_text().lower(), \
            f'process {pid} still runs after the stack exited'


# Welded end to end: one bag of each kind of joint and image. vertical mirrors horizontal;
# oblique's scene, on raw images (horizontal_raw's path), is welded end to end by the tracking
# test through the live camera; all three are detected to ground truth in weld_perception's
# tests and bench (this keeps the suite under its 10 minutes).
WELDED = ('horizontal', 'curved', 'noisy_flash', 'narrow_gap', 't_joint')


def test_every_welded_bag_is_bundled():
    assert set(WELDED) <= {b.stem for b in bundled_bags()}


@pytest.mark.parametrize('bag', [b for b in bundled_bags() if b.stem in WELDED],
                         ids=lambda b: b.stem)
def test_the_torch_follows_the_ground_truth_seam(bag, tmp_path, check_travel_speed):
    record = ['--record', tmp_path / 'run.mcap'] if bag.stem == 'horizontal' else []
    result = run_stack('--bag', bag, '--report', tmp_path, *FAST, *record)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['reference'] == 'ground truth'
    assert summary['arc_on_s'] > 0.5 * summary['planned_arc_on_s']
    assert summary['executed_rms_mm'] < 0.5, summary
    assert summary['executed_max_mm'] < 1.5, summary
    check_travel_speed(summary)
    assert (tmp_path / 'report.png').stat().st_size > 10_000
    assert_all_stopped(result.stdout)
    if record:
        from weld_bags import BagReader
        reader = BagReader(tmp_path / 'run.mcap')
        assert reader.complete and reader.profile == 'ros2'
        counts = {name: info.message_count for name, info in reader.topics.items()}
        for topic in ('/weld/seam_path', '/weld/trajectory', '/joint_states',
                      '/weld/torch_state', '/camera/image_raw/compressed'):
            assert counts.get(topic, 0) > 0, counts


@pytest.mark.parametrize('bag', [BAGS / f'{n}.mcap' for n in NEGATIVE], ids=lambda b: b.stem)
def test_no_seam_no_weld(bag, tmp_path):
    result = run_stack('--bag', bag, '--report', tmp_path, '--timeout', '5')
    assert result.returncode == 4, result.stdout[-3000:] + result.stderr[-3000:]
    assert 'seam not found' in result.stdout
    assert 'starting the weld' not in result.stdout
    assert not (tmp_path / 'summary.json').exists()
    assert_all_stopped(result.stdout)


def test_a_seam_the_detector_is_not_sure_of_is_not_welded(tmp_path):
    """anfis_ik plans no seam below min_confidence: the run times out with nothing moved, and
    says why (here the bar is set above any confidence: the horizontal bag's seam is at 0.78)."""
    params = tmp_path / 'sure.yaml'
    params.write_text('anfis_ik:\n  ros__parameters:\n    min_confidence: 1.0\n')
    result = run_stack('--bag', BAGS / 'horizontal.mcap', '--params', params, '--report',
                       tmp_path, '--timeout', '5')
    assert result.returncode == 4, result.stdout[-3000:] + result.stderr[-3000:]
    assert 'no plan (anfis_ik: seam refused, nothing published: confidence 0.' in result.stdout
    assert 'no plan: anfis_ik: seam refused' in result.stderr
    assert '< min_confidence 1.00' in result.stderr
    assert 'starting the weld' not in result.stdout
    assert not (tmp_path / 'summary.json').exists()
    assert_all_stopped(result.stdout)


def test_the_bundled_bags_cover_every_layout():
    names = {b.stem for b in bundled_bags()}
    assert {'horizontal', 'vertical', 'oblique', 't_joint', 'curved', 'noisy_flash',
            *NEGATIVE} <= names, names


def test_refuses_to_start_on_a_missing_bag(tmp_path):
    result = run_stack('--bag', tmp_path / 'nope.mcap')
    assert result.returncode == 2
    assert 'nope.mcap: no such file' in result.stderr


def test_refuses_hardware_without_a_port():
    result = run_stack('--hardware')
    assert result.returncode == 2
    assert '--hardware needs --port' in result.stderr


def test_refuses_to_start_on_a_missing_calibration_file(tmp_path):
    missing = tmp_path / 'no_calibration.yaml'
    params = tmp_path / 'params.yaml'
    params.write_text(f"seam_detector:\n  ros__parameters:\n    calibration_file: '{missing}'\n")
    result = run_stack('--params', params, '--report', tmp_path / 'report')
    assert result.returncode == 2, result.stdout[-3000:] + result.stderr[-3000:]
    assert f'seam_detector calibration_file: calibration file {missing} does not exist' \
        in result.stderr
    assert started_pids(result.stdout + result.stderr) == []      # before any node started
    assert 'Traceback' not in result.stderr


def weld_until_the_arc_is_on(tmp_path, ros_context, torch_log):
    from weld_msgs.msg import TorchState
    from weld_msgs.qos import TORCH_STATE
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    ros_context.node.create_subscription(
        TorchState, TORCH_STATE, lambda m: torch_log.append((time.monotonic(), m)),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    stack = BackgroundRun(ROOT / 'weld_stack.py', tmp_path / 'weld_stack.log', '--bag',
                          BAGS / 'horizontal.mcap', '--report', tmp_path, '--travel-speed', '0.01',
                          '--timeout', '90')
    lit = ros_context.spin_until(lambda: any(m.arc_on for _, m in torch_log), timeout=90.0)
    assert lit, stack.output()[-3000:]
    return stack


def assert_arc_went_off_after(torch_log, fault_time: float):
    after = [m for t, m in torch_log if t >= fault_time]
    assert after, 'no torch state after the fault'
    assert not after[-1].arc_on
    assert not any(m.arc_on for m in after[1:])


def test_estop_mid_weld_ends_with_the_arc_off_and_every_process_stopped(tmp_path, ros_context):
    from std_msgs.msg import Bool
    from weld_msgs.qos import ESTOP, qos_for
    torch_log = []
    stack = weld_until_the_arc_is_on(tmp_path, ros_context, torch_log)
    estop = ros_context.node.create_publisher(Bool, ESTOP, qos_for(ESTOP))
    fault_time = time.monotonic()
    estop.publish(Bool(data=True))
    ros_context.spin_until(lambda: stack.popen.poll() is not None, timeout=60.0)
    code = stack.wait(30.0)
    out = stack.output()
    assert code == 3, out[-3000:]
    assert 'weld ESTOP' in out or 'weld ABORTED' in out
    assert_arc_went_off_after(torch_log, fault_time)
    assert_all_stopped(out)


def test_servo_lost_mid_weld_ends_with_the_arc_off_and_every_process_stopped(tmp_path,
                                                                             ros_context):
    from weld_sim.servo_bus_sim import control
    torch_log = []
    stack = weld_until_the_arc_is_on(tmp_path, ros_context, torch_log)
    fault_time = time.monotonic()
    control(stack.run_folder() / 'bus.sock', op='fault', id=2, fault='no_reply')
    ros_context.spin_until(lambda: stack.popen.poll() is not None, timeout=60.0)
    code = stack.wait(30.0)
    out = stack.output()
    assert code == 3, out[-3000:]
    assert 'servo 2' in out, out[-3000:]
    assert_arc_went_off_after(torch_log, fault_time)
    assert_all_stopped(out)


def test_a_camera_source_welds_against_the_detected_seam(tmp_path):
    """--camera with a video file (any source OpenCV opens): camera_node instead of a bag, and
    no ground truth, so the report measures against the detected seam and says so."""
    import cv2
    from weld_sim.scene_renderer import render_frame, scene_by_name
    spec = scene_by_name('vertical')
    video = tmp_path / 'cell.avi'
    frames = [render_frame(spec, k).image for k in range(6)]
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 10.0,
                             (frames[0].shape[1], frames[0].shape[0]))
    for frame in frames:
        writer.write(frame)
    writer.release()
    result = run_stack('--camera', video, '--report', tmp_path, *FAST)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert 'started camera_node' in result.stdout and 'bag_player' not in result.stdout
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['reference'] == 'detected seam (no ground truth)'
    assert summary['detection_rms_mm'] is None
    assert 'no ground truth to compare with' in result.stdout
    assert summary['executed_rms_mm'] < 0.5, summary
    assert_all_stopped(result.stdout)
