"""One fully populated message of every weld_msgs type, for round-trip and DDS tests."""

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Point32
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from weld_msgs.msg import (ExecutionState, JointPath, SeamPath, TorchState, TrackingCorrection,
                           WeldTrajectory)

JOINTS = ['base_yaw', 'shoulder', 'elbow']


def header() -> Header:
    return Header(stamp=Time(sec=1765700000, nanosec=123456789), frame_id='base_link')


def seam_path() -> SeamPath:
    return SeamPath(
        header=header(), found=True, reason='',
        points=[Point(x=0.2, y=-0.05 + 0.01 * i, z=0.0) for i in range(11)],
        image_points=[Point32(x=640.0, y=100.0 + 80.0 * i, z=0.0) for i in range(11)],
        gap_width=0.0015, gap_width_px=8.2, confidence=0.9375,
        orientation=SeamPath.ORIENTATION_VERTICAL, joint_type=SeamPath.JOINT_BUTT,
        stability=0.0000152587890625, frames_used=7)


def joint_path() -> JointPath:
    return JointPath(
        header=header(), joint_names=JOINTS,
        points=[JointTrajectoryPoint(positions=[0.1 * i, 0.5, -1.5]) for i in range(4)],
        targets=[Point(x=0.25, y=0.01 * i, z=0.015) for i in range(4)],
        position_error=[1e-9, 2e-9, 0.0, 5e-10], solver='anfis+dls(3)', travel_speed=0.005)


def weld_trajectory() -> WeldTrajectory:
    points = [JointTrajectoryPoint(positions=[0.0, 1.2, -1.8], velocities=[0.0] * 3,
                                   accelerations=[0.0] * 3,
                                   time_from_start=Duration(sec=k, nanosec=500_000_000))
              for k in range(3)]
    return WeldTrajectory(
        header=header(), trajectory=JointTrajectory(header=header(), joint_names=JOINTS,
                                                    points=points),
        arc_on_time=2.0, weld_start_time=2.5, weld_end_time=62.5, arc_off_time=63.0,
        travel_speed=0.005, requested_travel_speed=0.006, seam_length=0.3,
        wire_feed_speed=0.1, voltage=19.5, note='limited by shoulder velocity')


def torch_state() -> TorchState:
    return TorchState(header=header(), state=TorchState.STATE_ARC_ON, arc_on=True, gas_on=True,
                      wire_feed_speed=0.1, voltage=19.5, backend='sim', fault='')


def execution_state() -> ExecutionState:
    return ExecutionState(header=header(), state=ExecutionState.STATE_EXECUTING, progress=0.375,
                          time_from_start=26.1, following_error=0.0021,
                          plan_stamp=Time(sec=1765700000, nanosec=1), reason='')


def tracking_correction() -> TrackingCorrection:
    return TrackingCorrection(header=header(), run_id='run-1', plan_stamp=Time(sec=1765700000,
                                                                            nanosec=1),
                              accepted=True, reason='', weld_ended=False, time_from_start=12.5,
                              measured_offset=0.0012, applied_offset=0.0009, latency=0.011,
                              tool_path=[Point(x=0.2, y=0.01, z=0.008),
                                         Point(x=0.3, y=0.011, z=0.008)])


#: topic used in the DDS test -> factory
SAMPLES = {
    '/test/seam_path': seam_path,
    '/test/joint_path': joint_path,
    '/test/weld_trajectory': weld_trajectory,
    '/test/torch_state': torch_state,
    '/test/execution_state': execution_state,
    '/test/tracking_correction': tracking_correction,
}
