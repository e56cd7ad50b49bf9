"""The process graph and each node's command line (pure: no process is started)."""

from __future__ import annotations

import pathlib

import pytest

from weld_supervisor.errors import StackError
from weld_supervisor.graph import build_graph
from weld_supervisor.options import StackOptions
from weld_supervisor.processes import NodeSpec, executable_path, node_command


def names(graph) -> list[str]:
    return [spec.name for spec, _ in graph]


def test_the_sim_graph_starts_the_simulators_and_driver_first_and_the_camera_last(tmp_path):
    graph = build_graph(StackOptions(bag=tmp_path / 'a.mcap'), tmp_path)
    assert names(graph) == ['servo_bus_sim', 'welder_sim', 'relay_guard', 'weld_driver',
                            'trajectory_planner', 'anfis_ik', 'seam_detector', 'bag_player']
    driver = graph[3][1]
    assert driver['port'] == str(tmp_path / 'ttyWELD0')
    # driver -> relay_guard's pty -> welder_sim's pty
    assert driver['torch_port'] == str(tmp_path / 'ttyTORCH0') == str(graph[2][0].link())
    guard_args = graph[2][0].args
    assert guard_args[guard_args.index('--board') + 1] == str(graph[1][0].link())
    assert driver['torch_backend'] == 'relay' and driver['auto_start'] == 'false'
    assert graph[0][0].link() == tmp_path / 'ttyWELD0'
    assert graph[-1][0].args == [str(tmp_path / 'a.mcap'), '--loop', '--restamp']
    # the bus, its simulator and the arc's guard keep their priority; the rest yields to them
    assert {spec.name for spec, _ in graph if spec.nice > 0} == {
        'trajectory_planner', 'anfis_ik', 'seam_detector', 'bag_player'}


def test_hardware_uses_the_given_ports_and_no_simulator(tmp_path):
    graph = build_graph(StackOptions(camera='/dev/video0', sim=False, hardware=True,
                                     port='/dev/ttyUSB0', torch_port='/dev/ttyUSB1'), tmp_path)
    assert names(graph) == ['relay_guard', 'weld_driver', 'trajectory_planner', 'anfis_ik',
                            'seam_detector', 'camera_node']
    guard_args = graph[0][0].args
    assert guard_args[guard_args.index('--board') + 1] == '/dev/ttyUSB1'   # the guard owns it
    assert graph[1][1]['port'] == '/dev/ttyUSB0'
    assert graph[1][1]['torch_port'] == str(tmp_path / 'ttyTORCH0') == str(graph[0][0].link())
    assert graph[-1][1] == {'source': '/dev/video0'}


def test_a_scenario_runs_the_live_camera_and_tracking_reaches_the_detector_and_driver(
        tmp_path):
    graph = build_graph(StackOptions(scenario=tmp_path / 'drift.yaml', tracking=True), tmp_path)
    assert names(graph)[-1] == 'camera_sim' and 'bag_player' not in names(graph)
    by_name = {spec.name: ov for spec, ov in graph}
    assert by_name['camera_sim'] == {'scenario': str(tmp_path / 'drift.yaml')}
    assert by_name['seam_detector']['tracking'] == 'true'
    assert by_name['weld_driver']['tracking'] == 'true'
    untracked = {spec.name: ov for spec, ov in build_graph(
        StackOptions(scenario=tmp_path / 'drift.yaml', tracking=False), tmp_path)}
    assert 'tracking' not in untracked['seam_detector']
    assert 'tracking' not in untracked['weld_driver']     # off: the nodes' own default
    # tracked: frame -> detector -> driver is one control path, not nicer than the host's work
    nice = {spec.name: spec.nice for spec, _ in graph}
    assert nice['seam_detector'] == nice['weld_driver'] == 0
    assert nice['trajectory_planner'] > 0 and nice['anfis_ik'] > 0 and nice['camera_sim'] > 0
    assert min(nice.values()) >= 0          # never raised for a whole process
    nice = {spec.name: spec.nice for spec, _ in build_graph(
        StackOptions(scenario=tmp_path / 'drift.yaml', tracking=False), tmp_path)}
    assert nice['camera_sim'] > 0 and nice['seam_detector'] > 0 and nice['weld_driver'] == 0


def test_camera_publishers_get_the_large_frame_profile_the_other_nodes_the_stacks(
        tmp_path, monkeypatch):
    """Unless the user has a profile of their own: then every process keeps it."""
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    monkeypatch.delenv('FASTDDS_DEFAULT_PROFILES_FILE', raising=False)
    graph = build_graph(StackOptions(scenario=tmp_path / 'still.yaml'), tmp_path)
    env = {spec.name: spec.env for spec, _ in graph}
    camera = pathlib.Path(env['camera_sim']['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert camera.is_file() and '<segment_size>8388608' in camera.read_text()
    stack = pathlib.Path(env['seam_detector']['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert stack.name == 'fastdds_stack.xml' and '<count>30</count>' in stack.read_text()
    assert '<count>30</count>' in camera.read_text()
    assert env['weld_driver'] == env['anfis_ik'] == env['seam_detector']
    assert env['servo_bus_sim'] == {}                     # not a ROS node
    from weld_supervisor.graph import fastdds_profile_env
    no_room = fastdds_profile_env(camera=True, shm=str(tmp_path / 'no_such_shm'))
    assert no_room == env['seam_detector']                # no room for the segment
    # The entry script's own profile (the stack's) is not taken for the user's.
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(stack))
    graph = build_graph(StackOptions(bag=tmp_path / 'a.mcap'), tmp_path)
    env = {spec.name: spec.env for spec, _ in graph}
    assert env['bag_player'] == {'FASTRTPS_DEFAULT_PROFILES_FILE': str(camera)}
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(tmp_path / 'mine.xml'))
    graph = build_graph(StackOptions(bag=tmp_path / 'a.mcap'), tmp_path)
    assert all(spec.env == {} for spec, _ in graph)


def test_travel_speed_and_record_reach_their_nodes(tmp_path):
    graph = build_graph(StackOptions(bag=tmp_path / 'a.mcap', travel_speed=0.02,
                                     record=tmp_path / 'out.mcap'), tmp_path)
    by_name = {spec.name: (spec, ov) for spec, ov in graph}
    assert by_name['trajectory_planner'][1] == {'travel_speed': '0.02'}
    assert by_name['bag_recorder'][0].args == ['-o', str(tmp_path / 'out.mcap'), '--all']


def test_only_keeps_the_named_nodes_in_start_order_and_refuses_an_unknown_one(tmp_path):
    graph = build_graph(StackOptions(bag=tmp_path / 'a.mcap',
                                     only=['seam_detector', 'weld_driver']), tmp_path)
    assert names(graph) == ['relay_guard', 'weld_driver', 'seam_detector']   # guard: driver's
    with pytest.raises(StackError, match='--only seam_detektor: not in this graph'):
        build_graph(StackOptions(bag=tmp_path / 'a.mcap', only=['seam_detektor']), tmp_path)


def test_a_node_command_has_its_defaults_then_the_user_file_then_the_overrides(tmp_path):
    spec = NodeSpec('trajectory_planner', 'weld_kinematics', 'trajectory_planner', [],
                    ros_node='trajectory_planner')
    user = tmp_path / 'user.yaml'
    cmd = node_command(spec, user, {'travel_speed': '0.02'})
    assert cmd[1] == str(executable_path('weld_kinematics', 'trajectory_planner'))
    ros = cmd[cmd.index('--ros-args'):]
    files = [ros[k + 1] for k, a in enumerate(ros) if a == '--params-file']
    assert pathlib.Path(files[0]).name == 'trajectory_planner.yaml'
    assert files[1] == str(user)
    assert ros[-2:] == ['-p', 'travel_speed:=0.02']
    assert ros.index(str(user)) < ros.index('-p')
    assert ['-r', '__node:=trajectory_planner'] == ros[1:3]


def test_a_node_without_package_params_and_a_plain_process_get_none(tmp_path):
    player = NodeSpec('bag_player', 'weld_bags', 'bag_player', ['x.mcap'], ros_node='bag_player',
                      params=False)
    assert '--params-file' not in node_command(player, None, {})
    sim = NodeSpec('welder_sim', 'weld_sim', 'welder_sim', ['--link', 'l'])
    assert '--ros-args' not in node_command(sim, tmp_path / 'user.yaml', {'a': '1'})


def test_a_missing_executable_is_named():
    with pytest.raises(StackError, match='weld_sim/no_such_node is not installed'):
        executable_path('weld_sim', 'no_such_node')
    with pytest.raises(StackError, match='package weld_nothing is not installed'):
        executable_path('weld_nothing', 'x')


def test_the_plan_nodes_get_the_run_id_and_the_recorder_overwrite(tmp_path):
    from weld_supervisor.graph import RUN_NODES
    graph = build_graph(StackOptions(bag=tmp_path / 'a.mcap', run_id='run-x',
                                     record=tmp_path / 'out.mcap', overwrite=True), tmp_path)
    for spec, overrides in graph:
        assert (overrides.get('run_id') == 'run-x') == (spec.name in RUN_NODES), spec.name
    recorder = next(spec for spec, _ in graph if spec.name == 'bag_recorder')
    assert '--overwrite' in recorder.args
