"""The constant-speed weld planner core: phases, event times, speed, limits and refusals."""

import pathlib

import numpy as np
import pytest
import yaml

from weld_geometry.arm_model import load_arm
from weld_geometry.forward_kinematics import forward_position
from weld_kinematics.errors import JointPathError, PlannerConfigError, PlanningError
from weld_kinematics.kinematics import inverse_position
from weld_msgs.set_points import VOLTAGE_RANGE, WIRE_FEED_SPEED_RANGE, set_point_problem
from weld_node.parameters import config_file_problems

from weld_kinematics.node_parameters import TRAJECTORY_PLANNER
from weld_kinematics.trajectory_planner import (PARAMETERS, PlannerConfig, plan_weld,
                                                validate_joint_path, weld_arc_length)

CONFIG_FILE = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'trajectory_planner.yaml'


@pytest.fixture(scope='module')
def arm():
    return load_arm()


def joint_path(arm, points):
    result = inverse_position(arm, points)
    assert result.all_ok, result.first_failure()
    return result.q


def straight_seam(arm, length=0.3, spacing=0.001):
    """A diagonal seam of `length` [m] across the workspace, points `spacing` [m] apart."""
    n = int(round(length / spacing)) + 1
    direction = np.array([0.16, 0.22, 0.0]) / np.hypot(0.16, 0.22)
    start = np.array([0.25, 0.0, arm.torch_z]) - 0.5 * length * direction
    return start + np.linspace(0.0, length, n)[:, None] * direction


def curved_seam(arm, radius=0.08, spacing=0.001):
    """A half circle of `radius` [m] around (0.25, 0) m on the plate."""
    n = int(round(np.pi * radius / spacing)) + 1
    a = np.linspace(-np.pi / 2, np.pi / 2, n)
    return np.stack([0.25 + radius * np.cos(a) * 0.8, radius * np.sin(a),
                     np.full(n, arm.torch_z)], axis=-1)


def distance_to_polyline(points, poly):
    """Distance [m] from each of points (K, 3) to the polyline poly (N, 3)."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.einsum('kni,ni->kn', points[:, None] - a[None], ab) / np.sum(ab * ab, axis=1)
    foot = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None] - foot, axis=2), axis=1)


@pytest.fixture(scope='module')
def straight_plan(arm):
    seam = straight_seam(arm)
    return seam, plan_weld(arm, joint_path(arm, seam))


def test_phases_follow_each_other_and_the_event_times_match_them(arm, straight_plan):
    _, plan = straight_plan
    names = [s.name for s in plan.segments]
    assert names == ['approach', 'descend', 'arc_start_dwell', 'weld', 'crater_fill_dwell',
                     'retract', 'return']
    for a, b in zip(plan.segments, plan.segments[1:]):
        assert a.end_time == pytest.approx(b.start_time)
    config = PlannerConfig()
    assert plan.arc_on_time == pytest.approx(plan.segment('arc_start_dwell').start_time)
    assert plan.weld_start_time - plan.arc_on_time == pytest.approx(config.arc_start_dwell)
    assert plan.arc_off_time - plan.weld_end_time == pytest.approx(config.crater_fill_dwell)
    assert 0 < plan.arc_on_time <= plan.weld_start_time < plan.weld_end_time \
        <= plan.arc_off_time <= plan.duration
    assert plan.weld_end_time - plan.weld_start_time == pytest.approx(
        plan.seam_length / plan.travel_speed + config.speed_ramp_time)
    assert np.allclose(np.diff(plan.time), config.sample_period)
    assert np.allclose(plan.positions[[0, -1]], arm.home_position)
    assert np.all(plan.velocities[[0, -1]] == 0) and np.all(plan.accelerations[[0, -1]] == 0)


def test_the_torch_waits_at_the_seam_ends_during_the_dwells(arm, straight_plan):
    seam, plan = straight_plan
    start = (plan.time >= plan.arc_on_time) & (plan.time <= plan.weld_start_time)
    end = (plan.time >= plan.weld_end_time) & (plan.time <= plan.arc_off_time)
    assert start.sum() >= 45 and end.sum() >= 45
    assert np.max(np.linalg.norm(plan.tool_path[start] - seam[0], axis=1)) < 1e-9
    assert np.max(np.linalg.norm(plan.tool_path[end] - seam[-1], axis=1)) < 1e-9
    assert plan.seam_length == pytest.approx(0.3, abs=1e-9)


@pytest.mark.parametrize('speed', [0.003, 0.008, 0.02])
@pytest.mark.parametrize('shape', ['straight', 'curved'])
def test_the_weld_runs_at_constant_speed_on_the_seam(arm, shape, speed):
    seam = straight_seam(arm, 0.1) if shape == 'straight' else curved_seam(arm)
    plan = plan_weld(arm, joint_path(arm, seam), travel_speed=speed)
    assert plan.travel_speed == speed and plan.note == ''
    assert plan.speed_error() < 0.01
    assert plan.speed_error() < 1e-3   # in fact: chords of a 1 mm polyline
    weld = (plan.time >= plan.weld_start_time) & (plan.time <= plan.weld_end_time)
    assert np.max(distance_to_polyline(plan.tool_path[weld], seam)) < 1e-9
    t_mid, tool_speed = plan.tool_speed()
    assert np.max(tool_speed[(t_mid > plan.weld_start_time)
                             & (t_mid < plan.weld_end_time)]) < speed * 1.001


def test_the_torch_descends_and_lifts_straight_and_free_motion_stays_above_the_plate(
        arm, straight_plan):
    seam, plan = straight_plan
    config = PlannerConfig()
    for name, point, height in [('descend', seam[0], config.approach_height),
                                ('retract', seam[-1], config.retract_height)]:
        seg = plan.segment(name)
        sel = (plan.time >= seg.start_time) & (plan.time <= seg.end_time)
        tool = plan.tool_path[sel]
        assert np.max(np.abs(tool[:, :2] - point[:2])) < 1e-9
        z = tool[:, 2] - point[2]
        assert np.all(z >= -1e-9) and np.all(z <= height + 1e-9)
        assert np.all(np.diff(z) <= 1e-12) if name == 'descend' else np.all(np.diff(z) >= -1e-12)
    assert np.min(plan.tool_path[:, 2]) >= arm.torch_z - 1e-9


def test_limits_hold_and_the_derivatives_match_the_positions(arm, straight_plan):
    _, plan = straight_plan
    assert np.all(np.abs(plan.velocities) <= arm.max_velocities)
    assert np.all(np.abs(plan.accelerations) <= arm.max_accelerations)
    dt = plan.time[1] - plan.time[0]
    assert np.allclose(plan.velocities[1:-1],
                       (plan.positions[2:] - plan.positions[:-2]) / (2 * dt))
    # The approach is a smooth quintic: central differences match its analytic speed profile.
    seg = plan.segment('approach')
    sel = np.flatnonzero(plan.time < seg.end_time)[1:]
    peak = np.max(np.abs(plan.velocities[sel]), axis=0)
    displacement = np.abs(plan.positions[sel[-1] + 1] - arm.home_position)
    assert np.allclose(peak, 1.875 * displacement / (seg.end_time - seg.start_time), rtol=0.02)


def test_too_fast_a_travel_speed_is_lowered_to_a_feasible_one_and_said_so(arm):
    q = joint_path(arm, straight_seam(arm, 0.1))
    plan = plan_weld(arm, q, travel_speed=0.5)
    assert plan.requested_travel_speed == 0.5 and plan.travel_speed < 0.5
    assert 'lowered from 0.50000' in plan.note and 'limit' in plan.note
    assert 'speed ramp' in plan.note   # on this arm the ramp's acceleration is what binds
    assert any(j.name in plan.note for j in arm.joints)
    assert np.all(np.abs(plan.velocities) <= arm.max_velocities)
    assert np.all(np.abs(plan.accelerations) <= arm.max_accelerations)
    assert plan.speed_error() < 0.01
    # Not needlessly slow: 10 % more than the lowered speed is beyond the limits.
    again = plan_weld(arm, q, travel_speed=plan.travel_speed / 0.9)
    assert again.travel_speed < plan.travel_speed / 0.9 and again.note


def test_a_slow_arm_lowers_the_speed_through_the_velocity_limit(arm, tmp_path):
    data = yaml.safe_load(open(arm.source))
    for joint in data['joints']:
        joint['max_velocity'] = 0.02
    slow_file = tmp_path / 'slow_arm.yaml'
    slow_file.write_text(yaml.safe_dump(data))
    slow = load_arm(slow_file)
    plan = plan_weld(slow, joint_path(slow, straight_seam(slow, 0.1)), travel_speed=0.02)
    assert plan.travel_speed < 0.02 and 'velocity limit 0.02 rad/s' in plan.note
    assert np.all(np.abs(plan.velocities) <= slow.max_velocities)


def test_a_noisy_seam_stays_within_the_limits_and_on_its_polyline(arm):
    seam = straight_seam(arm, 0.1)
    seam[:, :2] += np.random.default_rng(7).normal(0.0, 0.0005, (len(seam), 2))
    plan = plan_weld(arm, joint_path(arm, seam), travel_speed=0.01)
    assert np.all(np.abs(plan.velocities) <= arm.max_velocities)
    assert np.all(np.abs(plan.accelerations) <= arm.max_accelerations)
    assert plan.travel_speed <= 0.01
    weld = (plan.time >= plan.weld_start_time) & (plan.time <= plan.weld_end_time)
    assert np.max(distance_to_polyline(plan.tool_path[weld], seam)) < 1e-9


def test_a_speed_below_the_minimum_is_refused(arm):
    q = joint_path(arm, straight_seam(arm, 0.1))
    with pytest.raises(PlanningError, match='below min_travel_speed 0.15'):
        plan_weld(arm, q, PlannerConfig(min_travel_speed=0.15), travel_speed=0.5)
    with pytest.raises(PlanningError, match=r'requested travel speed 0\.00050'):
        plan_weld(arm, q, travel_speed=0.0005)


def test_the_path_travel_speed_overrides_the_setting(arm):
    q = joint_path(arm, straight_seam(arm, 0.05))
    plan = plan_weld(arm, q, PlannerConfig(travel_speed=0.01), travel_speed=0.004)
    assert plan.travel_speed == plan.requested_travel_speed == 0.004
    assert plan_weld(arm, q, PlannerConfig(travel_speed=0.01)).travel_speed == 0.01


@pytest.mark.parametrize('case, index, text', [
    ('nan', 5, r'point 5: shoulder = nan rad is not a finite number'),
    ('flip', 11, r'points 10->11: .* jumps .* more than max_joint_step 0.05 rad'),
    ('limit', 7, r'point 7: elbow = -2\.9000 rad is outside its limits \[-2\.7, 0\.3\]'),
    ('one', 1, r'1 point\(s\): at least 2'),
    ('down', 11, r'point 11: shoulder = -1\.\d+ rad is outside its limits'),
])
def test_bad_joint_paths_are_refused_with_index_and_value(arm, case, index, text):
    q = joint_path(arm, straight_seam(arm, 0.02))
    if case == 'nan':
        q[5, 1] = np.nan
    elif case == 'flip':
        q[11:, 0] += 0.2            # an IK that jumped (an elbow-down flip is out of limits)
    elif case == 'down':
        q[11:] = inverse_position(arm, forward_position(arm, q[11:]), elbow='down').q
    elif case == 'limit':
        q[7, 2] = -2.9
    elif case == 'one':
        q = q[:1]
    with pytest.raises(JointPathError, match=text) as info:
        plan_weld(arm, q)
    assert info.value.index == index


def test_a_path_across_the_stretched_arm_singularity_is_refused(arm):
    q = np.stack([np.zeros(21), np.full(21, 0.2), np.linspace(-0.01, 0.01, 21)], axis=-1)
    with pytest.raises(JointPathError, match='changes the elbow branch'):
        validate_joint_path(arm, q, 0.05)


def test_repeated_points_and_a_very_short_seam_are_planned(arm):
    seam = straight_seam(arm, 0.002, spacing=0.0005)
    q = joint_path(arm, np.repeat(seam, 2, axis=0))
    plan = plan_weld(arm, q)
    assert plan.seam_length == pytest.approx(0.002)
    assert plan.speed_ramp_time == pytest.approx(min(0.1, 0.002 / 0.008))
    with pytest.raises(JointPathError, match='seam length'):
        plan_weld(arm, np.repeat(q[:1], 5, axis=0))


def test_zero_dwells_put_the_events_together(arm):
    q = joint_path(arm, straight_seam(arm, 0.02))
    plan = plan_weld(arm, q, PlannerConfig(arc_start_dwell=0.0, crater_fill_dwell=0.0))
    assert plan.arc_on_time == plan.weld_start_time
    assert plan.arc_off_time == plan.weld_end_time


def test_weld_arc_length_profile():
    t = np.linspace(0.0, 10.1, 10101)
    s = weld_arc_length(t, 0.08, 0.008, 0.1)
    assert s[0] == 0.0 and s[-1] == pytest.approx(0.08)
    assert np.all(np.diff(s) >= 0)
    speed = np.gradient(s, t)
    assert np.allclose(speed[(t > 0.11) & (t < 9.99)], 0.008)
    assert np.max(np.abs(np.gradient(speed, t))) < 1.5 * 0.008 / 0.1 * 1.01


def test_settings_are_validated_by_name():
    with pytest.raises(PlannerConfigError, match=r'sample_period = 0\.0 s: out of range 0\.001\.\.0\.1 s'):
        PlannerConfig(sample_period=0.0)
    with pytest.raises(PlannerConfigError, match='travel_speed = nan'):
        PlannerConfig(travel_speed=float('nan'))


def test_the_config_file_holds_the_table_defaults():
    assert config_file_problems(TRAJECTORY_PLANNER, CONFIG_FILE) == []
    assert set(PARAMETERS) < set(TRAJECTORY_PLANNER)
    assert PlannerConfig() == PlannerConfig(**{n: TRAJECTORY_PLANNER[n].default
                                               for n in PARAMETERS})


def test_the_set_points_follow_the_drivers_rule():
    """The table's range is the rule's range: what the planner takes, the driver takes."""
    for name, (low, high) in (('wire_feed_speed', WIRE_FEED_SPEED_RANGE),
                              ('voltage', VOLTAGE_RANGE)):
        spec = PARAMETERS[name]
        assert (spec.low, spec.high) == (low, high)
        for value in (low, high):
            values = {'wire_feed_speed': 0.08, 'voltage': 18.0, name: value}
            assert set_point_problem(**values) == ''
            PlannerConfig(**values)
        for value in (0.0, low * 0.99, high * 1.01):
            values = {'wire_feed_speed': 0.08, 'voltage': 18.0, name: value}
            assert name in set_point_problem(**values)
            with pytest.raises(PlannerConfigError, match=f'{name} = '):
                PlannerConfig(**values)


def test_a_plan_with_set_points_the_driver_refuses_is_refused(arm):
    config = PlannerConfig()
    object.__setattr__(config, 'wire_feed_speed', 0.0)   # past the config's own check
    with pytest.raises(PlanningError, match=r'wire_feed_speed 0\.0 m/s is outside'):
        plan_weld(arm, joint_path(arm, straight_seam(arm, 0.02)), config)
