"""End to end: servo_bus_sim + welder_sim + the weld_driver node as real processes, over DDS."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectoryPoint
from weld_geometry.forward_kinematics import forward_position
from weld_msgs.msg import ExecutionState, TorchState, WeldTrajectory
from weld_msgs.qos import (DIAGNOSTICS, ESTOP, EXECUTION_STATE, JOINT_STATES, START_SERVICE,
                           TCP_POSE, TORCH_STATE, TRAJECTORY, qos_for)

pytestmark = pytest.mark.e2e


def make_msg(arm, plan_arrays, stamp_sec: int) -> WeldTrajectory:
    t, q, on, ws, we, off = plan_arrays
    msg = WeldTrajectory()
    msg.header.stamp.sec = stamp_sec
    msg.header.frame_id = 'base_link'
    msg.trajectory.joint_names = list(arm.joint_names)
    for ti, qi in zip(t, q):
        pt = JointTrajectoryPoint()
        pt.positions = [float(v) for v in qi]
        pt.time_from_start = Duration(sec=int(ti), nanosec=int(round((ti % 1) * 1e9)))
        msg.trajectory.points.append(pt)
    msg.arc_on_time, msg.weld_start_time, msg.weld_end_time, msg.arc_off_time = on, ws, we, off
    msg.travel_speed, msg.seam_length = 0.01, 0.02
    msg.wire_feed_speed, msg.voltage = 0.12, 21.0
    return msg


class Watcher:
    """Collects execution and torch states, joint states and poses in the test's context."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.exec: list[ExecutionState] = []
        self.torch: list[TorchState] = []
        self.joints: list[JointState] = []
        self.poses: list[PoseStamped] = []
        self.diagnostics: list[DiagnosticArray] = []
        node = ctx.node
        node.create_subscription(DiagnosticArray, DIAGNOSTICS, self.diagnostics.append,
                                 qos_for(DIAGNOSTICS))
        node.create_subscription(ExecutionState, EXECUTION_STATE, self.exec.append,
                                 qos_for(EXECUTION_STATE))
        node.create_subscription(TorchState, TORCH_STATE, self.torch.append, qos_for(TORCH_STATE))
        node.create_subscription(JointState, JOINT_STATES, self.joints.append,
                                 qos_for(JOINT_STATES))
        node.create_subscription(PoseStamped, TCP_POSE, self.poses.append, qos_for(TCP_POSE))
        self.pub_traj = node.create_publisher(WeldTrajectory, TRAJECTORY, qos_for(TRAJECTORY))
        self.pub_estop = node.create_publisher(Bool, ESTOP, qos_for(ESTOP))
        self.start = node.create_client(Trigger, START_SERVICE)

    def wait_exec(self, state: int, timeout: float = 30.0) -> ExecutionState | None:
        ok = self.ctx.spin_until(lambda: self.exec and self.exec[-1].state == state, timeout)
        return self.exec[-1] if ok else None

    def wait_torch(self, state: int, timeout: float = 30.0) -> bool:
        return self.ctx.spin_until(lambda: any(m.state == state for m in self.torch), timeout)

    def call_start(self, timeout: float = 10.0):
        assert self.start.wait_for_service(timeout_sec=timeout)
        future = self.start.call_async(Trigger.Request())
        self.ctx.spin_until(future.done, timeout)
        return future.result()


def start_driver(spawn, bus_sim, welder=None, *extra):
    args = ['node:weld_driver/weld_driver', '--ros-args', '--params-file',
            'ros2_ws/src/weld_driver/config/weld_driver.yaml', '-p', f'port:={bus_sim.port}',
            '-p', 'preflow_time:=0.2', '-p', 'postflow_time:=0.2',
            # generous timeouts: this host runs other work; a stall must not look like a fault
            '-p', 'latency_timer_ms:=16.0', '-p', 'watchdog_timeout:=0.5']
    if welder is not None:
        args += ['-p', 'torch_backend:=relay', '-p', f'torch_port:={welder.port}']
    for e in extra:
        args += ['-p', e]
    return spawn(*args, name='weld_driver')


def test_weld_runs_once_with_auto_start_then_needs_start(ros_context, spawn, bus_sim, welder,
                                                         arm, plan_arrays):
    w = Watcher(ros_context)
    driver = start_driver(spawn, bus_sim, welder, 'auto_start:=true')
    assert w.wait_exec(ExecutionState.STATE_IDLE), driver.output()
    # start-up: torque off on every servo, arc off
    servos = bus_sim.control(op='state')['servos']
    assert all(s['torque_enable'] == 0 for s in servos.values())
    assert welder.control(op='state')['arc_on'] is False

    w.pub_traj.publish(make_msg(arm, plan_arrays(arm), 100))
    assert w.wait_exec(ExecutionState.STATE_EXECUTING), driver.output()
    # a second plan while executing is ignored: never switch plans mid-weld
    w.pub_traj.publish(make_msg(arm, plan_arrays(arm, duration=2.0), 101))
    done = w.wait_exec(ExecutionState.STATE_DONE, timeout=40.0)
    assert done is not None, driver.output()
    assert done.plan_stamp.sec == 100
    assert 'ignored: a plan is executing' in driver.output()
    assert any(m.state == TorchState.STATE_ARC_ON and m.arc_on for m in w.torch)
    assert w.torch[-1].state in (TorchState.STATE_POSTFLOW, TorchState.STATE_IDLE)
    # the relay board saw gas, then trigger after preflow, then trigger off, then gas off
    events = welder.control(op='state')['events']
    order = [(relay, on) for _, relay, on in events]
    assert order[:4] == [[2, True], [1, True], [1, False], [2, False]] or \
        order[:4] == [(2, True), (1, True), (1, False), (2, False)], events
    assert events[1][0] - events[0][0] >= 0.2 - 1e-3          # preflow before the strike
    assert welder.control(op='state')['arc_without_gas'] == 0
    # measured feedback: joint states and the FK pose of them, at the plan's end
    assert w.joints and w.poses
    final = np.array(w.joints[-1].position)
    t, q, *_ = plan_arrays(arm)
    assert np.max(np.abs(final - q[-1])) < 0.01
    assert w.poses[-1].header.frame_id == 'base_link'

    # diagnostics come at 1 Hz: wait for one of the servo bus that is OK (a single report taken
    # while the host is busy must not decide the test)
    def bus_diagnostics():
        for arr in reversed(w.diagnostics):
            for st in arr.status:
                if st.name == 'weld_driver: servo bus' and st.level == st.OK:
                    return st
        return None
    assert ros_context.spin_until(lambda: bus_diagnostics() is not None, 10.0), w.diagnostics
    keys = {kv.key for kv in bus_diagnostics().values}
    assert keys >= {'loop_hz', 'jitter_p99_ms', 'crc_failures', 'timeouts', 'retries',
                    'watchdog_clears', 'bus_process_priority'}
    # the pose is FK of the joint state published with it (same stamp), not of a later one
    pose = w.poses[-1]
    twin = [js for js in w.joints if js.header.stamp == pose.header.stamp]
    assert twin
    p = pose.pose.position
    assert np.allclose([p.x, p.y, p.z], forward_position(arm, np.array(twin[-1].position)),
                       atol=1e-6)

    # the next plan is not auto-started: it waits for /weld/start
    w.pub_traj.publish(make_msg(arm, plan_arrays(arm, duration=2.0), 102))
    assert w.wait_exec(ExecutionState.STATE_WAITING_START)
    # a plan replacing the waiting one is a new state message naming it (only its stamp
    # changes; the entry script starts the weld once the state names a plan of its run)
    w.pub_traj.publish(make_msg(arm, plan_arrays(arm, duration=2.0), 103))
    assert ros_context.spin_until(
        lambda: w.exec[-1].state == ExecutionState.STATE_WAITING_START
        and w.exec[-1].plan_stamp.sec == 103, 10.0), [m.plan_stamp.sec for m in w.exec[-5:]]
    reply = w.call_start()
    assert reply.success, reply.message
    assert w.wait_exec(ExecutionState.STATE_EXECUTING)
    # e-stop mid-plan: arc off, motion held, until cleared
    w.pub_estop.publish(Bool(data=True))
    est = w.wait_exec(ExecutionState.STATE_ESTOP)
    assert est is not None and 'e-stop' in est.reason
    assert w.wait_torch(TorchState.STATE_FAULT)
    assert welder.control(op='state')['arc_on'] is False
    a = bus_sim.control(op='state')['servos']
    time.sleep(0.3)
    b = bus_sim.control(op='state')['servos']
    assert all(a[k]['goal_position'] == b[k]['goal_position'] for k in a)   # held
    assert not w.call_start().success          # no start while the e-stop is latched
    w.pub_estop.publish(Bool(data=False))
    assert w.wait_exec(ExecutionState.STATE_IDLE)
    assert driver.alive()


def test_servo_loss_mid_weld_turns_the_arc_off(ros_context, spawn, bus_sim, welder, arm,
                                               plan_arrays):
    w = Watcher(ros_context)
    driver = start_driver(spawn, bus_sim, welder, 'auto_start:=true')
    assert w.wait_exec(ExecutionState.STATE_IDLE), driver.output()
    w.pub_traj.publish(make_msg(arm, plan_arrays(arm, duration=6.0), 200))
    assert w.wait_torch(TorchState.STATE_ARC_ON), driver.output()
    fault_t = bus_sim.control(op='fault', id=2, fault='no_reply')['t']
    aborted = w.wait_exec(ExecutionState.STATE_ABORTED)
    assert aborted is not None, driver.output()
    assert 'servo 2' in aborted.reason or 'status packet' in aborted.reason
    assert w.wait_torch(TorchState.STATE_FAULT)
    events = welder.control(op='state')['events']
    off = [t for t, relay, on in events if relay == 1 and not on]
    assert off and off[-1] > fault_t        # the arc went off after (because of) the fault
    print(f'servo loss -> arc off: {(off[-1] - fault_t) * 1000:.1f} ms')
    assert 'not answering' in driver.output()      # the diagnosis names the silent servo
    assert driver.alive()


def test_sigterm_mid_weld_turns_the_arc_off_first(ros_context, spawn, bus_sim, welder, arm,
                                                  plan_arrays):
    w = Watcher(ros_context)
    driver = start_driver(spawn, bus_sim, welder, 'auto_start:=true')
    assert w.wait_exec(ExecutionState.STATE_IDLE), driver.output()
    # a plan outside the joint limits is rejected, logged, and the node keeps running
    t, q, *rest = plan_arrays(arm)
    bad = q.copy()
    bad[5, 1] = 2.5
    w.pub_traj.publish(make_msg(arm, (t, bad, *rest), 300))
    assert ros_context.spin_until(lambda: 'outside the joint limits' in driver.output(), 10.0)
    w.pub_traj.publish(make_msg(arm, plan_arrays(arm, duration=6.0), 301))
    assert w.wait_torch(TorchState.STATE_ARC_ON), driver.output()
    sent = time.monotonic()
    driver.popen.send_signal(signal.SIGTERM)
    driver.popen.wait(15)
    events = welder.control(op='state')['events']
    off = [t for t, relay, on in events if relay == 1 and not on]
    assert off and off[-1] > sent
    assert welder.control(op='state')['arc_on'] is False
    servos = bus_sim.control(op='state')['servos']
    assert all(s['torque_enable'] == 0 for s in servos.values())   # torque_off_on_shutdown


def test_help_lists_parameters(spawn):
    proc = spawn('node:weld_driver/weld_driver', '--help', name='help')
    proc.popen.wait(30)
    out = proc.output()
    assert proc.popen.returncode == 0
    assert 'following_error_limit' in out and '[rad]' in out
