"""camera_sim: the live simulated camera of the cell, rendering a scenario as the arm welds.

Renders the scenario (parameter ``scenario``, weld_sim.cell_scenario; README "The live
camera") with weld_sim.live_camera at ``fps`` on a wall-clock grid, 1280 x 1024 with the
default camera, and publishes what a real camera and the bags publish:

- /camera/image_raw (sensor_msgs/Image, mono8 or bgr8; ``encoding: raw``) or
  /camera/image_raw/compressed (JPEG; ``encoding: jpeg``), and /camera/camera_info (the
  scenario's camera, weld_perception.camera_model), both stamped with the ROS clock at capture,
  frame camera_optical_frame: the scene (joints, arc, heat time) is taken when a frame's
  rendering starts (its exposure), the stamp when the image is ready (its read-out, a few ms
  later), as camera_node stamps a frame when the device hands it over;
- /ground_truth/seam (weld_msgs/SeamPath, run_id '', frame base_link, metres on the plate
  plane, start to end, the stamp of the frame it belongs to): with every frame while the plates
  move, at least every ``ground_truth_period`` otherwise;
- /diagnostics: frames published and skipped, render time, frame rate, heat time.

Subscribes /joint_states (the torch is drawn where weld_geometry's forward kinematics of the
arm file puts the tool tip, from the first joint state on, arc or not) and /weld/torch_state
(arc_on: glare, spatter, flashes and the bead; the first arc_on starts the heat time, from its
header stamp, that moves the plates). A frame whose slot has passed while the previous one was
rendered is skipped and counted, never queued. OpenCV runs on one thread here: the renderer is
built to keep up on one core. The scene is drawn once at start-up in the render thread (a few
seconds, logged); frames follow.
"""

from __future__ import annotations

import sys
import threading
import time

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Point32
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
from weld_geometry.arm_model import load_arm
from weld_msgs.msg import SeamPath, TorchState
from weld_msgs.qos import (CAMERA_INFO, DIAGNOSTICS, GROUND_TRUTH_SEAM, IMAGE_COMPRESSED,
                           IMAGE_RAW, JOINT_STATES, TORCH_STATE, qos_for)
from weld_node.node_runner import declare_parameters, run_node
from weld_node.realtime import set_tracking_priority
from weld_perception.camera_model import fill_camera_info_msg
from weld_perception.image_conversion import fill_compressed_msg, fill_image_msg
from weld_perception.seam_result import JOINT_BUTT, ORIENTATION_CURVED, classify_orientation

from weld_sim.cell_scenario import load_scenario, shipped_scenario
from weld_sim.errors import SimError
from weld_sim.live_camera import BeadTrack, LiveCamera, torch_pose_from_joints
from weld_sim.node_parameters import CAMERA_SIM

NODE_NAME = 'camera_sim'


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ground_truth_msg(scenario, heat_time_s: float, stamp,
                     frame_heat_time_s: float | None = None) -> SeamPath:
    """The scenario's ground-truth seam at heat_time_s [s] as a weld_msgs/SeamPath.

    :param frame_heat_time_s: the frame's own heat time, when the plates were drawn at another
        (LiveCamera.motion_time: within 0.1 px of motion); said in the reason
    """
    seam = scenario.seam_at(heat_time_s)
    px = scenario.camera.project(seam)
    msg = SeamPath()
    msg.header.stamp = stamp
    msg.header.frame_id = 'base_link'
    msg.run_id = ''
    msg.found = True
    msg.reason = f'ground truth of scenario {scenario.name} at heat time {heat_time_s:.3f} s'
    if frame_heat_time_s is not None and frame_heat_time_s != heat_time_s:
        msg.reason += f' (plates as drawn in a frame at heat time {frame_heat_time_s:.3f} s)'
    msg.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in seam]
    msg.image_points = [Point32(x=float(p[0]), y=float(p[1]), z=0.0) for p in px]
    msg.gap_width = float(np.mean(scenario.gap_at(heat_time_s)))
    msg.gap_width_px = float(np.mean(scenario.gap_px_at(heat_time_s)))
    msg.confidence = 1.0
    msg.orientation = ORIENTATION_CURVED if scenario.scene.bulge_m != 0.0 else \
        int(classify_orientation(px[[0, -1]]))
    msg.joint_type = JOINT_BUTT
    msg.stability = 0.0
    msg.frames_used = 1
    return msg


class CameraSimNode(Node):
    """Renders and publishes the live camera (parameters: node_parameters.CAMERA_SIM)."""

    PARAMETERS = CAMERA_SIM

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, self.PARAMETERS)
        self.fps = float(values['fps'])
        self.encoding = values['encoding']
        self.pixel_format = values['pixel_format']
        self.jpeg_quality = int(values['jpeg_quality'])
        self.frame_id = values['frame_id']
        self.gt_period = float(values['ground_truth_period'])
        path = values['scenario'] or str(shipped_scenario('still'))
        self.scenario = load_scenario(path)             # ScenarioError: refused (exit 2)
        self.arm = load_arm()
        cv2.setNumThreads(1)                            # one core (module docstring)
        self.info = fill_camera_info_msg(CameraInfo(), self.scenario.camera, self.frame_id)
        if self.encoding == 'raw':
            self.image_pub = self.create_publisher(Image, IMAGE_RAW, qos_for(IMAGE_RAW))
        else:
            self.image_pub = self.create_publisher(CompressedImage, IMAGE_COMPRESSED,
                                                   qos_for(IMAGE_COMPRESSED))
        self.info_pub = self.create_publisher(CameraInfo, CAMERA_INFO, qos_for(CAMERA_INFO))
        self.truth_pub = self.create_publisher(SeamPath, GROUND_TRUTH_SEAM,
                                               qos_for(GROUND_TRUTH_SEAM))
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS,
                                              qos_for(DIAGNOSTICS))
        self.create_subscription(JointState, JOINT_STATES, self._on_joints,
                                 qos_for(JOINT_STATES))
        self.create_subscription(TorchState, TORCH_STATE, self._on_torch, qos_for(TORCH_STATE))
        self.create_timer(float(values['diagnostics_period']), self._publish_diagnostics)
        self._lock = threading.Lock()
        self._stats_lock = threading.Lock()
        self._q: np.ndarray | None = None
        self._arc_on = False
        self._heat_start_ns: int | None = None
        self._joint_warned = False
        self.bead = BeadTrack()
        self.camera: LiveCamera | None = None
        self.state = 'drawing the scene'
        self.error = ''
        # counters (written by the render thread, read by the diagnostics timer)
        self.frames = 0
        self.skipped = 0
        self.flashes = 0
        self.heat_time = 0.0
        # this period: frames, skipped, frame time sum and max [s], render time sum [s], start
        self._period_stats = [0, 0, 0.0, 0.0, 0.0, time.monotonic()]
        self._render_s = 0.0
        self._last_truth: tuple[int, float] | None = None    # (wall ns, drawn s)
        form = 'jpeg' if self.encoding == 'jpeg' else f'raw {self.pixel_format}'
        self.get_logger().info(f'scenario {self.scenario.name} ({path}): '
                               f'{self.scenario.description}; {self.fps:g} fps, {form}')
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='camera_sim', daemon=True)
        self._thread.start()

    # -- inputs -------------------------------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        names = list(msg.name)
        want = self.arm.joint_names
        try:
            if names:
                q = np.array([msg.position[names.index(n)] for n in want], dtype=float)
            elif len(msg.position) == len(want):
                q = np.array(msg.position, dtype=float)
            else:
                raise ValueError(f'{len(msg.position)} positions and no names')
        except (ValueError, IndexError) as exc:
            if not self._joint_warned:
                self._joint_warned = True
                self.get_logger().warning(f'/joint_states without the arm\'s joints {want} '
                                          f'(names {names}): {exc}; torch not moved')
            return
        if not np.all(np.isfinite(q)):
            return
        with self._lock:
            self._q = q

    def _on_torch(self, msg: TorchState) -> None:
        with self._lock:
            self._arc_on = bool(msg.arc_on)
            if msg.arc_on and self._heat_start_ns is None:
                stamp = _stamp_ns(msg.header.stamp)
                now = self.get_clock().now().nanoseconds
                self._heat_start_ns = stamp if 0 < stamp <= now else now
                self.get_logger().info('arc on: heat time starts')

    # -- rendering ----------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            t0 = time.monotonic()
            self.camera = LiveCamera(self.scenario)
            self.get_logger().info(
                f'scene drawn in {time.monotonic() - t0:.1f} s; plates move up to '
                f'{self.camera._layers.reach_px:.1f} px (warp fit residual '
                f'{self.camera.warp_residual_px:.3f} px)')
        except Exception as exc:                        # report, never hang
            self.error = (f'cannot draw scenario {self.scenario.name}: '
                          f'{type(exc).__name__}: {exc}')
            self.state = 'failed'
            self.get_logger().error(self.error)
            return
        self.state = 'streaming'
        period = 1.0 / self.fps
        start = time.monotonic()
        last = -1
        while not self._stop.is_set():
            slot = int((time.monotonic() - start) / period)
            if slot <= last:
                self._stop.wait(max(0.0, start + (last + 1) * period - time.monotonic()))
                continue
            missed = slot - last - 1 if last >= 0 else 0
            last = slot
            t1 = time.monotonic()
            self._render_s = 0.0
            try:
                self._frame(slot)
            except Exception as exc:                    # a bug: say it, keep the camera up
                if not self.context.ok() or self._stop.is_set():
                    break                               # shutting down: publishers are gone
                self.get_logger().error(f'frame {slot} failed: {type(exc).__name__}: {exc}',
                                        throttle_duration_sec=5.0)
            dt = time.monotonic() - t1
            with self._stats_lock:
                stats = self._period_stats
                stats[0] += 1
                stats[1] += missed
                stats[2] += dt
                stats[3] = max(stats[3], dt)
                stats[4] += self._render_s
                self.skipped += missed
            # the plates of the next frame, drawn now if they will change and there is time
            # (a redraw takes ~10 ms of CPU): that frame then costs no more than the others
            left = start + (slot + 1) * period - time.monotonic()
            if left > 0.4 * period and self._heat_start_ns is not None:
                self.camera.prefetch(self.heat_time + period)
            self._stop.wait(max(0.0, start + (slot + 1) * period - time.monotonic()))

    def _frame(self, slot: int) -> None:
        # the scene as it is now (the exposure); the stamp when the frame is ready (the
        # read-out), as camera_node stamps a frame when the device hands it over
        now = self.get_clock().now()
        with self._lock:
            q, arc_on, heat_start = self._q, self._arc_on, self._heat_start_ns
        heat = max(0.0, (now.nanoseconds - heat_start) * 1e-9) if heat_start else 0.0
        pose = torch_pose_from_joints(self.arm, q) if q is not None else None
        if pose is not None:
            self.bead.add(pose.tip[:2], arc_on)
        t0 = time.monotonic()
        frame = self.camera.render(slot, heat, pose, arc_on, self.bead)
        self._render_s = time.monotonic() - t0
        # the read-out and hand-over at the seam tracking's priority, as a camera driver's
        # would be: a frame is not held back by the host's other work once it is taken
        tid = threading.get_native_id()
        raised = not set_tracking_priority(True, [tid])
        try:
            stamp, ready_ns = self._publish_image(frame)
        finally:
            if raised:
                set_tracking_priority(False, [tid])
        self.info.header.stamp = stamp
        self.info_pub.publish(self.info)
        self._publish_truth(heat, frame.motion_time_s, stamp, ready_ns)
        self.frames += 1
        self.flashes += int(frame.flash)
        self.heat_time = heat

    def _publish_image(self, frame) -> tuple:
        """Stamp the frame now (its read-out), publish it: (the stamp, its time [ns])."""
        ready = self.get_clock().now()
        stamp = ready.to_msg()
        if self.encoding == 'raw':
            msg = Image()
            pixels = frame.image if self.pixel_format == 'mono8' else \
                cv2.cvtColor(frame.image, cv2.COLOR_GRAY2BGR)
            fill_image_msg(msg, pixels, self.pixel_format)
        else:
            msg = CompressedImage()
            fill_compressed_msg(msg, frame.image, 'jpeg', self.jpeg_quality)
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        self.image_pub.publish(msg)
        return stamp, ready.nanoseconds

    def _publish_truth(self, heat: float, drawn: float, stamp, now_ns: int) -> None:
        """/ground_truth/seam of what the frame shows: with every frame while the plates move,
        else when it changed or ground_truth_period has passed."""
        last = self._last_truth
        due = (last is None or self.scenario.is_moving(heat) or last[1] != drawn
               or (now_ns - last[0]) * 1e-9 >= self.gt_period)
        if not due:
            return
        self.truth_pub.publish(ground_truth_msg(self.scenario, drawn, stamp, heat))
        self._last_truth = (now_ns, drawn)

    # -- diagnostics --------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        with self._stats_lock:
            frames, skipped, total, worst, render, since = self._period_stats
            self._period_stats = [0, 0, 0.0, 0.0, 0.0, now]
        wall = max(now - since, 1e-9)
        status = DiagnosticStatus()
        status.name = NODE_NAME
        status.hardware_id = f'scenario {self.scenario.name}'
        fps = frames / wall
        if self.state == 'failed':
            status.level, status.message = DiagnosticStatus.ERROR, self.error
        elif self.state != 'streaming':
            status.level, status.message = DiagnosticStatus.OK, self.state
        elif skipped:
            status.level = DiagnosticStatus.WARN
            status.message = f'{skipped} frames skipped in {wall:.1f} s (rendering fell behind)'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'streaming'
        with self._lock:
            arc_on, torch = self._arc_on, self._q is not None
        values = {'scenario': self.scenario.name, 'frames_published': self.frames,
                  'frames_skipped': self.skipped, 'skipped_last_period': skipped,
                  'fps': f'{fps:.2f}', 'target_fps': f'{self.fps:g}',
                  'render_ms_mean': f'{1e3 * render / frames:.2f}' if frames else '',
                  'frame_ms_mean': f'{1e3 * total / frames:.2f}' if frames else '',
                  'frame_ms_max': f'{1e3 * worst:.2f}' if frames else '',
                  'heat_time_s': f'{self.heat_time:.3f}', 'arc_on': str(arc_on).lower(),
                  'torch_drawn': str(torch).lower(), 'flash_frames': self.flashes,
                  'bead_points': len(self.bead), 'state': self.state}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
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
    return run_node(CameraSimNode, args, fatal_errors=(SimError,), fatal_code=2)


if __name__ == '__main__':
    sys.exit(main())
