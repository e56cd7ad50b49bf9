"""The seam_detector and camera_node tables: their config files, and the cores' defaults."""

import dataclasses
import pathlib
import subprocess
import sys

import pytest
from weld_node.parameters import config_file_problems

from weld_perception.node_parameters import CAMERA_NODE, DETECTOR_FIELDS, SEAM_DETECTOR
from weld_perception.seam_detector import DetectorConfig
from weld_perception.temporal_filter import TemporalFilter

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config'


@pytest.mark.parametrize('table', [SEAM_DETECTOR, CAMERA_NODE], ids=lambda t: t.node_name)
def test_the_config_file_holds_the_table_defaults(table):
    assert config_file_problems(table, CONFIG / f'{table.node_name}.yaml') == []


def test_the_detector_and_filter_defaults_are_the_cores_own():
    assert DetectorConfig(**{n: SEAM_DETECTOR[n].default for n in DETECTOR_FIELDS}) == \
        DetectorConfig()
    assert {f.name for f in dataclasses.fields(DetectorConfig)} >= set(DETECTOR_FIELDS)
    default = TemporalFilter()
    assert (default.window, default.outlier_px, default.hold_frames) == (
        SEAM_DETECTOR['temporal_window'].default, SEAM_DETECTOR['outlier_px'].default,
        SEAM_DETECTOR['hold_frames'].default)


@pytest.mark.parametrize('table', [SEAM_DETECTOR, CAMERA_NODE], ids=lambda t: t.node_name)
def test_help_answers_and_bad_settings_exit_2(table):
    exe = pathlib.Path(__file__).resolve().parents[3] / 'install' / 'weld_perception' / \
        'lib' / 'weld_perception' / table.node_name
    out = subprocess.run([sys.executable, str(exe), '--help'], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    for name in table:
        assert f'\n  {name}' in out.stdout
    bad = 'polarity:=grey' if table is SEAM_DETECTOR else 'fps:=0.0'
    out = subprocess.run([sys.executable, str(exe), '--ros-args', '-p', bad],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert bad.split(':=')[0] in out.stderr and 'refused to start' in out.stderr
