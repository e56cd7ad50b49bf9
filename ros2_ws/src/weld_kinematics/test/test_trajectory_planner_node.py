"""The trajectory_planner node: in a private rclpy context, and as a real process over DDS."""

import pathlib
import subprocess
import sys

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Path
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectoryPoint
from weld_msgs.msg import JointPath, WeldTrajectory
from weld_msgs.qos import DIAGNOSTICS, JOINT_PATH, TOOL_PATH, TRAJECTORY, qos_for

from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import forward_position
from weld_kinematics.kinematics import inverse_position
from weld_kinematics.trajectory_planner import PARAMETERS, plan_weld
from weld_kinematics.trajectory_planner_node import (TrajectoryPlannerNode, plan_to_message,
                                                     tool_path_indices)

CONFIG_FILE = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'trajectory_planner.yaml'


def seam_joint_path(arm, length=0.05, stamp=(12, 345), travel_speed=0.0, order=None):
    n = int(round(length / 0.001)) + 1
    p = np.stack([np.linspace(0.2, 0.2 + length, n), np.linspace(-0.02, 0.02, n),
                  np.full(n, arm.torch_z)], axis=-1)
    q = inverse_position(arm, p).q
    order = order or [0, 1, 2]
    msg = JointPath()
    msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
    msg.header.frame_id = 'base_link'
    msg.joint_names = [arm.joint_names[k] for k in order]
    msg.points = [JointTrajectoryPoint(positions=row[order].tolist()) for row in q]
    msg.targets = []
    msg.position_error = [0.0] * n
    msg.solver = 'closed-form'
    msg.travel_speed = travel_speed
    return msg, q


@pytest.fixture
def planner(ros_context):
    node = TrajectoryPlannerNode(context=ros_context.context)
    ros_context.executor.add_node(node)
    got = {'trajectory': [], 'path': []}
    ros_context.node.create_subscription(WeldTrajectory, TRAJECTORY, got['trajectory'].append,
                                         qos_for(TRAJECTORY))
    ros_context.node.create_subscription(Path, TOOL_PATH, got['path'].append, qos_for(TOOL_PATH))
    pub = ros_context.node.create_publisher(JointPath, JOINT_PATH, qos_for(JOINT_PATH))
    yield node, pub, got
    ros_context.executor.remove_node(node)
    node.destroy_node()


def test_a_joint_path_becomes_a_stamped_trajectory_and_tool_path(ros_context, planner):
    node, pub, got = planner
    arm = node.arm
    msg, q = seam_joint_path(arm, order=[2, 0, 1])   # names in another order: reordered
    pub.publish(msg)
    assert ros_context.spin_until(lambda: got['trajectory'] and got['path'], 20.0)
    traj = got['trajectory'][0]
    assert traj.header.stamp == msg.header.stamp and traj.header.frame_id == 'base_link'
    assert list(traj.trajectory.joint_names) == arm.joint_names
    expected = plan_weld(arm, q)
    assert len(traj.trajectory.points) == len(expected.time)
    assert traj.arc_on_time == pytest.approx(expected.arc_on_time)
    assert traj.weld_end_time == pytest.approx(expected.weld_end_time)
    assert traj.travel_speed == 0.008 and traj.requested_travel_speed == 0.008
    assert traj.seam_length == pytest.approx(expected.seam_length)
    assert traj.note == ''
    positions = np.array([p.positions for p in traj.trajectory.points])
    assert np.allclose(positions, expected.positions)
    assert np.array([len(p.velocities) == 3 == len(p.accelerations)
                     for p in traj.trajectory.points]).all()
    last = traj.trajectory.points[-1].time_from_start
    assert last.sec + last.nanosec * 1e-9 == pytest.approx(expected.duration)
    path = got['path'][0]
    assert path.header.stamp == msg.header.stamp and path.header.frame_id == 'base_link'
    xyz = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                    for p in path.poses])
    assert np.allclose(xyz[[0, -1]], forward_position(arm, arm.home_position))
    assert np.min(np.linalg.norm(xyz - forward_position(arm, q[-1]), axis=1)) < 0.002

    # The same path again (the detector publishes every frame): not planned again.
    pub.publish(msg)
    assert ros_context.spin_until(lambda: node._counts['unchanged'] == 1, 20.0)
    assert len(got['trajectory']) == 1
    # A changed travel speed is a new plan.
    msg.travel_speed = 0.004
    pub.publish(msg)
    assert ros_context.spin_until(lambda: len(got['trajectory']) == 2, 20.0)
    assert got['trajectory'][1].travel_speed == 0.004


def test_a_bad_path_is_refused_logged_once_and_nothing_published(ros_context, planner):
    node, pub, got = planner
    msg, _ = seam_joint_path(node.arm)
    msg.points[7].positions[1] = float('nan')
    for k in range(1, 4):   # depth-1 QoS: one at a time, so none is replaced in the queue
        pub.publish(msg)
        assert ros_context.spin_until(lambda: node._counts['refused'] == k, 20.0)
    assert got['trajectory'] == [] and got['path'] == []
    assert len(node._logged_reasons) == 1
    assert 'point 7: shoulder = nan' in node._last_refusal
    msg.joint_names = ['a', 'b', 'c']
    pub.publish(msg)
    assert ros_context.spin_until(lambda: node._counts['refused'] == 4, 20.0)
    assert 'not the arm joints' in node._last_refusal


def test_too_fast_a_request_is_lowered_and_noted(ros_context, planner):
    node, pub, got = planner
    msg, _ = seam_joint_path(node.arm, travel_speed=0.5)
    pub.publish(msg)
    assert ros_context.spin_until(lambda: got['trajectory'], 20.0)
    traj = got['trajectory'][0]
    assert traj.requested_travel_speed == 0.5 and traj.travel_speed < 0.5
    assert 'lowered' in traj.note


def test_parameters_are_described_and_validated(planner):
    node, _, _ = planner
    for name, spec in PARAMETERS.items():
        desc = node.describe_parameter(name)
        assert f'[{spec.unit}]' in desc.description
        assert desc.floating_point_range[0].from_value == spec.low
    assert node.describe_parameter('arm_file').read_only
    result = node.set_parameters([Parameter('travel_speed', value=5.0)])[0]
    assert not result.successful
    assert node.set_parameters([Parameter('travel_speed', value=0.01)])[0].successful
    assert node.config.travel_speed == 0.01


def test_message_conversion_and_tool_path_decimation():
    arm = load_arm()
    _, q = seam_joint_path(arm, 0.02)
    plan = plan_weld(arm, q)
    msg = plan_to_message(plan, arm, JointPath().header)
    times = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                      for p in msg.trajectory.points])
    assert np.allclose(times, plan.time, atol=1e-9)
    idx = tool_path_indices(plan.tool_path, 0.002)
    assert idx[0] == 0 and idx[-1] == len(plan.time) - 1
    steps = np.linalg.norm(np.diff(plan.tool_path[idx], axis=0), axis=1)
    assert np.all(steps < 0.002 + np.max(np.linalg.norm(np.diff(plan.tool_path, axis=0),
                                                        axis=1)) * 2)


def test_help_answers():
    out = subprocess.run([sys.executable, '-m', 'weld_kinematics.trajectory_planner_node',
                          '--help'], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    assert 'travel_speed [m/s]' in out.stdout and '/weld/trajectory' in out.stdout


def test_the_node_process_plans_over_dds(spawn, ros_context, wait_for_message):
    proc = spawn('node:weld_kinematics/trajectory_planner', '--ros-args', '--params-file',
                 CONFIG_FILE, '-p', 'travel_speed:=0.01')
    arm = load_arm()
    msg, _ = seam_joint_path(arm, stamp=(77, 8))
    pub = ros_context.node.create_publisher(JointPath, JOINT_PATH, qos_for(JOINT_PATH))
    pub.publish(msg)   # latched: the node gets it whenever it comes up
    traj = wait_for_message(TRAJECTORY, WeldTrajectory, timeout=60.0)
    assert traj is not None, proc.output()
    assert traj.header.stamp.sec == 77 and traj.header.stamp.nanosec == 8
    assert traj.travel_speed == 0.01
    diag = wait_for_message(DIAGNOSTICS, DiagnosticArray, timeout=30.0,
                            predicate=lambda d: d.status[0].name == 'trajectory_planner: plan')
    assert diag is not None and diag.status[0].level == DiagnosticStatus.OK
    assert {kv.key: kv.value for kv in diag.status[0].values}['planned_count'] == '1'
    assert proc.alive()


def test_set_points_the_driver_would_refuse_are_refused(planner):
    """wire_feed_speed 0 (or a voltage outside the driver's range) never reaches a plan."""
    node, _, _ = planner
    for name, value in (('wire_feed_speed', 0.0), ('voltage', 55.0)):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and name in result.reason
    assert node.config.wire_feed_speed == 0.08 and node.config.voltage == 18.0
    out = subprocess.run([sys.executable, '-m', 'weld_kinematics.trajectory_planner_node',
                          '--ros-args', '-p', 'wire_feed_speed:=0.0'], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert 'wire_feed_speed = 0.0 m/s: out of range 0.01..0.5 m/s' in out.stderr
