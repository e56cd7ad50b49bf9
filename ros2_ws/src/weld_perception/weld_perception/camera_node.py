"""The camera_node: frames from any source OpenCV opens, published as Image + CameraInfo.

A V4L2 device (``/dev/video0`` or ``0``), a video file, or a GStreamer/URL source. A capture
thread reads frames, stamps each right after capture, resizes it to the configured size when
the source delivers another, and publishes /camera/image_raw with the calibrated
/camera/camera_info of the same stamp (sensor-data QoS). Files are paced at ``fps`` and loop
when ``loop`` is true. A source that fails or disappears is reported (log and /diagnostics) and
reopened every ``reopen_period`` seconds until it is back.

A calibration file that cannot be loaded, or whose size is neither the published size nor an
exact n x n binning of it (camera_model.fit_camera_to_image), is never replaced by the package
default nor scaled to fit: frames are still published, but no /camera/camera_info, and
/diagnostics is ERROR with the reason.
"""

from __future__ import annotations

import pathlib
import sys
import threading
import time

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from weld_msgs.qos import CAMERA_INFO, DIAGNOSTICS, IMAGE_COMPRESSED, IMAGE_RAW, qos_for
from weld_node.node_runner import declare_parameters, run_node

from weld_perception.camera_model import (CameraModelError, fill_camera_info_msg,
                                          fit_camera_to_image, load_camera_model)
from weld_perception.image_conversion import fill_compressed_msg, fill_image_msg
from weld_perception.node_parameters import CAMERA_NODE


def camera_info_msg(model, frame_id: str) -> CameraInfo:
    """sensor_msgs/CameraInfo of a CameraModel (camera_model.fill_camera_info_msg)."""
    return fill_camera_info_msg(CameraInfo(), model, frame_id)


def open_source(source: str) -> cv2.VideoCapture:
    """cv2.VideoCapture of a device index ('0'), a device path, a file or a pipeline."""
    if source.isdigit():
        return cv2.VideoCapture(int(source))
    return cv2.VideoCapture(source)


class CameraNode(Node):
    """Publishes frames of an OpenCV source with calibrated camera info."""

    PARAMETERS = CAMERA_NODE

    def __init__(self, **kwargs):
        super().__init__('camera_node', **kwargs)
        declare_parameters(self, self.PARAMETERS)
        g = self.get_parameter
        self.source = str(g('source').value)
        self.size = (int(g('width').value), int(g('height').value))
        self.fps = float(g('fps').value)
        self.frame_id = str(g('frame_id').value)
        self.loop = bool(g('loop').value)
        self.reopen_period = float(g('reopen_period').value)
        self.publish_compressed = bool(g('publish_compressed').value)
        calib = str(g('calibration_file').value)
        self.info = None               # no camera_info at all rather than a wrong one
        self.calibration_error = ''
        try:
            model = load_camera_model(camera_info=calib or None)
            fit = fit_camera_to_image(model, *self.size)
            if not fit.ok:
                raise CameraModelError(f'{calib or "package camera_info.yaml"}: {fit.reason}')
            if fit.note:
                self.get_logger().info(fit.note)
            self.info = camera_info_msg(fit.camera, self.frame_id)
        except CameraModelError as exc:
            self.calibration_error = f'calibration: {exc}'
            self.get_logger().error(f'{self.calibration_error}; publishing frames without '
                                    '/camera/camera_info')
        self.image_pub = self.create_publisher(Image, IMAGE_RAW, qos_for(IMAGE_RAW))
        self.info_pub = self.create_publisher(CameraInfo, CAMERA_INFO, qos_for(CAMERA_INFO))
        self.comp_pub = self.create_publisher(CompressedImage, IMAGE_COMPRESSED,
                                              qos_for(IMAGE_COMPRESSED)) \
            if self.publish_compressed else None
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS,
                                              qos_for(DIAGNOSTICS))
        self.create_timer(1.0, self._publish_diagnostics)
        self.is_file = pathlib.Path(self.source).is_file() and \
            not self.source.startswith('/dev/')
        self.state = 'opening'
        self.frames = 0
        self.outages = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='camera', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        cap = None
        period = 1.0 / self.fps
        next_time = time.monotonic()
        reported = False
        while not self._stop.is_set():
            if cap is None:
                self.is_file = pathlib.Path(self.source).is_file() and \
                    not self.source.startswith('/dev/')
                cap = open_source(self.source)
                if not cap.isOpened():
                    cap.release()
                    cap = None
                    if not reported:
                        self.get_logger().error(f'cannot open camera source {self.source!r}; '
                                                f'retrying every {self.reopen_period} s')
                        reported = True
                    self.state = 'unavailable'
                    self._stop.wait(self.reopen_period)
                    continue
                if not self.is_file:
                    cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.size[0])
                    cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.size[1])
                    cap.set(cv2.CAP_PROP_FPS, self.fps)
                if reported or self.state == 'lost':
                    self.get_logger().info(f'camera source {self.source!r} is back')
                reported = False
                self.state = 'streaming'
            ok, frame = cap.read()
            stamp = self.get_clock().now().to_msg()          # at capture
            if not ok or frame is None:
                if self.is_file and self.loop and self.frames > 0 and \
                        cap.get(cv2.CAP_PROP_POS_FRAMES) > 0:
                    cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                    ok, frame = cap.read()
                    stamp = self.get_clock().now().to_msg()
                if not ok or frame is None:
                    cap.release()
                    cap = None
                    self.outages += 1
                    self.state = 'lost'
                    self.get_logger().error(f'camera source {self.source!r} stopped '
                                            f'delivering frames; reopening every '
                                            f'{self.reopen_period} s')
                    reported = True
                    self._stop.wait(self.reopen_period)
                    continue
            if (frame.shape[1], frame.shape[0]) != self.size:
                frame = cv2.resize(frame, self.size, interpolation=cv2.INTER_AREA)
            self._publish(frame, stamp)
            if self.is_file:
                next_time += period
                delay = next_time - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    next_time = time.monotonic()
        if cap is not None:
            cap.release()

    def _publish(self, frame: np.ndarray, stamp) -> None:
        img = Image()
        img.header.stamp = stamp
        img.header.frame_id = self.frame_id
        fill_image_msg(img, frame, 'bgr8' if frame.ndim == 3 else 'mono8')
        self.image_pub.publish(img)
        if self.info is not None:
            self.info.header.stamp = stamp
            self.info_pub.publish(self.info)
        if self.comp_pub is not None:
            comp = CompressedImage()
            comp.header = img.header
            fill_compressed_msg(comp, frame, 'jpeg')
            self.comp_pub.publish(comp)
        self.frames += 1

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus()
        status.name = 'camera_node'
        status.hardware_id = self.source
        status.level = DiagnosticStatus.OK if self.state == 'streaming' else \
            DiagnosticStatus.ERROR
        status.message = {'streaming': 'streaming', 'opening': 'opening the source',
                          'unavailable': f'cannot open {self.source}',
                          'lost': f'{self.source} disappeared; reopening'}[self.state]
        if self.calibration_error:
            status.level = DiagnosticStatus.ERROR
            status.message = f'{status.message}; no camera_info: {self.calibration_error}'
        status.values = [KeyValue(key='frames_published', value=str(self.frames)),
                         KeyValue(key='outages', value=str(self.outages)),
                         KeyValue(key='state', value=self.state)]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self.diag_pub.publish(msg)

    def destroy_node(self):
        self._stop.set()
        self._thread.join(timeout=5.0)
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """The node; args: the command line with the program name first (None = sys.argv)."""
    return run_node(CameraNode, args)


if __name__ == '__main__':
    sys.exit(main())
