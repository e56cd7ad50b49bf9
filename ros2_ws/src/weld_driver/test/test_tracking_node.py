"""Seam tracking end to end: servo_bus_sim + welder_sim + the weld_driver node as processes,
/weld/seam_tracked in and /weld/tracking_correction out over DDS."""

from __future__ import annotations

import time

import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from trajectory_msgs.msg import JointTrajectoryPoint
from weld_msgs.msg import ExecutionState, SeamPath, TrackingCorrection, WeldTrajectory
from weld_msgs.qos import (DIAGNOSTICS, EXECUTION_STATE, SEAM_TRACKED, TRACKING_CORRECTION,
                           TRAJECTORY, qos_for)

from weld_driver import plan_correction as pc
from weld_driver import plan_executor as ex

pytestmark = pytest.mark.e2e

OFFSET = 0.001          # [m] the seam measured 1 mm to the left of the plan


def trajectory_msg(arm, arrays, stamp_sec: int) -> WeldTrajectory:
    t, q, on, ws, we, off = arrays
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
    msg.wire_feed_speed, msg.voltage = 0.12, 21.0
    return msg


def seam_msg(geo: pc.PlanGeometry, node, run_id: str = '') -> SeamPath:
    """The plan's weld path 1 mm to its left, as the detector publishes a tracked seam."""
    msg = SeamPath()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.header.frame_id = 'base_link'
    msg.run_id, msg.found, msg.confidence = run_id, True, 0.9
    idx = geo.weld_index[::max(1, len(geo.weld_index) // 40)]
    xy = geo.tool[idx, :2] + OFFSET * geo.normal[idx]
    msg.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in xy]
    return msg


class Rig:
    """The driver node and the test's publishers and subscribers."""

    def __init__(self, ros_context, spawn, bus_sim, welder, *extra):
        args = ['node:weld_driver/weld_driver', '--ros-args', '--params-file',
                'ros2_ws/src/weld_driver/config/weld_driver.yaml', '-p', f'port:={bus_sim.port}',
                '-p', 'preflow_time:=0.1', '-p', 'postflow_time:=0.1', '-p',
                'latency_timer_ms:=16.0', '-p', 'watchdog_timeout:=0.5', '-p', 'auto_start:=true',
                '-p', 'torch_backend:=relay', '-p', f'torch_port:={welder.port}']
        for e in extra:
            args += ['-p', e]
        self.driver = spawn(*args, name='weld_driver')
        self.ctx = ros_context
        node = ros_context.node
        self.exec: list[ExecutionState] = []
        self.corrections: list[TrackingCorrection] = []
        self.diagnostics: list[DiagnosticArray] = []
        node.create_subscription(ExecutionState, EXECUTION_STATE, self.exec.append,
                                 qos_for(EXECUTION_STATE))
        node.create_subscription(TrackingCorrection, TRACKING_CORRECTION,
                                 self.corrections.append, qos_for(TRACKING_CORRECTION))
        node.create_subscription(DiagnosticArray, DIAGNOSTICS, self.diagnostics.append,
                                 qos_for(DIAGNOSTICS))
        self.pub_traj = node.create_publisher(WeldTrajectory, TRAJECTORY, qos_for(TRAJECTORY))
        self.pub_seam = node.create_publisher(SeamPath, SEAM_TRACKED, qos_for(SEAM_TRACKED))

    def wait_exec(self, state: int, timeout: float = 30.0) -> ExecutionState | None:
        ok = self.ctx.spin_until(lambda: self.exec and self.exec[-1].state == state, timeout)
        return self.exec[-1] if ok else None

    def start_plan(self, arm, arrays, stamp_sec: int) -> pc.PlanGeometry:
        assert self.wait_exec(ExecutionState.STATE_IDLE), self.driver.output()
        self.pub_traj.publish(trajectory_msg(arm, arrays, stamp_sec))
        assert self.wait_exec(ExecutionState.STATE_EXECUTING), self.driver.output()
        t, q, on, ws, we, off = arrays
        plan = ex.plan_from_arrays(arm.joint_names, arm.joint_names, t, q, None, on, ws, we,
                                   off, 0.12, 21.0, (stamp_sec, 0))
        return pc.PlanGeometry(plan, arm)

    def publish_seams_until(self, geo, predicate, timeout: float, run_id: str = '') -> set:
        """Publish the tracked seam every 50 ms until predicate(); the stamps sent."""
        sent = set()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not predicate():
            msg = seam_msg(geo, self.ctx.node, run_id)
            sent.add((msg.header.stamp.sec, msg.header.stamp.nanosec))
            self.pub_seam.publish(msg)
            self.ctx.spin_until(predicate, 0.05)
        return sent


def test_a_tracked_seam_mid_weld_is_an_accepted_correction_then_a_lost_seam_ends_the_weld(
        ros_context, spawn, bus_sim, welder, arm, plan_arrays):
    rig = Rig(ros_context, spawn, bus_sim, welder, 'tracking:=true',
              'tracking_max_lost_distance:=0.005')
    geo = rig.start_plan(arm, plan_arrays(arm, duration=6.0), 100)
    assert ros_context.node.count_subscribers(SEAM_TRACKED) >= 1
    # a seam of another run is ignored (one warning)
    rig.pub_seam.publish(seam_msg(geo, ros_context.node, run_id='other-stack'))
    sent = rig.publish_seams_until(
        geo, lambda: any(c.accepted for c in rig.corrections), 10.0)
    accepted = [c for c in rig.corrections if c.accepted]
    assert accepted, (rig.corrections, rig.driver.output())
    c = accepted[0]
    assert (c.header.stamp.sec, c.header.stamp.nanosec) in sent
    assert c.header.frame_id == 'base_link' and c.plan_stamp.sec == 100 and not c.weld_ended
    assert 0.0 < c.latency < 1.0
    assert c.measured_offset == pytest.approx(OFFSET, abs=2e-5)
    assert len(c.tool_path) >= 2 and c.reason == ''
    print(f'correction latency (stamp -> bus process): {c.latency * 1000:.1f} ms')
    assert "ignoring SeamPath on /weld/seam_tracked of run 'other-stack'" in rig.driver.output()
    # the seam is no longer seen: after 5 mm of weld travel the weld ends, arc off first
    aborted = rig.wait_exec(ExecutionState.STATE_ABORTED, 20.0)
    assert aborted is not None, rig.driver.output()
    assert 'no seam found for' in aborted.reason and 'tracking_max_lost_distance' in \
        aborted.reason
    assert ros_context.spin_until(lambda: any(c.weld_ended for c in rig.corrections), 5.0)
    assert not welder.control(op='state')['arc_on']

    def tracking_status():
        for arr in reversed(rig.diagnostics):
            for st in arr.status:
                if st.name == 'weld_driver: tracking':
                    return {kv.key: kv.value for kv in st.values}
        return None
    assert ros_context.spin_until(lambda: (s := tracking_status()) is not None
                                  and int(s['welds_ended']) == 1, 5.0), rig.diagnostics
    status = tracking_status()
    assert int(status['corrections']) >= 1 and float(status['latency_p99_ms']) > 0
    assert int(status['other_run_ignored']) == 1
    assert rig.driver.alive()


def test_with_tracking_off_the_driver_does_not_listen(ros_context, spawn, bus_sim, welder, arm,
                                                      plan_arrays):
    rig = Rig(ros_context, spawn, bus_sim, welder)
    geo = rig.start_plan(arm, plan_arrays(arm, duration=3.0), 200)
    rig.publish_seams_until(geo, lambda: bool(rig.exec) and rig.exec[-1].state
                            != ExecutionState.STATE_EXECUTING, 20.0)
    assert rig.wait_exec(ExecutionState.STATE_DONE, 10.0), rig.driver.output()
    assert rig.corrections == []
    assert ros_context.node.count_subscribers(SEAM_TRACKED) == 0
    assert ros_context.node.count_publishers(TRACKING_CORRECTION) == 0
