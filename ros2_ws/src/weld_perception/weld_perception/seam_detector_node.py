"""The seam_detector node: camera images in, weld_msgs/SeamPath in base_link out.

Subscribes /camera/image_raw (mono8, bgr8, rgb8, bgra8, rgba8, mono16), its /compressed
variant and /camera/camera_info, all with sensor-data QoS. Callbacks only keep the newest frame;
a worker thread takes it, so a slow frame never builds a backlog (older frames are dropped and
counted). Per processed frame it publishes /weld/seam_path (found or not, stamped with the
image's stamp, frame base_link), /weld/seam_image when someone listens, and /diagnostics once a
second. The detection itself lives in seam_detector, and the policy over frames (search,
track, re-detect, temporal filter) in seam_stream, the one the CLI and the benchmark run too
(pure modules).

No weld on a camera that does not fit the images: when the calibration file cannot be loaded,
when the intrinsics do not fit the image (camera_model.fit_camera_to_image: same size or an
exact n x n binning only), or when a /camera/camera_info disagrees with the file by more than
camera_info_tolerance_px, every frame gets a SeamPath with found=false and the reason, and
/diagnostics is ERROR; nothing is detected, so nothing is planned.

Seam tracking during the weld (parameter ``tracking``, default false): the node then also
subscribes /weld/execution_state and /joint_states. While the driver reports EXECUTING, it does
no search and publishes nothing on /weld/seam_path (which keeps the plan's seam); the seam
published last before EXECUTING is the reference, the torch is placed by forward kinematics of
the newest joint states (weld_geometry, the arm file), and each frame gives one SeamPath on
/weld/seam_tracked (stamp of the image, the seam measured ahead of the torch:
seam_tracking.SeamTracker), measured in the image callback itself (a few ms; no hand-over to
the worker) at real-time priority. After EXECUTING, the normal behaviour resumes. With
tracking false none of this is created: the node is what it was before tracking existed.
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Point32
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from sensor_msgs.msg import JointState
from weld_geometry.arm_model import load_arm
from weld_geometry.errors import GeometryError
from weld_msgs.msg import ExecutionState, SeamPath
from weld_msgs.qos import (CAMERA_INFO, DIAGNOSTICS, EXECUTION_STATE, IMAGE_COMPRESSED,
                           IMAGE_RAW, JOINT_STATES, SEAM_IMAGE, SEAM_PATH, SEAM_TRACKED, qos_for)
from weld_node.node_runner import declare_parameters, run_node, spinning_thread
from weld_node.realtime import set_tracking_priority

from weld_perception.camera_model import (CameraModel, CameraModelError, camera_disagreement_px,
                                          config_dir, fit_camera_to_image, load_calibration,
                                          load_camera_model, with_intrinsics)
from weld_perception.errors import ImageConversionError
from weld_perception.image_conversion import (compressed_to_array, fill_image_msg,
                                              image_to_array, to_bgr8, to_mono8)
from weld_perception.node_parameters import DETECTOR_FIELDS, SEAM_DETECTOR, TRACKING_FIELDS
from weld_perception.overlay import draw_overlay
from weld_perception.seam_detector import DetectorConfig, SeamDetector, seam_in_base
from weld_perception.seam_stream import SeamStream
from weld_perception.seam_tracking import (END_OF_SEAM, SeamTracker, TrackerConfig,
                                           TrackResult, torch_from_joints)

EXECUTING = ExecutionState.STATE_EXECUTING
STATE_NAMES = {ExecutionState.STATE_UNKNOWN: 'UNKNOWN', ExecutionState.STATE_IDLE: 'IDLE',
               ExecutionState.STATE_WAITING_START: 'WAITING_START', EXECUTING: 'EXECUTING',
               ExecutionState.STATE_DONE: 'DONE', ExecutionState.STATE_ABORTED: 'ABORTED',
               ExecutionState.STATE_ESTOP: 'ESTOP'}


class SeamDetectorNode(Node):
    """Finds the seam in the newest camera frame and publishes it in base_link."""

    PARAMETERS = SEAM_DETECTOR

    def __init__(self, **kwargs):
        super().__init__('seam_detector', **kwargs)
        p = declare_parameters(self, self.PARAMETERS)
        self.params = p
        calib = p['calibration_file']
        self.camera_source = calib or str(config_dir() / 'camera_info.yaml')
        self.camera_error = ''        # why the calibration file is unusable ('' when it is)
        self.topic_camera: CameraModel | None = None   # intrinsics of /camera/camera_info
        self.topic_problem = ''       # why /camera/camera_info is refused ('' when it is not)
        self._info_key = None
        try:
            self.base_camera = load_calibration(calib) if calib else load_camera_model()
        except CameraModelError as exc:       # no fallback to a default camera: no detection
            self.base_camera = None
            self.camera_error = f'calibration: {exc}'
            self.get_logger().error(f'{self.camera_error}; no detection until it is fixed')
        if p['intrinsics_source'] not in ('file', 'topic'):
            self.camera_error = (f"intrinsics_source {p['intrinsics_source']!r}: expected "
                                 "'file' or 'topic'")
            self.get_logger().error(self.camera_error)
        self.camera = self.base_camera
        self._refusal = ''            # why the last frame was not processed
        self.detector = SeamDetector(DetectorConfig(**{n: p[n] for n in DETECTOR_FIELDS}))
        self.stream = SeamStream(self.detector, redetect_period=p['redetect_period'],
                                 window=p['temporal_window'], outlier_px=p['outlier_px'],
                                 hold_frames=p['hold_frames'])
        self.seam_pub = self.create_publisher(SeamPath, SEAM_PATH, qos_for(SEAM_PATH))
        self.image_pub = self.create_publisher(Image, SEAM_IMAGE, qos_for(SEAM_IMAGE))
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS,
                                              qos_for(DIAGNOSTICS))
        self.create_subscription(Image, IMAGE_RAW, self._on_image, qos_for(IMAGE_RAW))
        self.create_subscription(CompressedImage, IMAGE_COMPRESSED, self._on_image,
                                 qos_for(IMAGE_COMPRESSED))
        self.create_subscription(CameraInfo, CAMERA_INFO, self._on_camera_info,
                                 qos_for(CAMERA_INFO))
        self.create_timer(p['diagnostics_period'], self._publish_diagnostics)
        self._lock = threading.Condition()
        self._latest = None
        self._stop = False
        self._reported: set[str] = set()
        self.stats = dict(received=0, processed=0, dropped=0, bad=0, found=0, last_ms=0.0,
                          last_error='', refused=0)
        self._last_result = None
        self.tracking = bool(p['tracking'])
        if self.tracking:
            self._setup_tracking(p)
        self._worker = threading.Thread(target=self._work, name='seam_detector', daemon=True)
        self._worker.start()
        if self.camera_error:
            self.get_logger().error(f'seam_detector ready, but no detection: '
                                    f'{self.camera_error}')
        elif p['intrinsics_source'] == 'topic':
            self.get_logger().info(f'seam_detector ready: intrinsics from /camera/camera_info '
                                   f'(intrinsics_source: topic), pose from '
                                   f'{self.camera_source}')
        else:
            self.get_logger().info(f'seam_detector ready: intrinsics from the calibration file '
                                   f'{self.camera_source} ({self.camera.width}x'
                                   f'{self.camera.height}; intrinsics_source: file, a '
                                   '/camera/camera_info is only checked against it)')

    # ------------------------------------------------------------------ callbacks
    def _on_image(self, msg) -> None:
        if self._tracking_now():
            # a few ms per frame: measured here, without a hand-over to the worker (whose
            # searches may take 100 ms; none runs while tracking)
            with self._lock:
                self.stats['received'] += 1
            self._track(msg, self._decode(msg))
            return
        with self._lock:
            if self._latest is not None:
                self.stats['dropped'] += 1
            self._latest = msg
            self.stats['received'] += 1
            self._lock.notify()

    def _on_camera_info(self, msg: CameraInfo) -> None:
        """Check (intrinsics_source file) or take (topic) the intrinsics of a camera_info."""
        if self.base_camera is None:
            return
        key = (msg.width, msg.height, tuple(msg.k), tuple(msg.d), msg.distortion_model)
        if key == self._info_key:
            return                     # the same camera_info again (every frame): known
        self._info_key = key
        try:
            cam = with_intrinsics(self.base_camera, msg.width, msg.height, msg.k, msg.d,
                                  msg.distortion_model)
        except (CameraModelError, ValueError) as exc:
            self._refuse_camera_info(f'/camera/camera_info ({msg.width}x{msg.height}) is '
                                     f'unusable: {exc}')
            return
        if self.params['intrinsics_source'] == 'topic':
            self.topic_camera, self.topic_problem = cam, ''
            self.get_logger().info(f'intrinsics from /camera/camera_info: {msg.width}x'
                                   f'{msg.height}, fx {cam.fx:.1f} px')
            return
        fit = fit_camera_to_image(self.base_camera, cam.width, cam.height)
        tol = self.params['camera_info_tolerance_px']
        off = camera_disagreement_px(fit.camera, cam) if fit.ok else float('inf')
        if off > tol:
            file_k = self.base_camera.camera_matrix
            self._refuse_camera_info(
                f'/camera/camera_info ({msg.width}x{msg.height}, fx {cam.fx:.1f}, cx '
                f'{cam.camera_matrix[0, 2]:.1f}, cy {cam.camera_matrix[1, 2]:.1f} px) disagrees '
                f'with the calibration file {self.camera_source} ({self.base_camera.width}x'
                f'{self.base_camera.height}, fx {file_k[0, 0]:.1f}, cx {file_k[0, 2]:.1f}, cy '
                f'{file_k[1, 2]:.1f} px) by {off:.2f} px (camera_info_tolerance_px {tol:g}): '
                'recalibrate, or set intrinsics_source: topic')
            return
        self.topic_problem = ''
        self.get_logger().info(f'/camera/camera_info agrees with the calibration file within '
                               f'{off:.3f} px; intrinsics from the file')

    def _refuse_camera_info(self, reason: str) -> None:
        self.topic_camera, self.topic_problem = None, reason
        self.get_logger().error(reason)

    # ------------------------------------------------------------------ tracking
    def _setup_tracking(self, p: dict) -> None:
        """Subscriptions, publisher, arm and tracker of seam tracking (parameter tracking)."""
        self.tracker_config = TrackerConfig(
            polarity=p['polarity'], max_gap_px=p['max_gap_px'],
            **{field: p[name] for name, field in TRACKING_FIELDS.items()})
        self.tracker: SeamTracker | None = None     # made for the first camera it is given
        self.tracking_error = ''      # why tracking cannot place the torch ('' when it can)
        self.arm = None
        try:
            self.arm = load_arm(p['arm_file'] or None)
        except GeometryError as exc:
            self.tracking_error = f'arm file: {exc}'
            self.get_logger().error(f'tracking: {self.tracking_error}; every tracked frame '
                                    'is published as not found')
        self._track_lock = threading.Lock()
        self._exec_state = ExecutionState.STATE_UNKNOWN
        self._executing = False
        self._last_seam: SeamPath | None = None    # the last found seam on /weld/seam_path
        self._reference: SeamPath | None = None    # frozen at the start of EXECUTING
        self._reference_m = np.zeros((0, 3))        # its points (N, 3) [m], base_link
        self._joints: np.ndarray | None = None     # newest joint angles [rad], arm order
        self._last_track: TrackResult | None = None
        self.track_stats = dict(tracked=0, lost=0, flash=0, end=0, frames=0, last_ms=0.0,
                                total_ms=0.0)
        self.tracked_pub = self.create_publisher(SeamPath, SEAM_TRACKED, qos_for(SEAM_TRACKED))
        self.create_subscription(ExecutionState, EXECUTION_STATE, self._on_execution_state,
                                 qos_for(EXECUTION_STATE))
        self.create_subscription(JointState, JOINT_STATES, self._on_joint_states,
                                 qos_for(JOINT_STATES))
        self._priority_refused = ''
        self.get_logger().info('tracking on: while EXECUTING the seam ahead of the torch goes '
                               f'to {SEAM_TRACKED}, {SEAM_PATH} keeps the plan\'s seam')

    def _on_execution_state(self, msg: ExecutionState) -> None:
        with self._track_lock:
            was = self._executing
            self._exec_state = int(msg.state)
            self._executing = msg.state == EXECUTING
            if self._executing and not was:
                self._reference = self._last_seam
                self._reference_m = np.array([[p.x, p.y, p.z] for p in self._reference.points],
                                             dtype=float).reshape(-1, 3) \
                    if self._reference is not None else np.zeros((0, 3))
                if self.tracker is not None:
                    self.tracker.reset()
            reference = self._reference
        if self._executing != was:
            self._tracking_priority(self._executing)
        if self._executing and not was:
            if reference is None:
                self.get_logger().error('EXECUTING, but no seam was published before: nothing '
                                        'to track (every frame: found=false)')
            else:
                self.get_logger().info(f'EXECUTING: tracking the seam ahead of the torch '
                                       f'(reference: {len(reference.points)} points of the '
                                       'seam published last)')
        elif was and not self._executing:
            s = self.track_stats
            self.get_logger().info(f'{STATE_NAMES.get(int(msg.state), msg.state)}: tracking '
                                   f'ends ({s["tracked"]} frames tracked, {s["flash"]} flash '
                                   f'frames rejected, {s["lost"]} lost); search resumes')

    def _tracking_priority(self, on: bool) -> None:
        """While a weld is tracked, the executor that takes and measures each frame (when
        run_node spins it) runs at real-time priority LEVEL_TRACKING: below the arm's control,
        above the host's other work. The searches before and after run as before."""
        thread = spinning_thread()
        why = set_tracking_priority(on, [thread]) if thread else ''
        if why and not self._priority_refused:
            self._priority_refused = why
            self.get_logger().warning(f'tracking at normal priority: {why}; corrections may '
                                      'come late on a busy host')

    def _on_joint_states(self, msg: JointState) -> None:
        if self.arm is None:
            return
        index = {name: i for i, name in enumerate(msg.name)}
        names = self.arm.joint_names
        if not all(n in index for n in names) or len(msg.position) < len(msg.name):
            self._report('joint names', f'/joint_states without the arm\'s joints {names} '
                         f'(got {list(msg.name)}): ignored')
            return
        q = np.array([msg.position[index[n]] for n in names], dtype=float)
        if np.all(np.isfinite(q)):
            with self._track_lock:
                self._joints = q

    def _tracking_now(self) -> bool:
        """True while tracking replaces the normal behaviour (tracking on and EXECUTING)."""
        if not self.tracking:
            return False
        with self._track_lock:
            return self._executing

    def _publish_tracked(self, msg, result: TrackResult, reference: SeamPath | None) -> None:
        out = SeamPath()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'base_link'
        out.run_id = self.params['run_id']
        out.found = bool(result.found)
        out.reason = result.reason
        if result.found:
            out.points = [Point(x=float(x), y=float(y), z=float(z))
                          for x, y, z in result.points_m]
            out.image_points = [Point32(x=float(u), y=float(v), z=0.0)
                                for u, v in result.image_points_px]
            out.gap_width = float(result.gap_width_m)
            out.gap_width_px = float(result.gap_width_px)
            out.confidence = float(result.confidence)
            if reference is not None:
                out.orientation = reference.orientation
                out.joint_type = reference.joint_type
            out.frames_used = 1
        self.tracked_pub.publish(out)

    def _track(self, msg, image: np.ndarray | None) -> None:
        """One frame while EXECUTING: the seam ahead of the torch on /weld/seam_tracked."""
        if image is None:
            return                          # counted and reported by _decode
        t0 = time.perf_counter()
        with self._track_lock:
            reference, ref, q = self._reference, self._reference_m, self._joints
        camera, refusal = self._camera_for(image.shape)
        if camera is None:
            result = TrackResult(found=False, reason=f'no detection: {refusal}')
        elif reference is None or not reference.found:
            result = TrackResult(found=False, reason='no seam was published before EXECUTING: '
                                 'nothing to track')
        elif self.tracking_error:
            result = TrackResult(found=False, reason=f'torch unknown: {self.tracking_error}')
        else:
            if self.tracker is None:
                self.tracker = SeamTracker(camera, self.tracker_config)
            tip = body = None
            if q is not None:
                tip, body = torch_from_joints(self.arm, q)
            result = self.tracker.measure(image, ref, tip, body, camera=camera)
            if q is None and result.found:
                result.reason = ('torch position unknown (no /joint_states yet): measured '
                                 'along the whole seam')
        s = self.track_stats
        s['frames'] += 1
        if result.flash:
            s['flash'] += 1
        elif result.found:
            s['tracked'] += 1
        elif result.reason.startswith(END_OF_SEAM):
            s['end'] += 1                 # nothing left ahead of the torch: not lost
        else:
            s['lost'] += 1
        s['last_ms'] = (time.perf_counter() - t0) * 1e3
        s['total_ms'] += s['last_ms']
        self.stats['processed'] += 1
        self._last_track = result
        self._publish_tracked(msg, result, reference)

    # ------------------------------------------------------------------ worker
    def _work(self) -> None:
        while True:
            with self._lock:
                while self._latest is None and not self._stop:
                    self._lock.wait(0.5)
                if self._stop:
                    return
                msg, self._latest = self._latest, None
            try:
                self._process(msg)
            except Exception as exc:      # a bug must not kill the worker: report, go on
                if not self.context.ok():
                    return                # a signal stopped the node mid-frame: no failure
                self._report(f'exception {type(exc).__name__}',
                             f'processing a frame failed: {type(exc).__name__}: {exc}')

    def _decode(self, msg) -> np.ndarray | None:
        try:
            if isinstance(msg, CompressedImage):
                return compressed_to_array(msg)
            pixels = image_to_array(msg)
            enc = msg.encoding
            if enc in ('mono8', '8UC1', 'bgr8', '8UC3'):
                return pixels
            return to_mono8(pixels, enc) if enc.startswith(('mono', '16')) else \
                to_bgr8(pixels, enc)
        except ImageConversionError as exc:
            self.stats['bad'] += 1
            self.stats['last_error'] = str(exc)
            kind = str(exc).split(':')[0]
            self._report(f'bad frame {kind}', f'bad frame skipped: {exc}')
            return None

    def _camera_for(self, shape) -> tuple[CameraModel | None, str]:
        """(camera for an image of this shape, '') or (None, why there is none)."""
        h, w = shape[:2]
        if self.camera_error:
            return None, self.camera_error
        if self.topic_problem:
            return None, self.topic_problem
        cam = self.base_camera
        if self.params['intrinsics_source'] == 'topic':
            if self.topic_camera is None:
                return None, ('no /camera/camera_info received yet (intrinsics_source: topic)')
            cam = self.topic_camera
        fit = fit_camera_to_image(cam, w, h)
        if not fit.ok:
            return None, fit.reason
        if fit.note:
            self._report(f'binning {w}x{h}', fit.note)
        self.camera = fit.camera
        return fit.camera, ''

    def _refuse(self, msg, reason: str) -> None:
        """No detection on this frame: found=false with the reason, no stale seam held."""
        if reason != self._refusal:
            self.get_logger().error(f'no detection: {reason}')
        self._refusal = reason
        self.stream.reset()
        self.stats['refused'] += 1
        out = SeamPath()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'base_link'
        out.run_id = self.params['run_id']
        out.found = False
        out.reason = f'no detection: {reason}'
        self.seam_pub.publish(out)

    def _process(self, msg) -> None:
        if self._tracking_now():
            return                # a frame from before EXECUTING: the callback tracks now
        image = self._decode(msg)
        if image is None:
            return
        t0 = time.perf_counter()
        camera, refusal = self._camera_for(image.shape)
        if camera is None:
            if not self._tracking_now():
                self._refuse(msg, refusal)
            return
        if self._refusal:
            self.get_logger().info(f'detection resumed (was: {self._refusal})')
            self._refusal = ''
        stamp = msg.header.stamp
        step = self.stream.feed(image, stamp.sec + stamp.nanosec * 1e-9, camera)
        if step.camera is None:           # the stream refused the camera for this image
            self._refuse(msg, step.note)
            return
        filtered, result = step.filtered, step.result
        self.stats['last_ms'] = (time.perf_counter() - t0) * 1e3
        self.stats['processed'] += 1
        self.stats['found'] += int(result.found)
        out = SeamPath()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'base_link'
        out.run_id = self.params['run_id']      # the run this seam is for (one weld, one owner)
        out.found = bool(result.found)
        out.reason = result.reason
        if result.found:
            points, gap_m = seam_in_base(result, step.camera)
            out.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points]
            out.image_points = [Point32(x=float(u), y=float(v), z=0.0)
                                for u, v in result.polyline_px]
            out.gap_width = gap_m
            out.gap_width_px = float(result.gap_px)
            out.confidence = float(result.confidence)
            out.orientation = int(result.orientation)
            out.joint_type = int(result.joint_type)
            out.stability = float(filtered.stability_m)
            out.frames_used = int(filtered.frames_used)
        if self.tracking:
            with self._track_lock:
                if self._executing:        # EXECUTING began during this frame: the plan's
                    return                 # seam stays on /weld/seam_path
                if out.found:
                    self._last_seam = out
        self.seam_pub.publish(out)
        self._last_result = result
        if self.image_pub.get_subscription_count() > 0:
            extra = (f'stability {filtered.stability_m * 1e3:.3f} mm over '
                     f'{filtered.frames_used} frames' if result.found else '')
            overlay = draw_overlay(image, result, self.params['seam_image_scale'], extra)
            img_msg = Image()
            img_msg.header = msg.header
            fill_image_msg(img_msg, overlay, 'bgr8')
            self.image_pub.publish(img_msg)

    # ------------------------------------------------------------------ reporting
    def _report(self, key: str, text: str) -> None:
        """Log a problem once per kind; it is also counted in /diagnostics."""
        if key not in self._reported:
            self._reported.add(key)
            self.get_logger().warning(text)

    def _publish_diagnostics(self) -> None:
        s = self.stats
        status = DiagnosticStatus()
        status.name = 'seam_detector'
        status.hardware_id = self.camera.camera_name if self.camera is not None else ''
        refusal = self._refusal or self.camera_error or self.topic_problem
        if refusal:
            status.level = DiagnosticStatus.ERROR
            status.message = f'no detection: {refusal}'
        elif s['processed'] == 0:
            status.level = DiagnosticStatus.WARN
            status.message = 'no frames processed yet' if not s['bad'] else \
                f'only bad frames: {s["last_error"]}'
        elif self._last_result is not None and not self._last_result.found:
            status.level = DiagnosticStatus.WARN
            status.message = f'no seam: {self._last_result.reason}'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'seam found'
        values = dict(frames_received=s['received'], frames_processed=s['processed'],
                      frames_dropped_newer_arrived=s['dropped'], bad_frames=s['bad'],
                      seams_found=s['found'], last_frame_ms=f"{s['last_ms']:.2f}",
                      last_bad_frame=s['last_error'], frames_refused=s['refused'],
                      calibration=self.camera_source,
                      intrinsics=self.params['intrinsics_source'])
        if self.tracking:
            self._tracking_diagnostics(status, values)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self.diag_pub.publish(msg)

    def _tracking_diagnostics(self, status: DiagnosticStatus, values: dict) -> None:
        """The tracking keys, and the status while EXECUTING (tracking on only)."""
        t = self.track_stats
        with self._track_lock:
            executing, state = self._executing, self._exec_state
        values.update(tracking='EXECUTING' if executing else
                      f'waiting ({STATE_NAMES.get(state, state)})',
                      tracked_frames=t['tracked'], flash_frames_rejected=t['flash'],
                      tracking_lost_frames=t['lost'], tracking_end_of_seam_frames=t['end'],
                      last_tracking_ms=f"{t['last_ms']:.2f}",
                      mean_tracking_ms=f"{t['total_ms'] / max(t['frames'], 1):.2f}")
        last = self._last_track
        if executing and status.level != DiagnosticStatus.ERROR and last is not None:
            if last.found:
                status.level = DiagnosticStatus.OK
                status.message = (f'tracking: seam measured at {last.stations_used} stations '
                                  'ahead of the torch')
            elif last.flash or last.reason.startswith(END_OF_SEAM):
                status.message = f'tracking: {last.reason}'
            else:
                status.level = DiagnosticStatus.WARN
                status.message = f'tracking lost: {last.reason}'
        if self.tracking_error and status.level != DiagnosticStatus.ERROR:
            status.level = DiagnosticStatus.ERROR
            status.message = f'tracking: {self.tracking_error}'

    def destroy_node(self):
        with self._lock:
            self._stop = True
            self._lock.notify()
        self._worker.join(timeout=5.0)
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """The node; args: the command line with the program name first (None = sys.argv)."""
    return run_node(SeamDetectorNode, args)


if __name__ == '__main__':
    sys.exit(main())
