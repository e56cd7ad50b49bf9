"""seam_detector node end to end: real process, frames over DDS, SeamPath and diagnostics out."""

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from weld_msgs.msg import SeamPath
from weld_msgs.qos import (CAMERA_INFO, DIAGNOSTICS, IMAGE_COMPRESSED, IMAGE_RAW, SEAM_IMAGE,
                           SEAM_PATH, qos_for)

from weld_perception.camera_model import load_camera_model
from weld_perception.camera_node import camera_info_msg

from weld_sim import scene_renderer as sr
from weld_perception.image_conversion import fill_compressed_msg, fill_image_msg

pytestmark = pytest.mark.e2e


@pytest.fixture(scope='module')
def frame():
    return sr.render_frame(sr.scene_by_name('oblique'), 0)


def test_node_publishes_the_seam_and_survives_bad_frames(spawn, ros_context, frame):
    proc = spawn('node:weld_perception/seam_detector', '--ros-args', '-p',
                 'temporal_window:=3')
    node = ros_context.node
    img_pub = node.create_publisher(Image, IMAGE_RAW, qos_for(IMAGE_RAW))
    comp_pub = node.create_publisher(CompressedImage, IMAGE_COMPRESSED,
                                     qos_for(IMAGE_COMPRESSED))
    seams, diags, annotated = [], [], []
    node.create_subscription(Image, SEAM_IMAGE, annotated.append, qos_for(SEAM_IMAGE))
    node.create_subscription(SeamPath, SEAM_PATH, seams.append, qos_for(SEAM_PATH))
    node.create_subscription(DiagnosticArray, DIAGNOSTICS, diags.append, qos_for(DIAGNOSTICS))
    rgb = np.ascontiguousarray(frame.image[:, :, ::-1])

    def publish(sec, kind='rgb8'):
        if kind == 'jpeg':
            msg = fill_compressed_msg(CompressedImage(), frame.image, 'jpeg')
            msg.header.stamp = Time(sec=sec)
            comp_pub.publish(msg)
            return
        msg = Image()
        msg.header.stamp = Time(sec=sec)
        if kind == 'bad_encoding':
            msg.height, msg.width, msg.encoding, msg.step = 4, 4, 'yuv422', 8
            msg.data = bytes(32)
        elif kind == 'truncated':
            msg.height, msg.width, msg.encoding, msg.step = 1024, 1280, 'bgr8', 3840
            msg.data = bytes(1000)
        else:
            fill_image_msg(msg, rgb, 'rgb8')
        img_pub.publish(msg)

    def wait_stamp(sec, timeout=40.0):
        deadline_ok = ros_context.spin_until(
            lambda: any(s.header.stamp.sec == sec for s in seams), timeout)
        return next((s for s in seams if s.header.stamp.sec == sec), None) if deadline_ok \
            else None

    got = None
    for sec in range(1, 60):                      # until discovery has happened
        publish(sec)
        got = wait_stamp(sec, timeout=1.0)
        if got is not None:
            break
    assert got is not None, proc.output()
    assert got.found and got.header.frame_id == 'base_link', got.reason
    assert len(got.points) == len(got.image_points) >= 2
    truth = frame.seam_base
    ends = np.array([[p.x, p.y] for p in (got.points[0], got.points[-1])])
    err = min(np.abs(ends - truth[[0, -1], :2]).max(), np.abs(ends - truth[[-1, 0], :2]).max())
    assert err < 3e-3
    assert got.gap_width == pytest.approx(frame.gap_m, abs=0.3e-3)
    assert got.orientation == frame.orientation

    info_pub = node.create_publisher(CameraInfo, CAMERA_INFO, qos_for(CAMERA_INFO))
    info = camera_info_msg(load_camera_model(), 'camera_optical_frame')   # agrees with file
    for _ in range(3):
        info_pub.publish(info)
        ros_context.spin_until(lambda: False, 0.2)
    def bad_frames():
        counts = [int(kv.value) for d in diags for st in d.status for kv in st.values
                  if kv.key == 'bad_frames']
        return max(counts, default=0)

    # one at a time: the node works on the newest frame only, so a frame that arrives while
    # another waits replaces it (dropped, by design)
    publish(100, 'bad_encoding')
    assert ros_context.spin_until(lambda: bad_frames() >= 1, 10.0), proc.output()
    publish(101, 'truncated')
    assert ros_context.spin_until(lambda: bad_frames() >= 2, 10.0), proc.output()
    publish(102, 'jpeg')
    later = wait_stamp(102)
    assert later is not None and later.found and later.frames_used >= 2
    assert not any(s.header.stamp.sec in (100, 101) for s in seams)
    assert proc.alive()
    assert ros_context.spin_until(
        lambda: any(kv.key == 'intrinsics' and kv.value == 'file'
                    for d in diags[-3:] for st in d.status for kv in st.values), 5.0)
    assert 'agrees with the calibration file' in proc.output()
    # the annotated image (half size by default), stamped like its source frame
    # (best effort, 1 MB: under load a frame can be lost, so offer a few)
    for sec in range(200, 230):
        if annotated:
            break
        publish(sec)
        ros_context.spin_until(lambda: bool(annotated), 1.0)
    assert annotated, proc.output()
    assert (annotated[-1].width, annotated[-1].height) == (640, 512)
    assert annotated[-1].encoding == 'bgr8'
    log = proc.output()
    assert 'yuv422' in log and 'truncated image' in log
    assert log.count('yuv422') == 1


def test_recorded_bag_played_into_the_node_gives_the_ground_truth_seam(spawn, ros_context):
    """bag_player (bags issue) -> seam_detector, over DDS: the seam path of the recorded
    t_joint scene matches the bag's own /ground_truth/seam."""
    import pathlib
    from weld_msgs.qos import GROUND_TRUTH_SEAM
    bag = pathlib.Path(__file__).resolve().parents[4] / 'bags' / 't_joint.mcap'
    if not bag.exists():
        pytest.skip(f'{bag} not present')
    seams, truth = [], []
    node = ros_context.node
    node.create_subscription(SeamPath, SEAM_PATH, seams.append, qos_for(SEAM_PATH))
    node.create_subscription(SeamPath, GROUND_TRUTH_SEAM, truth.append,
                             qos_for(GROUND_TRUTH_SEAM))
    detector = spawn('node:weld_perception/seam_detector')
    player = spawn('node:weld_bags/bag_player', str(bag), '--loop', '--delay', '1.0')
    ok = ros_context.spin_until(lambda: bool(truth) and sum(s.found for s in seams) >= 3, 60.0)
    assert ok, detector.output() + player.output()
    got = [s for s in seams if s.found][-1]
    gt = truth[-1]
    assert got.joint_type == gt.joint_type == SeamPath.JOINT_T
    assert got.orientation == gt.orientation
    ends = np.array([[p.x, p.y] for p in (got.points[0], got.points[-1])])
    true_ends = np.array([[p.x, p.y] for p in (gt.points[0], gt.points[-1])])
    err = min(np.abs(ends - true_ends).max(), np.abs(ends - true_ends[::-1]).max())
    assert err < 2e-3
    assert got.gap_width == pytest.approx(gt.gap_width, abs=0.3e-3)
    assert got.stability < 0.1e-3 and got.frames_used >= 2
