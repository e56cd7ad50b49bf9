"""plan_correction (pure): the corrected remaining weld path, its limits, the end-weld decisions,
and the executor taking (or refusing) a correction. No processes, no rclpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from weld_geometry.forward_kinematics import forward_position

from weld_driver import plan_correction as pc
from weld_driver import plan_executor as ex

DT = 0.01            # [s] plan sample period (the planner's default)
SPEED = 0.008        # [m/s] travel speed
LIMITS = pc.TrackingLimits()


def ik_elbow_up(arm, p: np.ndarray) -> np.ndarray:
    """Closed-form position IK of the 3-DOF arm (elbow up), (N, 3) [m] -> (N, 3) [rad]: the
    test's own, so that weld_driver's tests need no planner."""
    p = np.atleast_2d(p)
    t1 = np.arctan2(p[:, 1], p[:, 0])
    r = np.hypot(p[:, 0], p[:, 1])
    z = p[:, 2] - arm.d1
    c3 = (r ** 2 + z ** 2 - arm.a2 ** 2 - arm.a3 ** 2) / (2 * arm.a2 * arm.a3)
    t3 = -np.arccos(np.clip(c3, -1.0, 1.0))
    t2 = np.arctan2(z, r) - np.arctan2(arm.a3 * np.sin(t3), arm.a2 + arm.a3 * np.cos(t3))
    return np.stack([t1, t2, t3], axis=1)


def seam_points(length: float = 0.17, angle: float = 0.3, centre=(0.25, 0.0)) -> tuple:
    """A straight seam on the plate plane: (start (2,), unit direction (2,), length)."""
    d = np.array([math.sin(angle), math.cos(angle)])
    start = np.asarray(centre) - 0.5 * length * d
    return start, d, length


def weld_plan(arm, length: float = 0.17, angle: float = 0.3, stamp=(7, 0)) -> ex.Plan:
    """A weld plan as the planner makes one: dwell at the seam start (arc on), constant speed
    with smoothstep speed ramps, crater dwell, straight lift of 30 mm, hold; every DT."""
    start, d, length = seam_points(length, angle)
    ramp, dwell, lift_t = 0.1, 0.5, 1.0
    t_weld = length / SPEED + ramp
    arc_on, weld_start = 0.2, 0.7
    weld_end = weld_start + t_weld
    arc_off = weld_end + dwell
    end = arc_off + lift_t + 0.5
    t = np.arange(0.0, end + 1e-9, DT)
    tau = np.clip(t - weld_start, 0.0, t_weld)
    # distance along the seam: speed ramps (cubic smoothstep) at both ends

    def ramp_dist(x):
        u = np.clip(x / ramp, 0.0, 1.0)
        return SPEED * ramp * (u ** 3 - 0.5 * u ** 4)
    s = SPEED * tau - ramp_dist(ramp) + ramp_dist(ramp - np.minimum(tau, ramp)) \
        - ramp_dist(np.maximum(tau - (t_weld - ramp), 0.0))

    s = np.clip(s - s.min(), 0.0, None)
    s *= length / s.max()
    xy = start + s[:, None] * d
    lift = np.clip((t - arc_off) / lift_t, 0.0, 1.0)
    z = arm.torch_z + 0.03 * (10 * lift ** 3 - 15 * lift ** 4 + 6 * lift ** 5)
    q = ik_elbow_up(arm, np.column_stack([xy, z]))
    qd = np.gradient(q, t, axis=0)
    return ex.plan_from_arrays(arm.joint_names, arm.joint_names, t, q, qd, arc_on, weld_start,
                               weld_end, arc_off, 0.08, 18.0, stamp)


def measured(arm, offset: float = 0.0, slope: float = 0.0, from_s: float = 0.0,
             spacing: float = 0.001, angle: float = 0.3, noise: float = 0.0, seed: int = 0):
    """The seam as the detector reports it: points on the plate plane every spacing from
    from_s [m] along the seam to its end, shifted left of travel by offset + slope * s."""
    start, d, length = seam_points(angle=angle)
    n = np.array([-d[1], d[0]])
    s = np.arange(from_s, length + 1e-9, spacing)
    lat = offset + slope * s
    if noise:
        lat = lat + np.random.default_rng(seed).normal(0.0, noise, len(s))
    xy = start + s[:, None] * d + lat[:, None] * n
    return np.column_stack([xy, np.full(len(s), arm.plate_surface_z)])


def lateral_of(arm, plan, profile, idx):
    """Lateral offset [m] (left +) and along-track offset of FK(plan + dq) at plan samples."""
    _, d, _ = seam_points()
    n = np.array([-d[1], d[0]])
    q = plan.positions[idx] + np.array([profile.at(t) for t in plan.times[idx]])
    diff = forward_position(arm, q) - forward_position(arm, plan.positions[idx])
    return diff[:, :2] @ n, diff[:, :2] @ d, diff[:, 2]


def check_limits(y: np.ndarray, dt: float, limits: pc.TrackingLimits = LIMITS):
    v = np.diff(y) / dt
    a = np.diff(v) / dt
    assert np.max(np.abs(v)) <= limits.max_correction_rate * (1 + 1e-6) + 1e-9
    assert np.max(np.abs(a)) <= limits.max_correction_accel * (1 + 1e-6) + 1e-5


@pytest.fixture
def plan(arm):
    return weld_plan(arm)


def test_the_test_plan_is_a_weld_along_the_seam(arm, plan):
    assert ex.validate_plan(plan, arm) == ''
    geo = pc.PlanGeometry(plan, arm)
    assert geo.length == pytest.approx(0.17, abs=1e-6)
    tool = forward_position(arm, plan.positions[geo.weld_index])
    assert np.allclose(tool[:, 2], arm.torch_z, atol=1e-9)


def test_a_constant_offset_moves_the_rest_of_the_weld_by_it_within_the_limits(arm, plan):
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    t_now = plan.weld_start_time + 5.0              # 40 mm into the weld
    seam = measured(arm, offset=0.001, from_s=0.05)     # the torch hides the 10 mm before it
    d = tracker.on_seam(seam, t_now)
    assert d.kind == pc.CORRECT, d.reason
    assert d.measured_offset == pytest.approx(0.001, abs=1e-6)
    assert d.applied_offset == 0.0
    prof = d.profile
    assert prof.plan_stamp == plan.stamp and prof.problem() == ''
    assert prof.times[0] <= t_now - pc.PROFILE_HISTORY + DT
    # nothing changes before the hand-over: no jump whenever the bus process takes it
    before = plan.times[(plan.times >= prof.times[0]) & (plan.times <= d.handover_time)]
    assert all(np.all(prof.at(t) == 0.0) for t in before)
    # the applied lateral offset: limited rate and acceleration, then exactly the measured one
    y = d.lateral.y
    check_limits(y, DT)
    assert np.max(np.abs(np.diff(prof.offsets, axis=0))) < LIMITS.max_correction_rate * DT * 10
    reached = d.lateral.first + int(np.argmax(np.abs(y - 0.001) < 1e-9))
    t_reached = plan.times[reached] - d.handover_time
    # a 1 mm move at 2 mm/s and 10 mm/s^2 (braking at half of it): under a second
    assert 0.3 < t_reached < 1.0
    # FK of the corrected set points lies on the measured seam, at welding height, and the
    # torch is where the plan has it along the seam (travel speed kept)
    idx = np.flatnonzero((plan.times > plan.times[reached]) & (plan.times < plan.weld_end_time))
    lat, along, dz = lateral_of(arm, plan, prof, idx)
    assert np.max(np.abs(lat - 0.001)) < 1e-8
    assert np.max(np.abs(along)) < 1e-8 and np.max(np.abs(dz)) < 1e-8
    # the coarse corrected tool path of the message: from the hand-over to the weld end
    assert 10 <= len(d.tool_path) <= pc.TOOL_PATH_POINTS
    assert np.allclose(d.tool_path[-1, 2], arm.torch_z, atol=1e-5)


def test_a_drifting_seam_is_followed_and_repeated_corrections_stay_continuous(arm, plan):
    """The seam turns away (offset growing along it) and the plates keep moving: a new
    measurement every frame, each profile taken over at its hand-over; the executed offset
    never steps, keeps the limits, and ends on the seam."""
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    t0 = plan.weld_start_time + 2.0
    frame = 1.0 / 30
    executed_y = []
    old = None
    starts = np.searchsorted(plan.times, t0 + np.arange(61) * frame)
    for i in range(60):
        t_now = t0 + i * frame
        drift = 0.0005 * i / 60                   # the plates move 0.5 mm during these 2 s
        seam = measured(arm, offset=drift, slope=0.01, from_s=0.02 + SPEED * i * frame,
                        noise=2e-5, seed=i)
        d = tracker.on_seam(seam, t_now)
        assert d.kind == pc.CORRECT, d.reason
        # the bus process takes it one 5 ms period after the node's estimate of now
        assert pc.continuity_problem(old, d.profile, t_now + 0.005, arm.rad_per_tick) == ''
        tracker.accepted(d)
        old = d.profile
        # what the bus process executes until the next one: this profile's samples
        executed_y.extend(d.lateral.y[np.arange(starts[i], starts[i + 1]) - d.lateral.first])
    check_limits(np.array(executed_y), DT)
    # the last profile, run to the weld end: on the last measured seam within noise
    idx = np.flatnonzero((plan.times > t_now + 3.0) & (plan.times < plan.weld_end_time - 1.0))
    s = tracker.geometry.travel[idx]
    lat, _, _ = lateral_of(arm, plan, old, idx)
    err = lat - (0.0005 * 59 / 60 + 0.01 * s)
    assert abs(np.mean(err)) < 5e-6 and np.max(np.abs(err)) < 6e-5   # detector noise 20 um


def test_a_step_in_the_profile_is_refused_by_the_continuity_check(arm, plan):
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    t_now = plan.weld_start_time + 3.0
    d = tracker.on_seam(measured(arm, offset=0.001), t_now)
    assert pc.continuity_problem(None, d.profile, t_now, arm.rad_per_tick) == ''
    jumped = pc.CorrectionProfile(plan.stamp, 9, d.profile.times, d.profile.offsets + 1e-3,
                                  d.handover_time)
    why = pc.continuity_problem(d.profile, jumped, t_now, arm.rad_per_tick)
    assert 'discontinuous' in why and 'offset jumps' in why
    tilted = d.profile.offsets + 0.01 * (d.profile.times - t_now)[:, None]
    why = pc.continuity_problem(d.profile, pc.CorrectionProfile(
        plan.stamp, 10, d.profile.times, tilted, t_now), t_now, arm.rad_per_tick)
    assert 'rate jumps' in why


def test_an_offset_beyond_the_limit_ends_the_weld(arm, plan):
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    d = tracker.on_seam(measured(arm, offset=0.0062), plan.weld_start_time + 3.0)
    assert d.kind == pc.END_WELD
    assert 'tracking_max_lateral_offset 5.00 mm' in d.reason and '+6.20 mm' in d.reason
    # once ended, nothing more is corrected
    assert tracker.on_seam(measured(arm), plan.weld_start_time + 3.1).kind == pc.SKIP
    # a seam that turns beyond the limit further on ends the weld now, not when it gets there
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    d = tracker.on_seam(measured(arm, slope=0.05), plan.weld_start_time + 1.0)
    assert d.kind == pc.END_WELD and 'along the seam' in d.reason


def test_a_seam_lost_for_the_lost_distance_of_travel_ends_the_weld(arm, plan):
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    t_found = plan.weld_start_time + 4.0
    assert tracker.on_seam(measured(arm, from_s=0.04), t_found).kind == pc.CORRECT
    allowed = LIMITS.max_lost_distance / SPEED          # 2.5 s of travel
    # flash frames and occlusions (no seam) for less than that: normal
    for k in range(1, 70):
        t = t_found + k * allowed / 70
        assert tracker.on_seam(None, t).kind == pc.SKIP
    assert tracker.check_lost(t_found + allowed - 0.05) is None
    assert tracker.lost_distance(t_found + 1.0) == pytest.approx(SPEED, rel=1e-6)
    d = tracker.check_lost(t_found + allowed + 0.05)
    assert d is not None and d.kind == pc.END_WELD
    assert 'no seam found for 20.4 mm' in d.reason and 'tracking_max_lost_distance' in d.reason
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    tracker.on_seam(measured(arm, from_s=0.04), t_found)
    # the detector's 'end of the seam' (nothing left past the torch mask) is not a lost seam
    assert tracker.on_end_of_seam(t_found + 2.0).kind == pc.SKIP
    assert tracker.check_lost(t_found + 2.0 + allowed - 0.05) is None
    # before any seam: counted from the weld start, not from the plan start
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    assert tracker.check_lost(plan.weld_start_time + allowed - 0.05) is None
    # (the speed ramp at the weld start travels 0.4 mm less than the full speed would)
    assert tracker.on_seam(None, plan.weld_start_time + allowed + 0.1).kind == pc.END_WELD
    # after the weld end the torch does not travel: nothing is lost
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    tracker.on_seam(measured(arm, from_s=0.165), plan.weld_end_time - 0.5)
    assert tracker.check_lost(plan.arc_off_time + 1.0) is None


def test_after_the_weld_the_offset_holds_then_returns_to_zero_smoothly(arm, plan):
    tracker = pc.SeamTracker(plan, arm, LIMITS)
    t_now = plan.weld_end_time - 1.5
    d = tracker.on_seam(measured(arm, offset=-0.0015, from_s=0.16), t_now)
    assert d.kind == pc.CORRECT, d.reason
    y, first = d.lateral.y, d.lateral.first
    times = plan.times[first:first + len(y)]
    check_limits(y, DT)
    crater = (times >= plan.weld_end_time) & (times < plan.arc_off_time)
    assert np.allclose(y[crater], -0.0015, atol=1e-9)        # the torch stays on the seam end
    after = times >= plan.arc_off_time
    assert y[-1] == 0.0 and np.all(np.diff(np.abs(y[after])) <= 1e-12)   # back to zero
    assert times[-1] < plan.times[-1]                       # held at zero beyond the profile
    assert np.all(d.profile.at(plan.times[-1]) == 0.0)
    # after the weld nothing is corrected any more
    assert tracker.on_seam(measured(arm), plan.weld_end_time + 0.1).kind == pc.SKIP


def test_measurements_that_do_not_cover_the_weld_are_refused(arm, plan):
    tracker = pc.SeamTracker(plan, arm, pc.TrackingLimits(max_lost_distance=0.5))
    t_now = plan.weld_start_time + 10.0           # 80 mm along
    d = tracker.on_seam(measured(arm)[:40], t_now)
    assert d.kind == pc.REFUSE and 'behind the torch' in d.reason
    start, d, length = seam_points()
    beyond = start + (length + np.linspace(0.001, 0.02, 20))[:, None] * d   # past the weld end
    assert tracker.on_seam(np.column_stack([beyond, np.zeros(20)]), t_now).kind == pc.REFUSE
    assert tracker.on_seam(np.full((5, 3), np.nan), t_now).kind == pc.REFUSE
    # refusals do not count as a found seam
    assert tracker.lost_distance(t_now) == pytest.approx(tracker.geometry.travel_at(t_now))


def test_follow_keeps_its_limits_and_lands_on_the_target():
    rng = np.random.default_rng(3)
    target = np.concatenate([np.zeros(50), np.full(200, 0.002), np.cumsum(
        rng.normal(0, 2e-5, 300)), np.full(200, -0.001)])
    dt = np.full(len(target) - 1, DT)
    y = pc.follow(target, dt, 0.0005, -0.001, 0.002, 0.01)
    assert y[0] == 0.0005
    v = np.diff(y) / DT
    assert abs(v[0] - (-0.001)) <= 0.01 * DT + 1e-12
    check_limits(y, DT)
    assert np.all(y[-20:] == -0.001)                # exactly on a target that keeps the limits
    with pytest.raises(pc.TrackingError, match='max_correction_rate = 0.0'):
        pc.TrackingLimits(max_correction_rate=0.0)


def test_the_executor_adds_the_correction_and_refuses_a_jump(arm, make_plan):
    plan = make_plan(duration=3.0, stamp=(4, 0))
    core = ex.Executor(arm, ex.ExecutorParams(auto_start=True, preflow_time=0.0))
    assert core.offer_plan(plan)[0]
    q0 = plan.positions[0]
    core.step(0.0, q0)
    cmd = core.step(0.005, q0)
    assert cmd.state == ex.EXECUTING

    def run_until(t_end: float, offset):
        """Step every 5 ms to t_end, the servos exactly on the (corrected) set point."""
        cmd, traj = None, core.trajectory
        for t in np.arange(core._t_exec + 0.005, t_end + 1e-9, 0.005):
            goal, _ = traj.sample(t)
            cmd = core.step(t, goal + offset(t))
            if cmd.state != ex.EXECUTING:
                break
        return cmd

    ramp = np.clip((plan.times - 1.0) / 1.0, 0.0, 1.0)
    dq = 0.004 * (ramp ** 2)[:, None] * np.array([1.0, -1.0, 0.5])
    good = pc.CorrectionProfile(plan.stamp, 1, plan.times.copy(), dq, 1.0)
    ok, text, t = core.offer_correction(good)
    assert ok, text
    assert core.corrections_taken == 1
    # the set point is the plan's plus the offset; following error against it
    cmd = run_until(2.0, good.at)
    goal, _ = core.trajectory.sample(2.0)
    assert np.allclose(cmd.goal, goal + good.at(2.0), atol=1e-12)
    assert cmd.following_error < 0.002        # one period of motion, not the 4 mrad offset
    # a profile that jumps at the plan time now is refused, the running one stays
    bad = pc.CorrectionProfile(plan.stamp, 2, plan.times.copy(), dq + 0.01, 2.0)
    ok, text, _ = core.offer_correction(bad)
    assert not ok and 'discontinuous' in text
    assert core.correction is good
    other = pc.CorrectionProfile((9, 9), 3, plan.times.copy(), dq, 2.0)
    ok, text, _ = core.offer_correction(other)
    assert not ok and 'plan stamped (9, 9)' in text
    out = pc.CorrectionProfile(plan.stamp, 4, plan.times.copy(), dq + np.where(
        plan.times[:, None] > 2.5, 3.0, 0.0) * np.array([0, 1, 0]), 2.0)
    ok, text, _ = core.offer_correction(out)
    assert not ok and 'joint limits' in text
    # done: held at the corrected end point; a correction after the plan is refused
    traj = core.trajectory
    cmd = run_until(traj.duration + 0.01, good.at)
    end_goal, _ = traj.sample(traj.duration)
    assert cmd.state == ex.DONE
    assert np.allclose(cmd.goal, end_goal + dq[-1])
    ok, text, _ = core.offer_correction(good)
    assert not ok and 'no plan is executing' in text
