"""Settings checked before anything starts: weld_stack.py --params against every node's table.

The tables are found the way the entry script finds them (the installed packages' entry
points); each package's config/<executable>.yaml must equal its table and pass the check.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest
import yaml
from weld_node.parameters import check_params_file, config_file_problems, node_tables

ROOT = pathlib.Path(__file__).resolve().parents[1]
NODES = ('seam_detector', 'camera_node', 'anfis_ik', 'trajectory_planner', 'weld_driver',
         'bag_player', 'bag_recorder', 'camera_sim')


def test_every_node_of_the_stack_has_a_table():
    assert set(NODES) <= set(node_tables())


@pytest.mark.parametrize('node', NODES)
def test_each_config_file_equals_its_table_and_passes_the_check(node):
    table = node_tables()[node]
    config = ROOT / 'ros2_ws' / 'src' / table.config_file
    assert config.name == f'{node}.yaml'
    assert config_file_problems(table, config) == []
    assert check_params_file(config) == []


def run_stack_with(tmp_path: pathlib.Path, params: dict) -> subprocess.CompletedProcess:
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    run_dir = tmp_path / 'tmp'
    run_dir.mkdir()
    # The run folder is a mkdtemp under TMPDIR, made only once every check has passed.
    env = dict(os.environ, TMPDIR=str(run_dir))
    return subprocess.run([sys.executable, str(ROOT / 'weld_stack.py'), '--params', str(path)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)


@pytest.mark.e2e
@pytest.mark.parametrize('params, text', [
    ({'trajectory_planner': {'ros__parameters': {'travel_sped': 0.01}}},
     "trajectory_planner: 'travel_sped' is not a parameter of trajectory_planner (did you "
     "mean 'travel_speed'?)"),
    ({'trajectory_planner': {'ros__parameters': {'travel_speed': 'fast'}}},
     "trajectory_planner: travel_speed = 'fast': expected a double [m/s]"),
    ({'/weld_driver': {'ros__parameters': {'control_rate_hz': 20.0}}},
     '/weld_driver: control_rate_hz = 20.0 Hz: out of range 100.0..1000.0 Hz'),
    ({'/**': {'ros__parameters': {'wire_feed_speed': 0.0}}},
     '/** (trajectory_planner): wire_feed_speed = 0.0 m/s: out of range 0.01..0.5 m/s'),
], ids=['typo', 'fast', 'out_of_range', 'wire_feed_speed_0'])
def test_a_bad_params_file_is_refused_before_any_process_starts(tmp_path, params, text):
    result = run_stack_with(tmp_path, params)
    assert result.returncode == 2, result.stdout[-2000:] + result.stderr[-2000:]
    assert f'{tmp_path / "bad.yaml"}: {text}' in result.stderr, result.stderr
    assert 'started ' not in result.stdout, result.stdout
    assert list((tmp_path / 'tmp').iterdir()) == []      # not even a run folder
