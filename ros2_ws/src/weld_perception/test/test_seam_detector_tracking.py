"""In-process (private rclpy context): seam_detector with tracking during the weld.

tracking true: before EXECUTING the normal search feeds /weld/seam_path; while EXECUTING each
frame gives one SeamPath on /weld/seam_tracked (image stamp, run id, the seam ahead of the torch
placed by /joint_states), /weld/seam_path is left alone, flash frames are rejected and counted;
after EXECUTING the search resumes. tracking false: nothing of it is even subscribed.
"""

import math

import cv2
import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image, JointState
from weld_geometry import polyline
from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import forward_position
from weld_msgs.msg import ExecutionState, SeamPath
from weld_msgs.qos import (DIAGNOSTICS, EXECUTION_STATE, IMAGE_RAW, JOINT_STATES, SEAM_PATH,
                           SEAM_TRACKED, qos_for)
from weld_sim import scene_renderer as sr

from weld_perception.camera_model import load_camera_model
from weld_perception.image_conversion import fill_image_msg
from weld_perception.seam_detector_node import SeamDetectorNode

RUN = 'run-tracking-test'


@pytest.fixture(scope='module')
def frame():
    return sr.render_frame(sr.scene_by_name('oblique'), 0)


def joints_for(arm, tip: np.ndarray) -> np.ndarray:
    """Elbow-up joint angles [rad] that put the contact tip at tip (3,) [m]."""
    t1 = math.atan2(tip[1], tip[0])
    r, z = math.hypot(tip[0], tip[1]), tip[2] - arm.d1
    c3 = (r * r + z * z - arm.a2 ** 2 - arm.a3 ** 2) / (2 * arm.a2 * arm.a3)
    t3 = -math.acos(c3)
    t2 = math.atan2(z, r) - math.atan2(arm.a3 * math.sin(t3), arm.a2 + arm.a3 * math.cos(t3))
    q = np.array([t1, t2, t3])
    assert np.allclose(forward_position(arm, q), tip, atol=1e-9)
    return q


def with_torch(image: np.ndarray, tip_px: np.ndarray) -> np.ndarray:
    """A dark nozzle and the arc's glare at the tip's pixel."""
    img = image.astype(np.float32)
    h, w = img.shape[:2]
    disk = np.zeros((h, w), np.float32)
    cv2.circle(disk, (int(tip_px[0]), int(tip_px[1])), 40, 1.0, -1)
    img = img * (1 - disk[..., None]) + 45.0 * disk[..., None]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = (xx - tip_px[0]) ** 2 + (yy - tip_px[1]) ** 2
    img += (220.0 * np.exp(-r2 / (2 * 45.0 ** 2)) + 600.0 * np.exp(-r2 / 288.0))[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


class Rig:
    """The detector under test and a test node (camera, driver) in one private context."""

    def __init__(self, ros_context, **params):
        self.ctx = ros_context
        values = dict(temporal_window=1, diagnostics_period=0.2, run_id=RUN, **params)
        self.detector = SeamDetectorNode(context=ros_context.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()])
        ros_context.executor.add_node(self.detector)
        node = ros_context.node
        self.images = node.create_publisher(Image, IMAGE_RAW, qos_for(IMAGE_RAW))
        self.states = node.create_publisher(ExecutionState, EXECUTION_STATE,
                                            qos_for(EXECUTION_STATE))
        self.joints = node.create_publisher(JointState, JOINT_STATES, qos_for(JOINT_STATES))
        self.seams: list[SeamPath] = []
        self.tracked: list[SeamPath] = []
        self.diags: list[DiagnosticArray] = []
        node.create_subscription(SeamPath, SEAM_PATH, self.seams.append, qos_for(SEAM_PATH))
        node.create_subscription(SeamPath, SEAM_TRACKED, self.tracked.append,
                                 qos_for(SEAM_TRACKED))
        node.create_subscription(DiagnosticArray, DIAGNOSTICS, self.diags.append,
                                 qos_for(DIAGNOSTICS))

    def answer(self, image: np.ndarray, sec: int, out: list, tries: int = 20) -> SeamPath:
        """Publish image stamped sec (again until answered) and return its message in out."""
        msg = Image()
        msg.header.stamp = Time(sec=sec)
        fill_image_msg(msg, image, 'bgr8')
        for _ in range(tries):
            self.images.publish(msg)
            if self.ctx.spin_until(lambda: any(s.header.stamp.sec == sec for s in out), 2.0):
                return next(s for s in out if s.header.stamp.sec == sec)
        raise AssertionError(f'no answer for the frame stamped {sec}')

    def state(self, value: int) -> None:
        msg = ExecutionState()
        msg.state = value
        self.states.publish(msg)

    def diag_values(self, predicate, timeout: float = 10.0) -> dict:
        found = {}

        def check():
            for d in reversed(self.diags):
                values = {kv.key: kv.value for kv in d.status[0].values}
                if predicate(values):
                    found.update(values)
                    return True
            return False
        assert self.ctx.spin_until(check, timeout), self.diags[-1:] and self.diags[-1].status
        return found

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


def test_tracking_while_executing_then_the_search_again(rig, frame):
    r = rig(tracking=True)
    camera, arm = load_camera_model(), load_arm()
    plan = r.answer(frame.image, 1, r.seams)
    assert plan.found and plan.run_id == RUN, plan.reason
    assert not r.tracked                                  # not executing: nothing tracked
    # the torch over the seam at 30 % of it, the plates moved 2 mm to the left of the seam
    seam = frame.seam_base
    s = polyline.cumulative_arc_length(seam[:, :2])
    tip = np.array([np.interp(0.3 * s[-1], s, seam[:, 0]), np.interp(0.3 * s[-1], s, seam[:, 1]),
                    arm.torch_z])
    js = JointState(name=arm.joint_names, position=joints_for(arm, tip).tolist())
    r.joints.publish(js)
    r.state(ExecutionState.STATE_EXECUTING)
    assert r.ctx.spin_until(lambda: r.detector._tracking_now() and
                            r.detector._joints is not None, 5.0)
    t = seam[-1, :2] - seam[0, :2]
    t /= np.linalg.norm(t)
    mid = seam[len(seam) // 2]
    shift = camera.project((mid + np.array([-t[1], t[0], 0.0]) * 2e-3)[None])[0] - \
        camera.project(mid[None])[0]
    moved = cv2.warpAffine(frame.image, np.float32([[1, 0, shift[0]], [0, 1, shift[1]]]),
                           (frame.image.shape[1], frame.image.shape[0]),
                           flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    image = with_torch(moved, camera.project(tip[None])[0])
    n_plans = len(r.seams)
    for sec in range(10, 14):
        r.joints.publish(js)
        got = r.answer(image, sec, r.tracked)
        assert got.found, got.reason
        assert got.header.frame_id == 'base_link' and got.run_id == RUN
        assert got.orientation == plan.orientation and got.joint_type == plan.joint_type
    truth = camera.pixel_to_plate(frame.seam_px + shift)
    pts = np.array([[p.x, p.y, p.z] for p in got.points])
    err = polyline.distance_to_polyline(pts[:, :2], truth[:, :2])
    assert np.sqrt(np.mean(err ** 2)) < 0.05e-3
    assert len(got.image_points) == len(got.points)
    along = polyline.project_to_polyline(pts[:, :2], seam[:, :2]).arc_length
    mask = r.detector.tracker_config.torch_mask_radius
    assert along.min() >= 0.3 * s[-1] + mask - 1e-6 and np.all(np.diff(along) > 0)
    assert got.gap_width == pytest.approx(frame.gap_m, abs=0.1e-3)
    # a flash frame
    flash = np.clip(image.astype(np.float32) * 1.3, 0, 255).astype(np.uint8)
    got = r.answer(flash, 14, r.tracked)
    assert not got.found and got.reason.startswith('flash frame rejected'), got.reason
    # the torch at the seam's end: nothing left to measure, not a lost seam
    end = np.append(seam[-1, :2], arm.torch_z)
    r.joints.publish(JointState(name=arm.joint_names, position=joints_for(arm, end).tolist()))
    assert r.ctx.spin_until(lambda: np.allclose(r.detector._joints, joints_for(arm, end)), 5.0)
    got = r.answer(image, 15, r.tracked)
    assert not got.found and got.reason.startswith('end of the seam: '), got.reason
    assert len(r.seams) == n_plans                # /weld/seam_path kept the plan's seam
    values = r.diag_values(lambda v: v.get('tracking_end_of_seam_frames') == '1')
    assert values['tracked_frames'] == '4' and values['tracking_lost_frames'] == '0'
    assert values['flash_frames_rejected'] == '1'
    assert values['tracking'] == 'EXECUTING' and float(values['last_tracking_ms']) > 0
    # the weld ends: the normal search again, nothing more tracked
    r.state(ExecutionState.STATE_DONE)
    r.ctx.spin_until(lambda: not r.detector._tracking_now(), 5.0)
    after = r.answer(frame.image, 20, r.seams)
    assert after.found
    assert not any(m.header.stamp.sec == 20 for m in r.tracked)


def test_executing_without_a_seam_before_tracks_nothing(rig, frame):
    r = rig(tracking=True)
    r.state(ExecutionState.STATE_EXECUTING)
    assert r.ctx.spin_until(lambda: r.detector._tracking_now(), 5.0)
    got = r.answer(frame.image, 3, r.tracked)
    assert not got.found and 'no seam was published before EXECUTING' in got.reason
    assert not r.seams
    values = r.diag_values(lambda v: v.get('tracking_lost_frames', '0') != '0')
    assert values['tracked_frames'] == '0'


def test_tracking_off_subscribes_nothing_and_keeps_publishing_the_seam(rig, frame):
    r = rig()
    topics_in = {s.topic_name for s in r.detector.subscriptions}
    topics_out = {p.topic_name for p in r.detector.publishers}
    assert not topics_in & {EXECUTION_STATE, JOINT_STATES}
    assert SEAM_TRACKED not in topics_out
    r.state(ExecutionState.STATE_EXECUTING)
    r.ctx.spin_until(lambda: False, 0.3)
    got = r.answer(frame.image, 5, r.seams)
    assert got.found
    values = r.diag_values(lambda v: 'frames_processed' in v)
    assert not {'tracked_frames', 'flash_frames_rejected', 'tracking'} & set(values)
