"""anfis_ik end to end: a real node process, SeamPath in, JointPath out over DDS."""

import pathlib
import subprocess
import sys

import numpy as np
import pytest

from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import forward_position

ROOT = pathlib.Path(__file__).resolve().parents[4]
PARAMS = ROOT / 'ros2_ws' / 'src' / 'weld_anfis' / 'config' / 'anfis_ik.yaml'
NODE = ROOT / 'ros2_ws' / 'install' / 'weld_anfis' / 'lib' / 'weld_anfis' / 'anfis_ik'


def seam_message(points, stamp_sec=1234, found=True, reason='', confidence=1.0):
    from geometry_msgs.msg import Point
    from weld_msgs.msg import SeamPath
    msg = SeamPath()
    msg.header.frame_id = 'base_link'
    msg.header.stamp.sec = stamp_sec
    msg.header.stamp.nanosec = 567
    msg.found = found
    msg.reason = reason
    msg.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points]
    msg.confidence = confidence
    return msg


def test_the_config_file_holds_the_table_defaults():
    from weld_node.parameters import config_file_problems

    from weld_anfis.node_parameters import ANFIS_IK
    assert config_file_problems(ANFIS_IK, PARAMS) == []


def test_refused_settings_exit_2_naming_the_parameter():
    out = subprocess.run([sys.executable, str(NODE), '--ros-args', '-p', 'refine_steps:=50'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert 'refine_steps = 50: out of range 0..20' in out.stderr


def test_help_answers():
    out = subprocess.run([sys.executable, str(NODE), '--help'], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0
    assert 'refine_steps [1]  integer, default 2, range 0..20' in out.stdout
    assert 'point_spacing [m]  double, default 0.001' in out.stdout
    assert '/weld/joint_path' in out.stdout


def start_anfis_ik(spawn, ros_context, refine_steps: int):
    """anfis_ik as a process and what it publishes, collected: (process, JointPath messages,
    DiagnosticArray messages)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from weld_msgs.msg import JointPath
    from weld_msgs.qos import DIAGNOSTICS, JOINT_PATH, qos_for

    node = spawn('node:weld_anfis/anfis_ik', '--ros-args', '--params-file', PARAMS,
                 '-p', f'refine_steps:={refine_steps}')
    got, diags = [], []
    ros_context.node.create_subscription(JointPath, JOINT_PATH, got.append, qos_for(JOINT_PATH))
    ros_context.node.create_subscription(DiagnosticArray, DIAGNOSTICS, diags.append,
                                         qos_for(DIAGNOSTICS))
    return node, got, diags


@pytest.mark.e2e
def test_seam_in_joint_path_out(spawn, ros_context):
    from diagnostic_msgs.msg import DiagnosticStatus
    from weld_msgs.msg import SeamPath
    from weld_msgs.qos import SEAM_PATH, qos_for

    arm = load_arm()
    node, got, diags = start_anfis_ik(spawn, ros_context, refine_steps=1)
    pub = ros_context.node.create_publisher(SeamPath, SEAM_PATH, qos_for(SEAM_PATH))
    assert ros_context.spin_until(lambda: pub.get_subscription_count() > 0, 60), node.output()

    def refused_with(text):
        return any(s.level == DiagnosticStatus.WARN and text in s.message
                   for d in diags for s in d.status)

    # A seam running off the trained volume: refused, with the coordinates, nothing published.
    pub.publish(seam_message([(0.20, 0.0, 0.0), (0.45, 0.0, 0.0)], stamp_sec=1))
    assert ros_context.spin_until(lambda: refused_with('outside the trained volume'), 30), \
        node.output()
    assert not got
    assert '(0.3610, 0.0000, 0.0150) m: outside the trained volume' in node.output()
    # found = false: ignored (shown on /diagnostics only).
    pub.publish(seam_message([], stamp_sec=2, found=False, reason='no lines'))
    assert ros_context.spin_until(lambda: any('no seam: no lines' in s.message
                                              for d in diags for s in d.status), 30)
    assert not got
    # A good seam: an L-shaped polyline over the plate.
    corners = [(0.18, -0.08, arm.plate_surface_z), (0.30, -0.08, arm.plate_surface_z),
               (0.30, 0.09, arm.plate_surface_z)]
    pub.publish(seam_message(corners, stamp_sec=1234))
    assert ros_context.spin_until(lambda: bool(got), 30), node.output()
    out = got[-1]
    assert out.header.stamp.sec == 1234 and out.header.stamp.nanosec == 567
    assert out.header.frame_id == 'base_link'
    assert list(out.joint_names) == arm.joint_names
    assert out.solver == 'anfis+dls(1)'
    n = len(out.points)
    assert n == len(out.targets) == len(out.position_error) == 291   # 290 mm at 1 mm
    q = np.array([p.positions for p in out.points])
    targets = np.array([(t.x, t.y, t.z) for t in out.targets])
    assert np.allclose(targets[0], np.add(corners[0], (0, 0, arm.contact_tip_to_work)))
    assert np.allclose(targets[-1], np.add(corners[-1], (0, 0, arm.contact_tip_to_work)))
    assert np.allclose(targets[:, 2], arm.torch_z)
    fk_err = np.linalg.norm(forward_position(arm, q) - targets, axis=1)
    assert np.allclose(fk_err, np.array(out.position_error), atol=1e-12)
    assert np.max(fk_err) < 1e-9
    assert node.alive()


def test_node_refuses_a_model_for_another_arm(tmp_path):
    import yaml
    arm_file = ROOT / 'ros2_ws' / 'src' / 'weld_geometry' / 'config' / 'arm.yaml'
    data = yaml.safe_load(arm_file.read_text())
    data['dh']['a3'] = 0.25
    other = tmp_path / 'other_arm.yaml'
    other.write_text(yaml.safe_dump(data))
    out = subprocess.run([sys.executable, str(NODE), '--ros-args', '-p',
                          f'arm_file:={other}'], capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert 'a3: model 0.22 vs arm 0.25' in out.stderr
    assert 'weld-anfis-train --arm-file' in out.stderr


class _Recorder:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(('info', text))

    def warning(self, text):
        self.lines.append(('warning', text))


def test_in_process_refusals_are_logged_once_and_nothing_is_published(ros_context):
    from weld_anfis.anfis_ik_node import AnfisIkNode
    from weld_msgs.msg import JointPath
    from weld_msgs.qos import JOINT_PATH, qos_for

    node = AnfisIkNode(context=ros_context.context)
    ros_context.executor.add_node(node)
    got = []
    ros_context.node.create_subscription(JointPath, JOINT_PATH, got.append, qos_for(JOINT_PATH))
    log = _Recorder()
    node.get_logger = lambda: log
    try:
        off = [(0.20, 0.0, 0.0), (0.45, 0.0, 0.0)]
        node._on_seam(seam_message(off))
        node._on_seam(seam_message([(0.20, 0.0, 0.0), (0.50, 0.05, 0.0)]))   # same kind
        node._on_seam(seam_message([], found=False, reason='no lines'))
        other_frame = seam_message(off)
        other_frame.header.frame_id = 'camera_optical_frame'
        node._on_seam(other_frame)
        warnings = [t for level, t in log.lines if level == 'warning']
        assert len(warnings) == 2, log.lines
        assert 'point 161 (0.3610, 0.0000, 0.0150) m: outside the trained volume' in warnings[0]
        assert "frame 'camera_optical_frame'" in warnings[1]
        assert node._counts == {'seams': 4, 'published': 0, 'refused': 3, 'not_found': 1,
                                'while_executing': 0}
        assert not ros_context.spin_until(lambda: bool(got), 0.5)
        # An accepted seam is published, and a later refusal is logged again.
        node._on_seam(seam_message([(0.20, 0.0, 0.0), (0.21, 0.0, 0.0)], stamp_sec=7))
        assert ros_context.spin_until(lambda: bool(got), 10)
        assert got[0].header.stamp.sec == 7 and len(got[0].points) == 11
        node._on_seam(seam_message(off))
        assert len([t for level, t in log.lines if level == 'warning']) == 3
    finally:
        ros_context.executor.remove_node(node)
        node.destroy_node()


@pytest.mark.parametrize('least', [0.5, 0.0])
def test_a_seam_the_detector_is_not_sure_of_is_not_planned(ros_context, least):
    """Below min_confidence nothing is published and the refusal names both numbers; NaN is
    refused at any setting; min_confidence 0 solves every found seam."""
    from rclpy.parameter import Parameter

    from weld_anfis.anfis_ik_node import AnfisIkNode
    from weld_msgs.msg import JointPath
    from weld_msgs.qos import JOINT_PATH, qos_for

    node = AnfisIkNode(context=ros_context.context,
                       parameter_overrides=[Parameter('min_confidence', value=least)])
    ros_context.executor.add_node(node)
    got = []
    ros_context.node.create_subscription(JointPath, JOINT_PATH, got.append, qos_for(JOINT_PATH))
    log = _Recorder()
    node.get_logger = lambda: log
    line = [(0.20, 0.0, 0.0), (0.21, 0.0, 0.0)]
    try:
        assert ros_context.spin_until(lambda: node.pub.get_subscription_count() > 0, 30)
        node._on_seam(seam_message(line, stamp_sec=1, confidence=float('nan')))
        node._on_seam(seam_message(line, stamp_sec=2, confidence=0.3))
        node._on_seam(seam_message(line, stamp_sec=3, confidence=0.5))
        assert ros_context.spin_until(lambda: bool(got) and got[-1].header.stamp.sec == 3, 10)
        assert node._counts['published'] == (1 if least else 2)     # JOINT_PATH keeps one
        warnings = [t for level, t in log.lines if level == 'warning']
        assert len(warnings) == 1 and 'confidence nan < min_confidence' in warnings[0]
        assert node._counts['refused'] == (2 if least else 1)
        node._on_seam(seam_message(line, stamp_sec=4, confidence=0.3))
        assert ('confidence 0.30 < min_confidence 0.50' in node._last['message']) == bool(least)
    finally:
        ros_context.executor.remove_node(node)
        node.destroy_node()


@pytest.mark.e2e
def test_no_seam_is_solved_while_a_weld_executes(spawn, ros_context):
    """The driver never switches plans mid-weld: a seam that comes while it executes is counted
    (/diagnostics while_executing), not solved; the first seam after the weld is."""
    from weld_msgs.msg import ExecutionState, SeamPath
    from weld_msgs.qos import EXECUTION_STATE, SEAM_PATH, qos_for

    arm = load_arm()
    node, got, diags = start_anfis_ik(spawn, ros_context, refine_steps=0)
    seams = ros_context.node.create_publisher(SeamPath, SEAM_PATH, qos_for(SEAM_PATH))
    states = ros_context.node.create_publisher(ExecutionState, EXECUTION_STATE,
                                               qos_for(EXECUTION_STATE))
    assert ros_context.spin_until(lambda: seams.get_subscription_count() > 0
                                  and states.get_subscription_count() > 0, 60), node.output()

    def counted(key):
        return max([int(kv.value) for d in diags for s in d.status for kv in s.values
                    if kv.key == key] or [0])

    states.publish(ExecutionState(state=ExecutionState.STATE_EXECUTING))
    assert ros_context.spin_until(lambda: 'a weld executes' in node.output(), 30), node.output()
    line = [(0.20, -0.05, arm.plate_surface_z), (0.28, 0.05, arm.plate_surface_z)]
    seams.publish(seam_message(line, stamp_sec=10))
    assert ros_context.spin_until(lambda: counted('while_executing') >= 1, 30), node.output()
    assert not got and counted('published') == 0
    states.publish(ExecutionState(state=ExecutionState.STATE_DONE))
    assert ros_context.spin_until(lambda: 'the weld has ended' in node.output(), 30)
    seams.publish(seam_message(line, stamp_sec=11))
    assert ros_context.spin_until(lambda: bool(got), 30), node.output()
    assert got[-1].header.stamp.sec == 11
