"""The live camera's renderer (weld_sim.live_camera): the joint where the ground truth says, the
torch where FK says, flashes at the scenario's rate only with the arc, the bead, determinism."""

import dataclasses
import math

import cv2
import numpy as np
import pytest

from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import forward_position
from weld_sim import live_camera
from weld_sim.cell_scenario import load_scenario, shipped_scenario
from weld_sim.live_camera import BeadTrack, LiveCamera, TorchPose, torch_pose_from_joints


@pytest.fixture(scope='module')
def scenario():
    return load_scenario(shipped_scenario('drift_3mm_gap'))


@pytest.fixture(scope='module')
def camera(scenario):
    return LiveCamera(scenario)


@pytest.fixture(scope='module')
def arm():
    return load_arm()


def ik(arm, p):
    """Elbow-up joint angles [rad] putting the tool tip at p [m] (test helper, checked)."""
    x, y, z = p
    r, h = math.hypot(x, y), z - arm.d1
    c3 = (r * r + h * h - arm.a2 ** 2 - arm.a3 ** 2) / (2 * arm.a2 * arm.a3)
    t3 = -math.acos(c3)
    t2 = math.atan2(h, r) - math.atan2(arm.a3 * math.sin(t3), arm.a2 + arm.a3 * math.cos(t3))
    q = np.array([math.atan2(y, x), t2, t3])
    assert np.allclose(forward_position(arm, q), p, atol=1e-9)
    return q


def tip_over(scenario, arm, s):
    """Tip pose contact_tip_to_work above the seam at rest, at share s of its length."""
    seam = scenario.seam_at(0.0, 201)
    p = seam[int(round(s * 200))] + [0.0, 0.0, arm.contact_tip_to_work]
    return torch_pose_from_joints(arm, ik(arm, p))


def gap_offsets(image, seam_px, gap_px, stations):
    """Signed offset [px] of the dark gap's centre from each station of seam_px, along the
    seam's normal in the image: the middle of the two edges, each where a profile across the
    seam crosses halfway between the gap's floor and the plate beside it."""
    img = image.astype(np.float32)
    out = []
    for k in stations:
        t = seam_px[k + 1] - seam_px[k - 1]
        t /= np.linalg.norm(t)
        n = np.array([-t[1], t[0]])
        half = gap_px[k] / 2 + 3.0
        offs = np.arange(-half - 6, half + 6 + 1e-9, 0.125)
        along = np.arange(-4.0, 4.01, 1.0)
        pts = seam_px[k] + offs[None, :, None] * n + along[:, None, None] * t
        prof = cv2.remap(img, pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32),
                         cv2.INTER_LINEAR).mean(axis=0)
        inner = np.abs(offs) <= half
        low = int(np.argmin(np.where(inner, prof, np.inf)))
        edges = []
        for side, beside in ((-1, offs < -half), (1, offs > half)):
            mid = (np.median(prof[beside]) + prof[low]) / 2
            i = low
            while 0 < i < len(offs) - 1 and prof[i] < mid:
                i += side
            j = i - side                                 # prof[j] < mid <= prof[i]
            edges.append(offs[j] + (offs[i] - offs[j]) * (mid - prof[j]) / (prof[i] - prof[j]))
        out.append(float(np.mean(edges)))
    return np.array(out)


def test_the_rendered_joint_is_where_the_ground_truth_says(scenario, camera):
    n = 81
    stations = range(6, n - 6, 6)
    at_rest = None
    for heat in (0.0, 9.0, 20.0):
        frame = camera.render(7, heat)
        assert abs(frame.motion_time_s - heat) < 0.5
        truth_px = scenario.seam_px_at(frame.motion_time_s, n)
        gap_px = scenario.gap_px_at(frame.motion_time_s, n)
        offsets = gap_offsets(frame.image, truth_px, gap_px, stations)
        assert np.max(np.abs(offsets)) < 1.0, offsets       # within ~1 px, as asked
        if at_rest is None:
            at_rest = offsets
        # what is left is the texture's pull on the edges (the same at every heat time): the
        # joint moved exactly as the ground truth did
        assert np.max(np.abs(offsets - at_rest)) < 0.2, offsets - at_rest
    # and the test can tell: the seam at rest is far from what the last frame shows
    rest = gap_offsets(frame.image, scenario.seam_px_at(0.0, n), gap_px, stations)
    assert np.max(np.abs(rest)) > 5.0
    assert camera.warp_residual_px < 0.05


def test_the_seam_detector_finds_the_moved_seam_where_the_ground_truth_is(scenario, camera):
    """The detector, which knows nothing of the renderer, on the frame after a 3 mm drift."""
    from weld_perception.seam_detector import SeamDetector, seam_in_base
    frame = camera.render(11, 25.0)
    result = SeamDetector().detect(frame.image)
    assert result.found, result.reason
    points, _gap = seam_in_base(result, scenario.camera)
    a, b = scenario.edges_at(frame.motion_time_s, 2)
    start, end = (a[0] + b[0]) / 2, (a[1] + b[1]) / 2
    d = (end - start) / np.linalg.norm(end - start)
    lateral = (points[:, :2] - start) @ np.array([-d[1], d[0]])
    assert len(points) >= 10
    assert np.sqrt(np.mean(lateral ** 2)) < 0.02e-3         # [m] 0.1 px; 5 um measured
    p0, _d, nrm, _length = scenario.chord()                 # the seam at rest
    assert np.max(np.abs((points[:, :2] - p0) @ nrm)) > 2e-3   # it did see the drift


def test_the_plates_are_drawn_in_motion_steps_of_a_tenth_of_a_pixel(scenario, camera):
    px = [scenario.seam_px_at(camera.motion_time(t)) for t in np.linspace(0.0, 20.0, 601)]
    exact = [scenario.seam_px_at(t) for t in np.linspace(0.0, 20.0, 601)]
    err = max(np.max(np.hypot(*(a - b).T)) for a, b in zip(px, exact))
    assert err <= live_camera.MOTION_STEP_PX / 2 + 1e-6
    assert camera.motion_time(0.0) == 0.0 and camera.motion_time(25.0) == 20.0


def test_the_torch_is_drawn_at_the_projection_of_its_tip_and_nowhere_else(
        scenario, camera, arm):
    pose = tip_over(scenario, arm, 0.3)
    bare = camera.render(3, 0.0)
    frame = camera.render(3, 0.0, torch=pose)
    tip = scenario.camera.project(pose.tip[None, :])[0]
    np.testing.assert_allclose(frame.tip_px, tip, atol=1e-6)   # its own projection agrees
    changed = bare.image != frame.image
    body = np.zeros(changed.shape, np.uint8)
    for poly, _grey in camera.torch_polygons(pose):
        cv2.fillConvexPoly(body, np.round(poly * 16).astype(np.int32), 1, cv2.LINE_8, shift=4)
    shade = np.zeros(changed.shape, np.uint8)
    for poly in camera.shadow_polygons(pose):
        cv2.fillConvexPoly(shade, np.round(poly * 16).astype(np.int32), 1, cv2.LINE_8, shift=4)
    drawn = cv2.dilate(body, np.ones((5, 5), np.uint8)).astype(bool) | \
        cv2.dilate(shade, np.ones((31, 31), np.uint8)).astype(bool)   # the soft shadow edge
    assert changed.sum() > 5000
    assert not np.any(changed & ~drawn)                     # nothing outside torch and shadow
    u, v = np.round(tip).astype(int)
    r = int(0.5 * scenario.torch.nozzle_radius / camera.mpp)
    # the torch covers the tip (a few pixels may happen to keep their grey)
    assert changed[v - r:v + r + 1, u - r:u + r + 1].mean() > 0.9
    # and a pose elsewhere is drawn elsewhere
    other = camera.render(3, 0.0, torch=tip_over(scenario, arm, 0.8))
    assert not np.array_equal(other.image[v - r:v + r + 1, u - r:u + r + 1],
                              frame.image[v - r:v + r + 1, u - r:u + r + 1])


def test_the_arc_saturates_around_the_tip_and_the_torch_is_drawn_with_the_arc_off(
        scenario, camera, arm):
    pose = tip_over(scenario, arm, 0.5)
    lit = camera.render(4, 1.0, torch=pose, arc_on=True)
    u, v = np.round(lit.arc_px).astype(int)
    r = int(0.7 * scenario.arc.glare_radius / camera.mpp)
    assert np.all(lit.image[v - r:v + r + 1, u - r:u + r + 1] >= 250)
    dark = camera.render(4, 1.0, torch=pose, arc_on=False)
    assert np.median(dark.image[v - r:v + r + 1, u - r:u + r + 1]) < 200
    assert dark.tip_px is not None


def test_flash_frames_come_at_the_scenario_rate_only_with_the_arc(scenario, camera, arm):
    heavy = dataclasses.replace(scenario, arc=dataclasses.replace(scenario.arc,
                                                                  flash_fraction=0.3))
    cam = LiveCamera(heavy)                                 # same scene: cached layers
    flags = np.array([cam.is_flash_frame(i, True) for i in range(3000)])
    assert 0.27 < flags.mean() < 0.33
    assert not any(cam.is_flash_frame(i, False) for i in range(3000))
    pose = tip_over(scenario, arm, 0.5)
    means = {True: [], False: []}
    for i in range(16):
        frame = cam.render(i, 2.0, torch=pose, arc_on=True)
        assert frame.flash == flags[i]
        means[frame.flash].append(frame.image.mean())
        assert not cam.render(i, 2.0, torch=pose, arc_on=False).flash
    assert means[True] and means[False]
    assert min(means[True]) > max(means[False]) + 10.0      # a flash floods the image


def test_the_bead_is_left_behind_the_torch_and_the_seam_ahead_stays_dark(scenario, camera,
                                                                         arm):
    bead = BeadTrack()
    for i in range(40):
        pose = tip_over(scenario, arm, 0.1 + 0.3 * i / 39)
        bead.add(pose.tip[:2], True)
        camera.render(100 + i, 0.0, torch=pose, arc_on=True, bead=bead)
    bead.add(pose.tip[:2], False)
    assert len(bead) == 40
    away = tip_over(scenario, arm, 0.95)
    frame = camera.render(200, 0.0, torch=away, arc_on=False, bead=bead)
    seam = scenario.seam_px_at(0.0, 101)
    values = cv2.remap(frame.image.astype(np.float32), seam[:, 0].astype(np.float32)[None],
                       seam[:, 1].astype(np.float32)[None], cv2.INTER_LINEAR)[0]
    behind, ahead = values[15:36], values[50:85]
    assert np.min(behind) > 120                             # bright bead over the gap
    assert np.median(ahead) < 70                            # the open gap, still dark


def test_same_inputs_give_the_same_bytes(scenario, camera, arm):
    poses = [tip_over(scenario, arm, s) for s in (0.2, 0.25, 0.3)]

    def run(cam):
        bead = BeadTrack()
        out = []
        for i, pose in enumerate(poses):
            bead.add(pose.tip[:2], True)
            out.append(cam.render(50 + i, 5.0 + i, torch=pose, arc_on=True, bead=bead).image)
        return out, bead

    first, bead = run(camera)
    live_camera._LAYER_CACHE.clear()                        # a fresh build, too
    second, _ = run(LiveCamera(scenario))
    for a, b in zip(first, second):
        assert np.array_equal(a, b)
    # the last frame alone, with the whole bead at once, is the same frame
    whole = BeadTrack()
    whole.items = list(bead.items)
    alone = LiveCamera(scenario).render(52, 7.0, torch=poses[-1], arc_on=True, bead=whole)
    assert np.array_equal(alone.image, first[-1])
    # and plates drawn ahead of time (prefetch, between frames) are the same plates
    early = LiveCamera(scenario)
    assert early.prefetch(7.0) and not early.prefetch(7.0)
    ahead = early.render(52, 7.0, torch=poses[-1], arc_on=True, bead=whole)
    assert np.array_equal(ahead.image, first[-1])


def test_a_torch_pose_from_the_joints_follows_forward_kinematics(arm):
    q = np.array([0.1, 0.8, -1.4])
    pose = torch_pose_from_joints(arm, q)
    np.testing.assert_allclose(pose.tip, forward_position(arm, q), atol=1e-12)
    assert np.linalg.norm(pose.elbow - pose.tip) == pytest.approx(arm.a3)
    assert np.linalg.norm(pose.axis) == pytest.approx(1.0)
    np.testing.assert_allclose(pose.tip + pose.axis * arm.a3, pose.elbow, atol=1e-12)
    assert isinstance(pose, TorchPose)
