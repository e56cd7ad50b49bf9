"""The camera_sim node: its parameter table and config file, --help and refusals, and in a
private rclpy context: images, camera info and the ground truth, the torch after /joint_states,
the arc after /weld/torch_state."""

import math
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest
from weld_node.parameters import config_file_problems

from weld_sim.node_parameters import CAMERA_SIM

PACKAGE = pathlib.Path(__file__).resolve().parents[1]
EXE = PACKAGE.parents[1] / 'install' / 'weld_sim' / 'lib' / 'weld_sim' / 'camera_sim'


def test_the_config_file_holds_the_table_defaults():
    assert config_file_problems(CAMERA_SIM, PACKAGE / 'config' / 'camera_sim.yaml') == []


def test_help_answers_and_bad_settings_exit_2(tmp_path):
    out = subprocess.run([sys.executable, str(EXE), '--help'], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    for name in CAMERA_SIM:
        assert f'\n  {name}' in out.stdout
    out = subprocess.run([sys.executable, str(EXE), '--ros-args', '-p', 'fps:=0.0'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and 'fps' in out.stderr and 'refused to start' in out.stderr
    bad = tmp_path / 'bad.yaml'
    bad.write_text('scene: {base: oblique}\nmotion: {ramp_time: -2.0}\n')
    out = subprocess.run([sys.executable, str(EXE), '--ros-args', '-p', f'scenario:={bad}'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert str(bad) in out.stderr and 'motion.ramp_time = -2.0' in out.stderr


def _ik(arm, p):
    x, y, z = p
    r, h = math.hypot(x, y), z - arm.d1
    t3 = -math.acos((r * r + h * h - arm.a2 ** 2 - arm.a3 ** 2) / (2 * arm.a2 * arm.a3))
    t2 = math.atan2(h, r) - math.atan2(arm.a3 * math.sin(t3), arm.a2 + arm.a3 * math.cos(t3))
    return [math.atan2(y, x), t2, t3]


def test_the_node_publishes_the_camera_and_the_truth_and_draws_the_torch(ros_context):
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CameraInfo, Image, JointState
    from weld_geometry.arm_model import load_arm
    from weld_msgs.msg import SeamPath, TorchState
    from weld_msgs.qos import (CAMERA_INFO, GROUND_TRUTH_SEAM, IMAGE_RAW, JOINT_STATES,
                               TORCH_STATE, qos_for)
    from weld_perception.image_conversion import image_to_array

    from weld_sim.camera_sim_node import CameraSimNode
    from weld_sim.cell_scenario import load_scenario, shipped_scenario

    path = str(shipped_scenario('drift_3mm_gap'))
    scenario = load_scenario(path)
    node = CameraSimNode(context=ros_context.context, parameter_overrides=[
        Parameter('scenario', value=path), Parameter('fps', value=10.0)])
    ros_context.executor.add_node(node)
    test = ros_context.node
    images, infos, truths = [], [], []
    test.create_subscription(Image, IMAGE_RAW, images.append, qos_for(IMAGE_RAW))
    test.create_subscription(CameraInfo, CAMERA_INFO, infos.append, qos_for(CAMERA_INFO))
    test.create_subscription(SeamPath, GROUND_TRUTH_SEAM, truths.append,
                             qos_for(GROUND_TRUTH_SEAM))
    joints = test.create_publisher(JointState, JOINT_STATES, qos_for(JOINT_STATES))
    torch = test.create_publisher(TorchState, TORCH_STATE, qos_for(TORCH_STATE))
    try:
        assert ros_context.spin_until(lambda: images and infos and truths, 60.0), \
            (len(images), len(infos), len(truths), node.state, node.error)
        img = images[-1]
        assert (img.width, img.height, img.encoding) == (1280, 1024, 'mono8')
        assert img.header.frame_id == 'camera_optical_frame'
        stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in images}
        assert (infos[-1].header.stamp.sec, infos[-1].header.stamp.nanosec) in stamps
        assert (infos[-1].width, infos[-1].height) == (1280, 1024)
        truth = truths[-1]
        assert truth.header.frame_id == 'base_link' and truth.run_id == '' and truth.found
        assert (truth.header.stamp.sec, truth.header.stamp.nanosec) in stamps
        points = np.array([[p.x, p.y, p.z] for p in truth.points])
        np.testing.assert_allclose(points, scenario.seam_at(0.0), atol=1e-9)
        before = image_to_array(images[-1]).astype(int)

        # the torch goes where FK of the joint state puts it
        arm = load_arm()
        tip = scenario.seam_at(0.0)[20] + [0.0, 0.0, arm.contact_tip_to_work]
        state = JointState(name=arm.joint_names, position=_ik(arm, tip))
        u, v = np.round(scenario.camera.project(tip[None, :])[0]).astype(int)
        sent = time.time()

        def torch_seen():
            joints.publish(state)
            for m in images:
                if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 > sent + 0.2:
                    win = image_to_array(m).astype(int)[v - 10:v + 11, u - 10:u + 11]
                    return np.mean(np.abs(win - before[v - 10:v + 11, u - 10:u + 11])) > 20
            return False
        assert ros_context.spin_until(torch_seen, 20.0)

        # the arc: heat time runs (the plates move, the truth goes with every frame) and the
        # glare saturates at the arc
        lit = TorchState(state=TorchState.STATE_ARC_ON, arc_on=True, gas_on=True)
        lit.header.stamp = test.get_clock().now().to_msg()
        torch.publish(lit)
        truths.clear()
        assert ros_context.spin_until(
            lambda: truths and 'heat time 0.000' not in truths[-1].reason, 20.0)
        assert ros_context.spin_until(
            lambda: images and image_to_array(images[-1])[v - 5:v + 6, u - 5:u + 6].min() > 240,
            10.0)
        assert node.frames > 0 and node.bead.items
    finally:
        ros_context.executor.remove_node(node)
        node.destroy_node()


@pytest.mark.parametrize('encoding, pixel_format', [('jpeg', 'mono8'), ('raw', 'bgr8')])
def test_jpeg_and_bgr8_frames(ros_context, encoding, pixel_format):
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CompressedImage, Image
    from weld_msgs.qos import IMAGE_COMPRESSED, IMAGE_RAW, qos_for
    from weld_perception.image_conversion import compressed_to_array, image_to_array

    from weld_sim.camera_sim_node import CameraSimNode
    from weld_sim.cell_scenario import shipped_scenario

    node = CameraSimNode(context=ros_context.context, parameter_overrides=[
        Parameter('scenario', value=str(shipped_scenario('drift_3mm_gap'))),
        Parameter('fps', value=5.0), Parameter('encoding', value=encoding),
        Parameter('pixel_format', value=pixel_format)])
    ros_context.executor.add_node(node)
    got = []
    msg_type, topic = (CompressedImage, IMAGE_COMPRESSED) if encoding == 'jpeg' else \
        (Image, IMAGE_RAW)
    ros_context.node.create_subscription(msg_type, topic, got.append, qos_for(topic))
    try:
        assert ros_context.spin_until(lambda: got, 60.0), (node.state, node.error)
        if encoding == 'jpeg':
            assert got[-1].format == 'jpeg'
            assert compressed_to_array(got[-1], mono=True).shape == (1024, 1280)
        else:
            pixels = image_to_array(got[-1])
            assert got[-1].encoding == 'bgr8' and pixels.shape == (1024, 1280, 3)
            assert np.array_equal(pixels[..., 0], pixels[..., 2])     # the same grey
    finally:
        ros_context.executor.remove_node(node)
        node.destroy_node()
