"""The `trajectory_planner` node: /weld/joint_path in, /weld/trajectory and the tool path out.

Converts messages and calls weld_kinematics.trajectory_planner.plan_weld; no planning here.

- Subscribes /weld/joint_path (weld_msgs/JointPath).
- Publishes /weld/trajectory (weld_msgs/WeldTrajectory, header.stamp = the JointPath's stamp,
  i.e. the source camera image's), then /weld/planned_tool_path (nav_msgs/Path, base_link, FK
  of the planned trajectory, one pose per `tool_path_spacing` of tool travel), and
  /diagnostics once a second.
- A refused path is logged once per distinct reason and nothing is published.
- A joint path equal to the last planned one within `republish_tolerance` (and with the same
  settings) is not planned or published again, unless `publish_unchanged` is true: the seam
  detector publishes every camera frame and the latched last plan already stands.
"""

from __future__ import annotations

import array
import sys
import time

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from weld_msgs.msg import JointPath, WeldTrajectory
from weld_msgs.qos import DIAGNOSTICS, JOINT_PATH, TOOL_PATH, TRAJECTORY, qos_for
from weld_node.node_runner import declare_parameters, run_node
from weld_node.run_id import RunFilter

from weld_geometry.arm_model import ArmModel, load_arm
from weld_geometry.errors import GeometryError
from weld_geometry.forward_kinematics import tool_quaternion
from weld_kinematics.errors import KinematicsError, PlannerConfigError, PlanningError
from weld_kinematics.node_parameters import TRAJECTORY_PLANNER
from weld_kinematics.trajectory_planner import PARAMETERS, PlannerConfig, WeldPlan, plan_weld
from weld_kinematics.trajectory_wire import encode_weld_trajectory

NODE_NAME = 'trajectory_planner'
#: Distinct refusal and speed-lowering texts remembered so each is logged once.
MAX_REMEMBERED_REASONS = 1000


def joint_path_to_array(msg: JointPath, arm: ArmModel) -> np.ndarray:
    """(N, 3) joint angles [rad] in the arm's joint order from a JointPath.

    :raises PlanningError: unknown or missing joint names, or a point without 3 positions
    """
    names = list(msg.joint_names)
    if names and sorted(names) != sorted(arm.joint_names):
        raise PlanningError(f'joint_names {names} are not the arm joints {arm.joint_names}')
    order = [names.index(n) for n in arm.joint_names] if names else [0, 1, 2]
    rows = []
    for i, point in enumerate(msg.points):
        if len(point.positions) != 3:
            raise PlanningError(f'point {i}: {len(point.positions)} positions, expected 3')
        rows.append(point.positions)
    q = np.array(rows, dtype=float).reshape(-1, 3)
    return q[:, order]


def _durations(times: np.ndarray) -> list[Duration]:
    sec = np.floor(times).astype(np.int64)
    nsec = np.round((times - sec) * 1e9).astype(np.int64)
    carry = nsec >= 1_000_000_000
    sec, nsec = sec + carry, np.where(carry, nsec - 1_000_000_000, nsec)
    return [Duration(sec=s, nanosec=n) for s, n in zip(sec.tolist(), nsec.tolist())]


def plan_to_message(plan: WeldPlan, arm: ArmModel, header, run_id: str = '') -> WeldTrajectory:
    """The WeldTrajectory of a plan, stamped with header (the JointPath's), field by field;
    run_id: the run of the stack it belongs to.

    The node publishes trajectory_wire.encode_weld_trajectory() instead (same bytes, ~100x
    faster); this is the reference that encoding is tested against.
    """
    msg = WeldTrajectory()
    msg.header = header
    msg.run_id = run_id
    traj = JointTrajectory()
    traj.header = header
    traj.joint_names = arm.joint_names
    pos, vel, acc = (a.tolist() for a in (plan.positions, plan.velocities, plan.accelerations))
    points = []
    for p, v, a, d in zip(pos, vel, acc, _durations(plan.time)):
        point = JointTrajectoryPoint()
        point.positions = array.array('d', p)
        point.velocities = array.array('d', v)
        point.accelerations = array.array('d', a)
        point.time_from_start = d
        points.append(point)
    traj.points = points
    msg.trajectory = traj
    msg.arc_on_time = plan.arc_on_time
    msg.weld_start_time = plan.weld_start_time
    msg.weld_end_time = plan.weld_end_time
    msg.arc_off_time = plan.arc_off_time
    msg.travel_speed = plan.travel_speed
    msg.requested_travel_speed = plan.requested_travel_speed
    msg.seam_length = plan.seam_length
    msg.wire_feed_speed = plan.wire_feed_speed
    msg.voltage = plan.voltage
    msg.note = plan.note
    return msg


def tool_path_indices(tool_path: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of the samples to show: the first, one per `spacing` [m] of travel, the last."""
    travel = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(tool_path, axis=0),
                                                             axis=1))])
    bucket = np.floor(travel / spacing)
    keep = np.concatenate([[True], bucket[1:] != bucket[:-1]])
    keep[-1] = True
    return np.flatnonzero(keep)


def plan_to_path(plan: WeldPlan, arm: ArmModel, header, spacing: float) -> Path:
    """nav_msgs/Path of the planned tool positions and orientations (FK), base_link."""
    idx = tool_path_indices(plan.tool_path, spacing)
    xyz = plan.tool_path[idx].tolist()
    quat = tool_quaternion(arm, plan.positions[idx]).tolist()
    path = Path()
    path.header = header
    poses = []
    for (x, y, z), (qx, qy, qz, qw) in zip(xyz, quat):
        pose = PoseStamped()
        pose.header = header
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        poses.append(pose)
    path.poses = poses
    return path


class TrajectoryPlannerNode(Node):
    """Plans a WeldTrajectory for each new JointPath."""

    PARAMETERS = TRAJECTORY_PLANNER

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, self.PARAMETERS)
        self.arm = load_arm(values['arm_file'] or None)
        self.config = PlannerConfig(**{n: values[n] for n in PARAMETERS})
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._trajectory_pub = self.create_publisher(WeldTrajectory, TRAJECTORY,
                                                     qos_for(TRAJECTORY))
        self._path_pub = self.create_publisher(Path, TOOL_PATH, qos_for(TOOL_PATH))
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS,
                                               qos_for(DIAGNOSTICS))
        self.create_subscription(JointPath, JOINT_PATH, self._on_joint_path, qos_for(JOINT_PATH))
        # One weld, one owner: only joint paths of this node's run are planned.
        self._runs = RunFilter(values['run_id'], f'JointPath on {JOINT_PATH}',
                               self.get_logger().warning)
        self.create_timer(1.0, self._publish_diagnostics)

        self._last_input: tuple[np.ndarray, float, PlannerConfig] | None = None
        self._logged_reasons: set[str] = set()
        self._counts = {'planned': 0, 'refused': 0, 'unchanged': 0}
        self._last_plan: WeldPlan | None = None
        self._last_refusal = ''
        self._last_plan_ms = 0.0
        self.get_logger().info(
            f'planning for arm {self.arm.name!r} ({self.arm.source}); travel speed '
            f'{self.config.travel_speed} m/s, sample period {self.config.sample_period} s')

    # --- parameters ---
    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in PARAMETERS}
        if changes:
            try:
                self.config = self.config.replace(**changes)
            except PlannerConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # --- planning ---
    def _log_once(self, level: str, text: str) -> None:
        if text in self._logged_reasons:
            return
        if len(self._logged_reasons) >= MAX_REMEMBERED_REASONS:   # a long run of new values
            self._logged_reasons.clear()
        self._logged_reasons.add(text)
        getattr(self.get_logger(), level)(text)

    def _refuse(self, reason: str) -> None:
        self._counts['refused'] += 1
        self._last_refusal = reason
        self._log_once('error', f'joint path refused, nothing published: {reason}')

    def _unchanged(self, q: np.ndarray, speed: float) -> bool:
        if self.get_parameter('publish_unchanged').value or self._last_input is None:
            return False
        last_q, last_speed, last_config = self._last_input
        tol = self.get_parameter('republish_tolerance').value
        return (last_q.shape == q.shape and last_speed == speed and last_config == self.config
                and bool(np.max(np.abs(last_q - q)) <= tol))

    def _on_joint_path(self, msg: JointPath) -> None:
        started = time.perf_counter()
        if not self._runs.accept(msg.run_id):
            return
        try:
            q = joint_path_to_array(msg, self.arm)
            if self._unchanged(q, msg.travel_speed):
                self._counts['unchanged'] += 1
                return
            plan = plan_weld(self.arm, q, self.config, travel_speed=msg.travel_speed)
        except PlanningError as exc:
            self._refuse(str(exc))
            return
        header = msg.header
        if not header.frame_id:
            header.frame_id = 'base_link'
        # Serialised with numpy (trajectory_wire): the same bytes rclpy would make from
        # plan_to_message(), in well under a millisecond instead of tens.
        self._trajectory_pub.publish(encode_weld_trajectory(
            plan, self.arm.joint_names, header.stamp.sec, header.stamp.nanosec, header.frame_id,
            self._runs.run_id))
        self._last_plan_ms = (time.perf_counter() - started) * 1e3
        self._path_pub.publish(plan_to_path(plan, self.arm, header,
                                            self.get_parameter('tool_path_spacing').value))
        self._last_input = (q, msg.travel_speed, self.config)
        self._last_plan, self._last_refusal = plan, ''
        self._counts['planned'] += 1
        if plan.note:
            self._log_once('warning', plan.note)
        if self._counts['planned'] == 1:
            self.get_logger().info(
                f'first plan: seam {plan.seam_length:.4f} m at {plan.travel_speed:.4f} m/s, '
                f'{len(plan.time)} points over {plan.duration:.2f} s, arc on '
                f'{plan.arc_on_time:.2f}..{plan.arc_off_time:.2f} s')

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name=f'{NODE_NAME}: plan', hardware_id=self.arm.name)
        if self._last_refusal:
            status.level, status.message = DiagnosticStatus.ERROR, \
                f'last joint path refused: {self._last_refusal}'
        elif self._last_plan is None:
            status.level, status.message = DiagnosticStatus.OK, 'waiting for a joint path'
        elif self._last_plan.note:
            status.level, status.message = DiagnosticStatus.WARN, self._last_plan.note
        else:
            status.level, status.message = DiagnosticStatus.OK, 'planned'
        values = {f'{k}_count': str(v) for k, v in self._counts.items()}
        values['run_id'] = self._runs.run_id
        values['other_run_ignored_count'] = str(self._runs.ignored)
        values['last_plan_ms'] = f'{self._last_plan_ms:.2f}'
        if self._last_plan is not None:
            values.update(travel_speed=f'{self._last_plan.travel_speed:.5f}',
                          seam_length=f'{self._last_plan.seam_length:.4f}',
                          duration=f'{self._last_plan.duration:.3f}')
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        diag = DiagnosticArray(status=[status])
        diag.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(diag)


def main(args: list[str] | None = None) -> int:
    return run_node(TrajectoryPlannerNode, args, fatal_errors=(KinematicsError, GeometryError))


if __name__ == '__main__':
    sys.exit(main())
