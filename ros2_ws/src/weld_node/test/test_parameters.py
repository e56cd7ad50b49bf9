"""The parameter table: specs, problems, --help text, parameter files, config files. Pure."""

import pytest
import yaml

from weld_node.parameters import (ParameterTable, ParameterTableError, boolean,
                                  check_params_file, config_file_problems, double, integer,
                                  string, string_array)

PLANNER = ParameterTable('trajectory_planner', [
    double('travel_speed', 0.008, 'm/s', 0.0005, 0.2, 'torch travel speed'),
    double('wire_feed_speed', 0.08, 'm/s', 0.01, 0.5, 'wire feed speed'),
    boolean('publish_unchanged', False, 'publish every path'),
])
DETECTOR = ParameterTable('seam_detector', [
    integer('coarse_size', 640, 'px', 64, 4096, 'coarse image long side'),
    string('polarity', 'dark', 'gap darker or brighter', choices=('dark', 'bright')),
    string_array('topics', 'topics'),
])
TABLES = {t.node_name: t for t in (PLANNER, DETECTOR)}
DOUBLE_ONE = double('dwell', 0.5, 's', 0.0, 10.0, 'an int is fine for a double')


def write(tmp_path, data, name='params.yaml'):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_spec_checks_type_range_and_choices():
    speed = PLANNER['travel_speed']
    assert speed.problem(0.01) == ''
    assert PLANNER['wire_feed_speed'].problem(0) != '' and DOUBLE_ONE.problem(1) == ''  # int ok
    assert 'expected a double [m/s]' in speed.problem('fast')
    assert 'expected a double' in speed.problem(True)
    assert speed.problem(5.0) == 'travel_speed = 5.0 m/s: out of range 0.0005..0.2 m/s'
    assert 'finite' in speed.problem(float('nan'))
    size = DETECTOR['coarse_size']
    assert size.problem(640) == '' and 'expected an integer' in size.problem(640.0)
    assert "one of 'dark', 'bright'" in DETECTOR['polarity'].problem('grey')
    assert DETECTOR['topics'].problem(['/a', '/b']) == ''
    assert 'string array' in DETECTOR['topics'].problem([1, 2])


def test_a_table_refuses_to_contradict_itself():
    with pytest.raises(ParameterTableError, match='default of x = 5.0'):
        double('x', 5.0, 'm', 0.0, 1.0, 'too big a default')
    with pytest.raises(ParameterTableError, match='twice'):
        ParameterTable('n', [boolean('a', True, ''), boolean('a', False, '')])
    assert isinstance(double('y', 1, 'm', 0, 2, 'int default').default, float)


def test_help_lists_every_parameter_with_type_default_unit_range():
    text = PLANNER.help_text()
    assert 'travel_speed [m/s]  double, default 0.008, range 0.0005..0.2 m/s' in text
    assert 'publish_unchanged  bool, default false' in text
    assert "polarity  string, default dark, one of 'dark', 'bright'" in DETECTOR.help_text()


def test_a_good_file_has_no_problems(tmp_path):
    path = write(tmp_path, {
        'trajectory_planner': {'ros__parameters': {'travel_speed': 0.01, 'use_sim_time': True}},
        '/seam_detector': {'ros__parameters': {'polarity': 'bright', 'coarse_size': 800}},
        '/**': {'ros__parameters': {'publish_unchanged': True, 'qos_overrides': {
            '/weld/seam_path': {'subscription': {'depth': 3}}}}},
        'cell': {'trajectory_planner': {'ros__parameters': {'travel_speed': 1 / 100}}},
    })
    assert check_params_file(path, TABLES) == []


def test_a_typo_is_named_with_a_suggestion(tmp_path):
    path = write(tmp_path, {'trajectory_planner': {'ros__parameters': {'travel_sped': 0.01}}})
    assert check_params_file(path, TABLES) == [
        f"{path}: trajectory_planner: 'travel_sped' is not a parameter of trajectory_planner "
        "(did you mean 'travel_speed'?)"]


def test_wrong_types_and_ranges_are_each_named(tmp_path):
    path = write(tmp_path, {'trajectory_planner': {'ros__parameters': {
        'travel_speed': 'fast', 'wire_feed_speed': 0.0, 'publish_unchanged': 'yes please'}}})
    problems = check_params_file(path, TABLES)
    assert problems == [
        f"{path}: trajectory_planner: travel_speed = 'fast': expected a double [m/s]",
        f'{path}: trajectory_planner: wire_feed_speed = 0.0 m/s: out of range 0.01..0.5 m/s',
        f"{path}: trajectory_planner: publish_unchanged = 'yes please': expected a bool"]


def test_wildcard_sections_are_checked_against_every_node_that_has_the_key(tmp_path):
    path = write(tmp_path, {'/**': {'ros__parameters': {'travel_speed': 9.0, 'polarty': 'x'}}})
    problems = check_params_file(path, TABLES)
    assert len(problems) == 2
    assert 'travel_speed = 9.0 m/s: out of range' in problems[0]
    assert "'polarty' is not a parameter of any node (did you mean 'polarity'?)" in problems[1]


def test_an_unknown_node_and_a_bad_structure_are_named(tmp_path):
    path = write(tmp_path, {'trajectory_planer': {'ros__parameters': {'travel_speed': 0.01}},
                            'seam_detector': {'polarity': 'dark'}})
    problems = check_params_file(path, TABLES)
    assert problems == [
        f"{path}: seam_detector: no ros__parameters under it (expected \"seam_detector: "
        "ros__parameters: {name: value}\", found {'polarity': 'dark'})",
        f"{path}: trajectory_planer: no node of the stack is called that (did you mean "
        "'trajectory_planner'?)"]
    assert 'not YAML (line 2)' in check_params_file(write(tmp_path, 'a: [1,\n b: {', 'x.yaml'),
                                                    TABLES)[0]
    assert 'empty' in check_params_file(write(tmp_path, '', 'empty.yaml'), TABLES)[0]
    assert 'cannot read' in check_params_file(tmp_path / 'missing.yaml', TABLES)[0]


def test_config_file_problems_compare_a_config_with_the_table(tmp_path):
    good = write(tmp_path, {'trajectory_planner': {'ros__parameters': {
        'travel_speed': 0.008, 'wire_feed_speed': 0.08, 'publish_unchanged': False}}})
    assert config_file_problems(PLANNER, good) == []
    bad = write(tmp_path, {'trajectory_planner': {'ros__parameters': {
        'travel_speed': 0.009, 'wire_feed_speed': 0.08, 'travel_sped': 1.0}}}, 'bad.yaml')
    problems = config_file_problems(PLANNER, bad)
    assert any("'travel_sped' is not a parameter" in p for p in problems)
    assert any('travel_speed = 0.009, but the table default is 0.008' in p for p in problems)
    assert any('publish_unchanged is missing' in p for p in problems)
