"""The numpy CDR encoding of a WeldTrajectory equals what rclpy serialises from the message."""

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header
from weld_msgs.cdr import header_stamp, string_after_header
from weld_msgs.msg import WeldTrajectory

from weld_geometry.arm_model import load_arm
from weld_kinematics.kinematics import inverse_position
from weld_kinematics.trajectory_planner import PlannerConfig, plan_weld
from weld_kinematics.trajectory_planner_node import plan_to_message
from weld_kinematics.trajectory_wire import encode_weld_trajectory


@pytest.fixture(scope='module')
def arm():
    return load_arm()


@pytest.mark.parametrize('frame_id, speed, period, run_id', [
    ('base_link', 0.0, 0.01, 'run-20261215T184500Z-4242'), ('b', 0.5, 0.01, ''),
    ('', 0.02, 0.003, 'r'), ('abcdefg', 0.0, 0.07, 'run-abc')])
def test_encoded_bytes_are_the_rclpy_serialisation(arm, frame_id, speed, period, run_id):
    n = 41
    p = np.stack([np.linspace(0.2, 0.24, n), np.linspace(0.0, 0.01, n), np.full(n, arm.torch_z)],
                 axis=-1)
    plan = plan_weld(arm, inverse_position(arm, p).q, PlannerConfig(sample_period=period),
                     travel_speed=speed)
    header = Header(stamp=Time(sec=1234, nanosec=987654321), frame_id=frame_id)
    data = encode_weld_trajectory(plan, arm.joint_names, 1234, 987654321, frame_id, run_id)
    reference = plan_to_message(plan, arm, header, run_id)
    msg = deserialize_message(data, WeldTrajectory)
    # Field by field (message equality compares every field and array). The bytes themselves
    # cannot be compared: Fast CDR leaves its padding bytes and spare capacity uninitialised.
    assert msg == reference
    assert len(serialize_message(reference)) >= len(data)
    assert msg.header == header and msg.trajectory.header == header
    assert list(msg.trajectory.joint_names) == arm.joint_names
    assert len(msg.trajectory.points) == len(plan.time)
    assert np.array_equal([pt.accelerations for pt in msg.trajectory.points],
                          plan.accelerations)
    assert msg.note == plan.note and msg.voltage == plan.voltage
    assert header_stamp(data) == (1234, 987654321)
    # The driver reads run_id from the raw bytes (weld_msgs.cdr) before it takes a plan.
    assert msg.run_id == run_id and string_after_header(data) == run_id
    assert string_after_header(serialize_message(reference)) == run_id

