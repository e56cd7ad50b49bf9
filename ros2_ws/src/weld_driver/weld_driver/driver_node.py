"""The weld_driver node: Dynamixel arm + MIG torch, executing /weld/trajectory safely.

Converts messages and declares parameters; the work is in servo_bus, torch, plan_executor and
control_loop, which run in a process of their own (bus_process: no interpreter lock shared with
this node's rclpy executor). Callbacks here only pass requests over a pipe (the plan once, as
numpy arrays) and publish the state that process streams back at publish_rate_hz. The bus
process treats the loss of this node as an e-stop (arc off, then hold).

Subscribes /weld/trajectory (weld_msgs/WeldTrajectory), /weld/estop (std_msgs/Bool, latched).
Service /weld/start (std_srvs/Trigger). Publishes /joint_states, /weld/tcp_pose,
/weld/torch_state, /weld/execution_state, /diagnostics.

With ``tracking`` true it also subscribes /weld/seam_tracked (weld_msgs/SeamPath of its own
run) and, while a plan executes, turns the newest measured seam into a correction of the rest
of the plan (tracking_client.Tracking: plan_correction.SeamTracker in a worker thread of its
own, not in a callback),
hands it to the bus process and publishes each correction, refusal or ended weld on
/weld/tracking_correction (weld_msgs/TrackingCorrection).
"""

from __future__ import annotations

import dataclasses
import sys

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from weld_geometry.arm_model import load_arm
from weld_geometry.errors import ArmFileError
from weld_geometry.forward_kinematics import forward_transform
from weld_geometry.rotations import matrix_to_quaternion
from weld_msgs.cdr import header_stamp, string_after_header
from weld_msgs.msg import ExecutionState, TorchState, WeldTrajectory
from weld_msgs.qos import (DIAGNOSTICS, ESTOP, EXECUTION_STATE, JOINT_STATES, START_SERVICE,
                           TCP_POSE, TORCH_STATE, TRAJECTORY, qos_for)
from weld_node import parent_watch
from weld_node.node_runner import declare_parameters, run_node
from weld_node.run_id import RunFilter

from weld_driver import plan_correction as pc
from weld_driver import plan_executor as ex
from weld_driver import torch
from weld_driver.bus_process import BusClient, BusConfig, BusState
from weld_driver.tracking_client import TRACKING_LIMITS, Tracking
from weld_driver.errors import DriverError, PlanError
from weld_driver.node_parameters import WELD_DRIVER

EXEC_STATES = {ex.IDLE: ExecutionState.STATE_IDLE,
               ex.WAITING_START: ExecutionState.STATE_WAITING_START,
               ex.EXECUTING: ExecutionState.STATE_EXECUTING, ex.DONE: ExecutionState.STATE_DONE,
               ex.ABORTED: ExecutionState.STATE_ABORTED, ex.ESTOP: ExecutionState.STATE_ESTOP}
TORCH_STATES = {torch.IDLE: TorchState.STATE_IDLE, torch.PREFLOW: TorchState.STATE_PREFLOW,
                torch.ARC_ON: TorchState.STATE_ARC_ON, torch.POSTFLOW: TorchState.STATE_POSTFLOW,
                torch.FAULT: TorchState.STATE_FAULT}


def _stamp_tuple(stamp) -> tuple[int, int]:
    return int(stamp.sec), int(stamp.nanosec)


def plan_from_msg(msg: WeldTrajectory, arm_joint_names: list[str]) -> ex.Plan:
    """A Plan from a WeldTrajectory; PlanError naming the bad field."""
    traj = msg.trajectory
    points = list(traj.points)
    if not points:
        raise PlanError('trajectory has no points')
    n = len(traj.joint_names)
    for i, p in enumerate(points):
        if len(p.positions) != n:
            raise PlanError(f'point {i} has {len(p.positions)} positions for {n} joints')
    times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in points]
    positions = [list(p.positions) for p in points]
    velocities = [list(p.velocities) for p in points] \
        if all(len(p.velocities) == n for p in points) else None
    return ex.plan_from_arrays(list(traj.joint_names), arm_joint_names, times, positions,
                               velocities, msg.arc_on_time, msg.weld_start_time,
                               msg.weld_end_time, msg.arc_off_time, msg.wire_feed_speed,
                               msg.voltage, _stamp_tuple(msg.header.stamp))


class DriverNode(Node):
    """Node `weld_driver`."""

    PARAMETERS = WELD_DRIVER

    def __init__(self, **kwargs):
        super().__init__('weld_driver', **kwargs)
        self._declare_parameters()
        p = self.param
        self.arm = load_arm(p('arm_file') or None)
        if p('torch_backend') not in ('relay', 'sim'):
            raise DriverError(f"torch_backend {p('torch_backend')!r}: expected 'relay' or 'sim'")
        if p('torch_backend') == 'relay' and not p('torch_port'):
            raise DriverError("torch_backend 'relay' needs torch_port (e.g. /dev/ttyUSB1)")
        self.bus_config = BusConfig(
            arm_file=p('arm_file'), port=p('port'), baud_rate=p('baud_rate'),
            servo_model=p('servo_model'), latency_timer_ms=p('latency_timer_ms'),
            bus_retries=p('bus_retries'), torch_backend=p('torch_backend'),
            torch_port=p('torch_port'), control_rate_hz=p('control_rate_hz'),
            publish_rate_hz=p('publish_rate_hz'), postflow_time=p('postflow_time'),
            executor=ex.ExecutorParams(
                following_error_limit=p('following_error_limit'),
                watchdog_timeout=p('watchdog_timeout'), preflow_time=p('preflow_time'),
                start_tolerance=p('start_tolerance'), auto_start=p('auto_start'),
                hold_on_fault=p('hold_on_fault')),
            torque_off_on_shutdown=p('torque_off_on_shutdown'))
        self.bus = BusClient(self.bus_config, log=self._log, on_reply=self._on_plan_reply)
        self._bus_error = ''
        self._bus_gone = ''
        self._last_torch = None
        self._last_ignored_stamp = None
        self._last_exec = None
        self._exec_published = 0.0

        self.pub_joints = self.create_publisher(JointState, JOINT_STATES, qos_for(JOINT_STATES))
        self.pub_tcp = self.create_publisher(PoseStamped, TCP_POSE, qos_for(TCP_POSE))
        self.pub_torch = self.create_publisher(TorchState, TORCH_STATE, qos_for(TORCH_STATE))
        self.pub_exec = self.create_publisher(ExecutionState, EXECUTION_STATE,
                                              qos_for(EXECUTION_STATE))
        self.pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS, qos_for(DIAGNOSTICS))
        # Raw CDR: a 4500-point trajectory takes tens of ms to deserialise in Python, holding
        # the GIL that the bus thread needs; while a plan executes, a new one is only looked
        # at by its stamp and never deserialised, so the control loop keeps its period.
        self.create_subscription(WeldTrajectory, TRAJECTORY, self._on_trajectory,
                                 qos_for(TRAJECTORY), raw=True)
        self.create_subscription(Bool, ESTOP, self._on_estop, qos_for(ESTOP))
        # /weld/start is offered once the bus process has the servo bus ready (see _publish):
        # whoever sees the service can start, as when the bus opened in this constructor
        self._start_service = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(1.0 / p('publish_rate_hz'), self._publish)
        self.create_timer(1.0, self._publish_diagnostics)
        # One weld, one owner: only trajectories of this driver's run are taken.
        self._runs = RunFilter(self.param('run_id'), f'WeldTrajectory on {TRAJECTORY}',
                               self.get_logger().warning)
        self.tracking: Tracking | None = None
        if p('tracking'):
            self.tracking = Tracking(self)
        self.get_logger().info(
            f'weld_driver: bus {p("port")} @ {p("baud_rate")} bit/s, servos '
            f'{[j.servo_id for j in self.arm.joints]}, torch {p("torch_backend")}'
            f'{":" + p("torch_port") if p("torch_port") else ""}, '
            f'{p("control_rate_hz"):.0f} Hz in bus process pid {self.bus.process.pid}, '
            f'auto_start {p("auto_start")}, tracking {p("tracking")}; torque and arc off '
            'until commanded')

    # --- parameters ---------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        declare_parameters(self, self.PARAMETERS)

    def param(self, name: str):
        return self.get_parameter(name).value

    def _on_set_parameters(self, params) -> SetParametersResult:
        # the writable ones belong to the executor and the torch, in the bus process
        values = {prm.name: prm.value for prm in params if prm.name in (
            'following_error_limit', 'preflow_time', 'postflow_time', 'start_tolerance',
            'auto_start', 'hold_on_fault')}
        # the tracking limits belong to this node (the corrections are computed here)
        limits = {TRACKING_LIMITS[prm.name]: prm.value for prm in params
                  if prm.name in TRACKING_LIMITS}
        if limits and self.tracking is not None:
            try:
                self.tracking.set_limits(dataclasses.replace(self.tracking.limits, **limits))
            except pc.TrackingError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if values and not self.bus.send('params', values):
            return SetParametersResult(successful=False, reason='the bus process is gone')
        return SetParametersResult(successful=True)

    # --- bus process --------------------------------------------------------------------------
    def _log(self, level: str, text: str) -> None:
        # one call site per severity: rclpy's logger refuses a severity change at a call site
        if level == 'error':
            self.get_logger().error(text)
        elif level == 'warn':
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _on_plan_reply(self, msg: tuple) -> None:
        # ('plan', stamp, accepted, text), from the bus client's reader thread
        _, stamp, accepted, text = msg
        if accepted:
            self.get_logger().info(f'trajectory stamped {stamp}: {text}')
        else:
            self.get_logger().warning(f'trajectory stamped {stamp} {text}')

    # --- callbacks ----------------------------------------------------------------------------
    def _on_trajectory(self, data: bytes) -> None:
        try:
            run_id = string_after_header(data)      # read from the raw bytes, like the stamp
        except ValueError as exc:
            self.get_logger().error(f'trajectory rejected: not a WeldTrajectory ({exc})')
            return
        if not self._runs.accept(run_id):
            return
        state = self.bus.state
        if state is not None and state.executing:
            stamp = header_stamp(data)
            if stamp != self._last_ignored_stamp:
                self._last_ignored_stamp = stamp
                self.get_logger().warning(f'trajectory stamped {stamp} ignored: a plan is '
                                          'executing (plans never switch mid-weld)')
            return
        try:
            msg = deserialize_message(data, WeldTrajectory)
        except Exception as exc:      # bytes that are not a WeldTrajectory: say so, go on
            self.get_logger().error(f'trajectory rejected: not a WeldTrajectory ({exc})')
            return
        try:
            plan = plan_from_msg(msg, self.arm.joint_names)
            torch.check_set_points(plan.wire_feed_speed, plan.voltage)
        except DriverError as exc:
            self.get_logger().error(f'trajectory stamped {_stamp_tuple(msg.header.stamp)} '
                                    f'rejected: {exc}')
            return
        if self.tracking is not None:
            self.tracking.keep_plan(plan)
        # the bus process decides (executing, e-stop, already run, validation) and answers
        if self.bus.send('plan', plan):
            self.get_logger().info(f'trajectory stamped {plan.stamp} ({len(plan.times)} points, '
                                   f'{plan.duration:.2f} s) handed to the bus process')
        else:
            self.get_logger().error(f'trajectory stamped {plan.stamp} rejected: the bus '
                                    'process is gone')

    def _on_estop(self, msg: Bool) -> None:
        # the bus process opens the trigger relay as soon as its pipe thread reads this
        if not self.bus.send('estop', bool(msg.data)) and msg.data:
            self.get_logger().error('e-stop: the bus process is gone (its relays are open '
                                    'unless it was killed)')

    def supervisor_lost(self) -> None:
        """The entry script that started this driver is gone (run_node's getppid watch, the
        fallback to the kernel's SIGTERM): an e-stop (arc off, motion held) before the
        shutdown."""
        self.get_logger().error(f'the supervisor (pid {parent_watch.expected_parent()}) is '
                                'gone: e-stop (arc off, motion held), then shutting down')
        self._on_estop(Bool(data=True))

    def _on_start(self, request, response):
        # a pipe round trip to the bus process (sub-millisecond when it is alive)
        response.success, response.message = self.bus.request_start()
        self.get_logger().info(f'/weld/start: {response.message}')
        return response

    # --- publishing ---------------------------------------------------------------------------
    def _bus_state(self) -> BusState | None:
        """The latest state of the bus process; once it has died, that state saying so."""
        state = self.bus.state
        if self.bus.alive() or (state is None and not self.bus.fatal):
            return state
        if not self._bus_gone:
            self._bus_gone = (f'bus process ended (exit code {self.bus.process.exitcode})'
                              + (f': {self.bus.fatal}' if self.bus.fatal else ''))
            self.get_logger().error(f'{self._bus_gone}; the servos keep their last goal, the '
                                    'relays are open unless it was killed')
        backend = state.torch_state.backend if state is not None else self.param('torch_backend')
        dead = torch.TorchSnapshot(torch.FAULT, False, False, 0.0, 0.0, backend, self._bus_gone,
                                   0.0, 0.0)
        if state is None:
            return BusState(0.0, False, self._bus_gone, False, self._bus_gone, None, None, dead,
                            ex.ABORTED, self._bus_gone, 0.0, 0.0, 0.0, (0, 0), False, False,
                            0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, False, '', 0)
        return dataclasses.replace(state, bus_ready=False, bus_error=self._bus_gone,
                                   reading_ok=False, reading_reason=self._bus_gone,
                                   positions=None, velocities=None, torch_state=dead,
                                   state=ex.ABORTED, reason=self._bus_gone, executing=False)

    def _publish(self) -> None:
        self.bus.send('heartbeat')
        stamp = self.get_clock().now().to_msg()
        state = self._bus_state()
        if self._start_service is None and state is not None and state.bus_ready:
            self._start_service = self.create_service(Trigger, START_SERVICE, self._on_start)
        if state is not None and state.positions is not None:
            js = JointState()
            js.header.stamp = stamp
            js.name = self.arm.joint_names
            js.position = [float(v) for v in state.positions]
            js.velocity = [float(v) for v in state.velocities]
            self.pub_joints.publish(js)
            pose = PoseStamped()
            pose.header.stamp, pose.header.frame_id = stamp, 'base_link'
            t = forward_transform(self.arm, state.positions)
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(
                float, t[:3, 3])
            (pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z,
             pose.pose.orientation.w) = map(float, matrix_to_quaternion(t[:3, :3]))
            self.pub_tcp.publish(pose)
        if state is not None:
            self._publish_torch(stamp, state.torch_state)
        self._publish_execution(stamp, state)

    def _publish_torch(self, stamp, s: torch.TorchSnapshot) -> None:
        key = (s.state, s.arc_on, s.gas_on, s.fault, s.wire_feed_speed, s.voltage)
        if key == self._last_torch:
            return
        self._last_torch = key
        msg = TorchState()
        msg.header.stamp = stamp
        msg.state = TORCH_STATES[s.state]
        msg.arc_on, msg.gas_on = s.arc_on, s.gas_on
        msg.wire_feed_speed, msg.voltage = s.wire_feed_speed, s.voltage
        msg.backend, msg.fault = s.backend, s.fault
        self.pub_torch.publish(msg)

    def _publish_execution(self, stamp, snap: BusState | None) -> None:
        state = snap.state if snap is not None else ex.IDLE
        reason = snap.reason if snap is not None else 'starting the bus process'
        if snap is not None and not snap.bus_ready and snap.bus_error:
            reason = f'servo bus not ready: {snap.bus_error}'
        plan_stamp = snap.plan_stamp if snap is not None else (0, 0)
        # A plan that replaces the one waiting for /weld/start changes only the stamp: that is
        # a new state too (the entry script starts the weld once the state names its plan).
        key = (state, reason, tuple(plan_stamp))
        now = self.get_clock().now().nanoseconds * 1e-9
        if key == self._last_exec and not (state == ex.EXECUTING
                                           and now - self._exec_published >= 0.1):
            return
        self._last_exec, self._exec_published = key, now
        msg = ExecutionState()
        msg.header.stamp = stamp
        msg.state = EXEC_STATES[state]
        msg.reason = reason
        if snap is not None:
            msg.progress = float(snap.progress)
            msg.time_from_start = float(snap.time_from_start)
            msg.following_error = float(snap.following_error)
        msg.plan_stamp = TimeMsg(sec=plan_stamp[0], nanosec=plan_stamp[1])
        self.pub_exec.publish(msg)

    def _publish_diagnostics(self) -> None:
        snap = self._bus_state()
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        bus = DiagnosticStatus(name='weld_driver: servo bus', hardware_id=self.param('port'))
        if snap is None or not snap.bus_ready:
            bus.level = DiagnosticStatus.ERROR
            bus.message = f'not ready: {snap.bus_error if snap else "starting the bus process"}'
        else:
            bus.level = DiagnosticStatus.OK if snap.reading_ok else (
                DiagnosticStatus.WARN if snap.holding_silent else DiagnosticStatus.ERROR)
            bus.message = 'ok' if snap.reading_ok else (
                'holding: ' if snap.holding_silent else '') + snap.reading_reason
        if snap is not None:
            bus.values = [KeyValue(key=k, value=v) for k, v in (
                ('loop_hz', f'{snap.loop_hz:.1f}'), ('jitter_p99_ms', f'{snap.jitter_p99_ms:.2f}'),
                ('crc_failures', str(snap.crc_failures)), ('timeouts', str(snap.timeouts)),
                ('retries', str(snap.retried)), ('watchdog_clears', str(snap.watchdog_clears)),
                ('status_return_level_fixes', str(snap.status_level_fixes)),
                ('idle_stalls', str(snap.idle_stalls)), ('torque_on', str(snap.torque_on)),
                ('silent_bus_periods', str(snap.silent_periods)),
                ('longest_silent_bus_ms', f'{snap.longest_silence_ms:.0f}'),
                ('bus_process_pid', str(snap.pid)), ('bus_process_priority', snap.priority))]
        plans = DiagnosticStatus(name='weld_driver: plans', level=DiagnosticStatus.OK,
                                 message=f'run {self._runs.run_id!r}', values=[
                                     KeyValue(key='run_id', value=self._runs.run_id),
                                     KeyValue(key='other_run_ignored',
                                              value=str(self._runs.ignored))])
        t = snap.torch_state if snap is not None else None
        if t is None:
            arr.status = [bus, plans]
            if self.tracking is not None:
                arr.status.append(self.tracking.diagnostics())
            self.pub_diag.publish(arr)
            return
        torch_status = DiagnosticStatus(
            name='weld_driver: torch', hardware_id=t.backend,
            level=DiagnosticStatus.ERROR if t.state == torch.FAULT else DiagnosticStatus.OK,
            message=t.fault or t.state)
        arr.status = [bus, torch_status, plans]
        if self.tracking is not None:
            arr.status.append(self.tracking.diagnostics())
        self.pub_diag.publish(arr)

    def shutdown(self) -> None:
        """Arc off first, then stop the loop, then torque (torque_off_on_shutdown): all in the
        bus process, in that order; it is ended by signal if it does not stop in time."""
        if self.tracking is not None:
            self.tracking.stop()
        self.bus.stop(torque_off=self.param('torque_off_on_shutdown'))


def main(argv: list[str] | None = None) -> int:
    """The node; argv: the command line with the program name first (None = sys.argv)."""
    return run_node(DriverNode, argv, fatal_errors=(ArmFileError, DriverError),
                    cleanup=DriverNode.shutdown, parent_gone=DriverNode.supervisor_lost)


if __name__ == '__main__':
    sys.exit(main())
