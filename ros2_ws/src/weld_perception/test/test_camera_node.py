"""camera_node end to end: a video file written here, read through OpenCV, published over DDS."""

import cv2
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import CameraInfo, Image
from weld_msgs.qos import CAMERA_INFO, DIAGNOSTICS, IMAGE_RAW, qos_for

from weld_perception.image_conversion import image_to_array

pytestmark = pytest.mark.e2e


def write_video(path, n=12, size=(320, 256)):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 10.0, size)
    assert writer.isOpened()
    for k in range(n):
        img = np.full((size[1], size[0], 3), 40, np.uint8)
        cv2.rectangle(img, (10 + 10 * k, 50), (60 + 10 * k, 120), (200, 180, 160), -1)
        writer.write(img)
    writer.release()


def collect(ros_context):
    node = ros_context.node
    images, infos, diags = [], [], []
    node.create_subscription(Image, IMAGE_RAW, images.append, qos_for(IMAGE_RAW))
    node.create_subscription(CameraInfo, CAMERA_INFO, infos.append, qos_for(CAMERA_INFO))
    node.create_subscription(DiagnosticArray, DIAGNOSTICS, diags.append, qos_for(DIAGNOSTICS))
    return images, infos, diags


def test_video_file_frames_and_calibrated_info(spawn, ros_context, tmp_path):
    video = tmp_path / 'cell.avi'
    write_video(video)
    images, infos, _ = collect(ros_context)
    proc = spawn('node:weld_perception/camera_node', '--ros-args', '-p', f'source:={video}',
                 '-p', 'width:=320', '-p', 'height:=256', '-p', 'fps:=20.0')
    assert ros_context.spin_until(lambda: len(images) >= 15 and len(infos) >= 15, 30.0), \
        proc.output()
    img = images[-1]
    assert (img.width, img.height, img.encoding) == (320, 256, 'bgr8')
    assert img.header.frame_id == 'camera_optical_frame'
    pixels = image_to_array(img)
    assert pixels.shape == (256, 320, 3) and pixels.max() > 150
    info_stamps = {(i.header.stamp.sec, i.header.stamp.nanosec) for i in infos}
    assert (img.header.stamp.sec, img.header.stamp.nanosec) in info_stamps
    info = infos[-1]
    assert (info.width, info.height) == (320, 256)
    assert info.k[0] == pytest.approx(2500.0 / 4) and info.distortion_model == 'plumb_bob'
    stamps = [i.header.stamp.sec + 1e-9 * i.header.stamp.nanosec for i in images]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))          # stamped at capture
    assert len(images) >= 13                                         # the file loops


def test_missing_source_is_reported_and_reopened(spawn, ros_context, tmp_path):
    video = tmp_path / 'later.avi'
    images, _, diags = collect(ros_context)
    proc = spawn('node:weld_perception/camera_node', '--ros-args', '-p', f'source:={video}',
                 '-p', 'width:=320', '-p', 'height:=256', '-p', 'reopen_period:=0.2')

    def error_reported():
        return any(st.level == DiagnosticStatus.ERROR and 'cannot open' in st.message
                   for d in diags for st in d.status)
    assert ros_context.spin_until(error_reported, 30.0), proc.output()
    assert not images
    write_video(video)                                   # the camera comes back
    assert ros_context.spin_until(lambda: len(images) >= 3, 30.0), proc.output()
    assert proc.alive()
    assert 'cannot open camera source' in proc.output()
