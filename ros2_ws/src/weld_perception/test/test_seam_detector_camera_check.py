"""In-process (private rclpy context): a camera that does not fit the images means no weld.

seam_detector: found=false with the reason on /weld/seam_path and ERROR on /diagnostics.
camera_node: frames, but no /camera/camera_info, and ERROR on /diagnostics.
Also: a frame cut short by a stop is not reported as a failure of seam_detector.
"""

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image
from weld_msgs.msg import SeamPath
from weld_msgs.qos import CAMERA_INFO, DIAGNOSTICS, IMAGE_RAW, SEAM_PATH, qos_for
from weld_sim import scene_renderer as sr

from weld_perception.camera_model import load_camera_model
from weld_perception.camera_node import CameraNode, camera_info_msg
from weld_perception.image_conversion import fill_image_msg
from weld_perception.seam_detector_node import SeamDetectorNode


@pytest.fixture(scope='module')
def frame():
    return sr.render_frame(sr.scene_by_name('oblique'), 0)


class Rig:
    """The node under test and a test node in one private context and executor."""

    def __init__(self, ros_context, **params):
        self.ctx = ros_context
        overrides = [Parameter(k, value=v) for k, v in dict(temporal_window=1,
                                                             diagnostics_period=0.2,
                                                             **params).items()]
        self.detector = SeamDetectorNode(context=ros_context.context,
                                         parameter_overrides=overrides)
        ros_context.executor.add_node(self.detector)
        node = ros_context.node
        self.images = node.create_publisher(Image, IMAGE_RAW, qos_for(IMAGE_RAW))
        self.infos = node.create_publisher(CameraInfo, CAMERA_INFO, qos_for(CAMERA_INFO))
        self.seams: list[SeamPath] = []
        self.diags: list[DiagnosticArray] = []
        node.create_subscription(SeamPath, SEAM_PATH, self.seams.append, qos_for(SEAM_PATH))
        node.create_subscription(DiagnosticArray, DIAGNOSTICS, self.diags.append,
                                 qos_for(DIAGNOSTICS))

    def seam_for(self, image: np.ndarray, sec: int, tries: int = 20) -> SeamPath:
        """Publish image (stamp sec, again until it is answered) and return its SeamPath."""
        msg = Image()
        msg.header.stamp = Time(sec=sec)
        fill_image_msg(msg, image, 'bgr8' if image.ndim == 3 else 'mono8')
        for _ in range(tries):
            self.images.publish(msg)
            if self.ctx.spin_until(lambda: any(s.header.stamp.sec == sec for s in self.seams),
                                   2.0):
                return next(s for s in self.seams if s.header.stamp.sec == sec)
        raise AssertionError(f'no SeamPath for the frame stamped {sec}')

    def last_diag(self) -> DiagnosticStatus:
        """The first diagnostics made after now: one published earlier (before the last
        frame was answered) may still arrive after it on a busy host."""
        now = self.detector.get_clock().now().nanoseconds

        def newer(m) -> bool:
            return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec >= now
        assert self.ctx.spin_until(lambda: any(newer(m) for m in self.diags), 5.0)
        return next(m for m in self.diags if newer(m)).status[0]

    def close(self):
        self.ctx.executor.remove_node(self.detector)
        self.detector.destroy_node()


@pytest.fixture
def rig(ros_context):
    rigs = []

    def make(**params):
        rigs.append(Rig(ros_context, **params))
        return rigs[-1]
    yield make
    for r in rigs:
        r.close()


def test_an_image_of_another_size_is_refused_not_scaled(rig, frame):
    r = rig()
    good = r.seam_for(frame.image, 1)
    assert good.found, good.reason                         # the right size is detected
    other = np.ascontiguousarray(np.resize(frame.image, (1080, 1920, 3)))
    got = r.seam_for(other, 2)
    assert not got.found and len(got.points) == 0
    assert 'image 1920x1080 px does not fit the calibration 1280x1024' in got.reason
    status = r.last_diag()
    assert status.level == DiagnosticStatus.ERROR and '1920x1080' in status.message
    # an exact 2 x 2 binning of the calibrated size is accepted (scaled, stated once)
    binned = np.ascontiguousarray(frame.image[::2, ::2])
    got = r.seam_for(binned, 3)
    assert 'does not fit' not in got.reason


def test_a_missing_calibration_file_stops_detection_naming_it(rig, frame, tmp_path):
    missing = tmp_path / 'no_such_calibration.yaml'
    r = rig(calibration_file=str(missing))
    got = r.seam_for(frame.image, 1)
    assert not got.found
    assert str(missing) in got.reason and 'does not exist' in got.reason
    status = r.last_diag()
    assert status.level == DiagnosticStatus.ERROR and str(missing) in status.message


def test_a_camera_info_that_disagrees_with_the_file_is_refused(rig, frame):
    r = rig()
    assert r.seam_for(frame.image, 1).found
    info = camera_info_msg(load_camera_model(), 'camera_optical_frame')
    info.k = [2490.0] + list(info.k[1:])          # fx 0.4 % short: 3 px at the image corner
    for _ in range(5):
        r.infos.publish(info)
        r.ctx.spin_until(lambda: bool(r.detector.topic_problem), 0.3)
    assert 'disagrees with the calibration file' in r.detector.topic_problem
    got = r.seam_for(frame.image, 2)
    assert not got.found and 'disagrees with the calibration file' in got.reason
    assert 'camera_info_tolerance_px 1' in got.reason
    assert r.last_diag().level == DiagnosticStatus.ERROR
    # the file's own camera_info agrees: detection resumes
    agree = camera_info_msg(load_camera_model(), 'camera_optical_frame')
    for _ in range(5):
        r.infos.publish(agree)
        r.ctx.spin_until(lambda: not r.detector.topic_problem, 0.3)
    assert r.seam_for(frame.image, 3).found


def test_topic_intrinsics_are_checked_against_the_image(rig, frame):
    r = rig(intrinsics_source='topic')
    got = r.seam_for(frame.image, 1)
    assert not got.found and 'no /camera/camera_info received yet' in got.reason
    info = camera_info_msg(load_camera_model(), 'camera_optical_frame')
    info.width, info.height = 1920, 1080          # a camera_info of another camera mode
    for _ in range(5):
        r.infos.publish(info)
        r.ctx.spin_until(lambda: r.detector.topic_camera is not None, 0.3)
    got = r.seam_for(frame.image, 2)
    assert not got.found and 'image 1280x1024 px does not fit the calibration 1920x1080' \
        in got.reason


@pytest.mark.parametrize('params, reason', [
    (dict(calibration_file='/nonexistent/camera.yaml'),
     'calibration file /nonexistent/camera.yaml does not exist'),
    (dict(width=1920, height=1080),
     'image 1920x1080 px does not fit the calibration 1280x1024')])
def test_camera_node_publishes_no_camera_info_it_cannot_stand_behind(ros_context, tmp_path,
                                                                     params, reason):
    import cv2
    video = tmp_path / 'cell.avi'
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 10.0, (320, 256))
    for _ in range(5):
        writer.write(np.full((256, 320, 3), 90, np.uint8))
    writer.release()
    overrides = [Parameter(k, value=v) for k, v in dict(source=str(video), fps=20.0,
                                                         **params).items()]
    camera = CameraNode(context=ros_context.context, parameter_overrides=overrides)
    ros_context.executor.add_node(camera)
    try:
        node = ros_context.node
        images, infos, diags = [], [], []
        node.create_subscription(Image, IMAGE_RAW, images.append, qos_for(IMAGE_RAW))
        node.create_subscription(CameraInfo, CAMERA_INFO, infos.append, qos_for(CAMERA_INFO))
        node.create_subscription(DiagnosticArray, DIAGNOSTICS, diags.append,
                                 qos_for(DIAGNOSTICS))
        assert ros_context.spin_until(lambda: len(images) >= 5 and len(diags) >= 2, 20.0)
        assert infos == []
        status = diags[-1].status[0]
        assert status.level == DiagnosticStatus.ERROR and reason in status.message
    finally:
        ros_context.executor.remove_node(camera)
        camera.destroy_node()


def test_a_frame_cut_short_by_a_stop_is_not_reported_as_a_failure():
    """A signal that shuts the context down while a frame is processed makes its publish fail
    ("context is invalid"): the worker ends quietly. An error with the context up is a failure:
    reported once, and the worker goes on."""
    import time

    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    node = SeamDetectorNode(context=context)
    seen = []

    def process(msg):
        seen.append(msg)
        if msg == 'bug':
            raise ValueError('a bug')
        context.try_shutdown()
        raise RuntimeError("Failed to publish: publisher's context is invalid")

    node._process = process

    def hand(msg):
        with node._lock:
            node._latest = msg
            node._lock.notify()

    try:
        hand('bug')
        deadline = time.monotonic() + 5.0
        while 'exception ValueError' not in node._reported and time.monotonic() < deadline:
            time.sleep(0.01)
        assert 'exception ValueError' in node._reported and node._worker.is_alive()
        hand('stop')
        node._worker.join(5.0)
        assert not node._worker.is_alive() and seen == ['bug', 'stop']
        assert node._reported == {'exception ValueError'}
    finally:
        node.destroy_node()
        context.try_shutdown()
