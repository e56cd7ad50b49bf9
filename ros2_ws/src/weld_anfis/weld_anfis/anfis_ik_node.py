"""The anfis_ik node: /weld/seam_path (SeamPath) -> /weld/joint_path (JointPath) by ANFIS IK.

Each found seam is resampled at point_spacing, raised to the torch (seam z + CTWD of the arm
file), solved by the trained ANFIS and refine_steps damped-least-squares steps, and published
with the SeamPath's stamp (so latency camera frame -> joint path can be measured downstream). A
seam whose confidence is below min_confidence (the detector is not sure it is the joint), with
any point outside the trained volume, the reach or the joint limits, or whose error exceeds
max_position_error, is refused: nothing is published, the reason (with coordinates) is logged
once per kind of refusal and shown on /diagnostics. While the driver executes a weld
(/weld/execution_state EXECUTING) seams are counted but not solved: the driver never switches
plans mid-weld, so every plan made then was thrown away (69 per tracked weld, each 2,300-2,900
points through IK, the planner and the driver's deserialisation); the first seam after the weld
is solved as before.

Topics: subscribes /weld/seam_path (weld_msgs/SeamPath), /weld/execution_state
(weld_msgs/ExecutionState); publishes /weld/joint_path (weld_msgs/JointPath), /diagnostics
(diagnostic_msgs/DiagnosticArray).

    anfis_ik --ros-args --params-file config/anfis_ik.yaml -p refine_steps:=0
"""

from __future__ import annotations

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectoryPoint
from weld_node.node_runner import declare_parameters, run_node
from weld_node.run_id import RunFilter

from weld_anfis.errors import AnfisError
from weld_anfis.ik_model import AnfisIK, IKModel, Volume, default_model_file, solve_seam
from weld_anfis.node_parameters import ANFIS_IK
from weld_geometry.arm_model import load_arm
from weld_geometry.errors import GeometryError
from weld_msgs.msg import ExecutionState, JointPath, SeamPath
from weld_msgs.qos import DIAGNOSTICS, EXECUTION_STATE, JOINT_PATH, SEAM_PATH, qos_for

#: The frame seam points and targets are in.
BASE_FRAME = 'base_link'


class AnfisIkNode(Node):
    """Converts SeamPath messages to JointPath messages; the work is in weld_anfis.ik_model."""

    PARAMETERS = ANFIS_IK

    def __init__(self, **kwargs):
        super().__init__('anfis_ik', **kwargs)
        values = declare_parameters(self, self.PARAMETERS)
        model_file = self.get_parameter('model_file').value or str(default_model_file())
        arm_file = self.get_parameter('arm_file').value or None
        arm = load_arm(arm_file)
        self.model_file = model_file
        self.ik = AnfisIK(IKModel.load(model_file, arm), arm)

        self.pub = self.create_publisher(JointPath, JOINT_PATH, qos_for(JOINT_PATH))
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, qos_for(DIAGNOSTICS))
        self.sub = self.create_subscription(SeamPath, SEAM_PATH, self._on_seam,
                                            qos_for(SEAM_PATH))
        self._executing = False
        self.create_subscription(ExecutionState, EXECUTION_STATE, self._on_execution_state,
                                 qos_for(EXECUTION_STATE))
        self.create_timer(1.0, self._publish_diagnostics)
        # One weld, one owner: only seams of this node's run are solved.
        self._runs = RunFilter(values['run_id'], f'SeamPath on {SEAM_PATH}',
                               self.get_logger().warning)
        self._logged: set[str] = set()
        self._counts = {'seams': 0, 'published': 0, 'refused': 0, 'not_found': 0,
                        'while_executing': 0}
        self._last = {'level': DiagnosticStatus.OK, 'message': 'waiting for a seam',
                      'points': 0, 'max_error_m': float('nan'), 'solve_ms': float('nan')}
        work = Volume.from_arm(arm)
        if not np.all(self.ik.model.volume.contains(np.array([work.low, work.high]))):
            self.get_logger().warning(
                f'the arm file\'s working volume ({work.describe()}) is not inside the volume the '
                f'model was trained for ({self.ik.model.volume.describe()}): seams outside it '
                'will be refused; retrain with weld-anfis-train')
        self.get_logger().info(
            f'anfis_ik ready: model {model_file} (arm {self.ik.model.arm_name}, geometry '
            f'{self.ik.model.geometry_hash}, volume {self.ik.model.volume.describe()}), '
            f'solver {AnfisIK.solver_name(self.get_parameter("refine_steps").value)}')

    def _log_once(self, kind: str, text: str, warn: bool = True) -> None:
        if kind not in self._logged:
            self._logged.add(kind)
            # Two call sites: rclpy fixes a call site's severity at its first call.
            if warn:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)

    def _on_execution_state(self, msg: ExecutionState) -> None:
        executing = msg.state == ExecutionState.STATE_EXECUTING
        if executing != self._executing:
            self.get_logger().info('a weld executes: seams are not solved until it ends (the '
                                   'driver never switches plans mid-weld)' if executing else
                                   'the weld has ended: the next seam is solved')
        self._executing = executing

    def _on_seam(self, msg: SeamPath) -> None:
        started = time.perf_counter()
        if not self._runs.accept(msg.run_id):
            return
        self._counts['seams'] += 1
        if self._executing:
            self._counts['while_executing'] += 1
            return
        if not msg.found:
            self._counts['not_found'] += 1
            self._last.update(level=DiagnosticStatus.OK, message=f'no seam: {msg.reason}')
            self._log_once('not found', f'seam not found ({msg.reason!r}); waiting', warn=False)
            return
        if msg.header.frame_id not in ('', BASE_FRAME):
            self._refuse('frame', f'seam in frame {msg.header.frame_id!r}, expected '
                                  f'{BASE_FRAME!r}: refused')
            return
        if not msg.points:
            self._refuse('empty', 'seam found=true but without points: refused')
            return
        least = float(self.get_parameter('min_confidence').value)
        if not msg.confidence >= least:        # NaN is refused too
            self._refuse('confidence', f'seam refused, nothing published: confidence '
                                       f'{msg.confidence:.2f} < min_confidence {least:.2f} '
                                       '(the detector is not sure this is the joint)')
            return
        seam = np.array([(p.x, p.y, p.z) for p in msg.points], dtype=float)
        steps = int(self.get_parameter('refine_steps').value)
        try:
            sol = solve_seam(self.ik, seam, float(self.get_parameter('point_spacing').value),
                             steps, float(self.get_parameter('max_position_error').value))
        except (AnfisError, ValueError, np.linalg.LinAlgError) as exc:
            self._refuse('bad seam', f'seam refused: {exc}')
            return
        if not sol.ok:
            self._refuse(sol.category, f'seam refused, nothing published: {sol.reason}')
            return
        out = JointPath()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = BASE_FRAME
        out.run_id = msg.run_id
        out.joint_names = list(self.ik.arm.joint_names)
        out.points = [JointTrajectoryPoint(positions=row) for row in sol.q.tolist()]
        out.targets = [Point(x=x, y=y, z=z) for x, y, z in sol.targets.tolist()]
        out.position_error = sol.position_error.tolist()
        out.solver = sol.solver
        out.travel_speed = 0.0
        self.pub.publish(out)
        self._counts['published'] += 1
        self._logged.clear()   # a later refusal is news again
        solve_ms = (time.perf_counter() - started) * 1e3
        self._last.update(level=DiagnosticStatus.OK, message=f'solved {len(out.points)} points',
                          points=len(out.points),
                          max_error_m=float(np.max(sol.position_error)), solve_ms=solve_ms)

    def _refuse(self, kind: str, text: str) -> None:
        self._counts['refused'] += 1
        self._last.update(level=DiagnosticStatus.WARN, message=text, points=0)
        self._log_once(kind, text)
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(level=self._last['level'], name='anfis_ik: inverse kinematics',
                                  hardware_id=self.ik.arm.name, message=self._last['message'])
        values = {'model_file': self.model_file, 'geometry_hash': self.ik.model.geometry_hash,
                  'solver': AnfisIK.solver_name(int(self.get_parameter('refine_steps').value)),
                  'last_points': str(self._last['points']),
                  'last_max_position_error_m': f'{self._last["max_error_m"]:.3e}',
                  'last_solve_ms': f'{self._last["solve_ms"]:.3f}'}
        values.update({k: str(v) for k, v in self._counts.items()})
        values.update(run_id=self._runs.run_id, other_run_ignored=str(self._runs.ignored))
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        diag = DiagnosticArray(status=[status])
        diag.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(diag)


def main(args: list[str] | None = None) -> int:
    """The node; args: the command line with the program name first (None = sys.argv)."""
    return run_node(AnfisIkNode, args, fatal_errors=(AnfisError, GeometryError))


if __name__ == '__main__':
    sys.exit(main())
