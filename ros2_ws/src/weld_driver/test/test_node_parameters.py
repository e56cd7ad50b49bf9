"""The weld_driver table: its config file, --help, and settings refused before the bus opens."""

import pathlib
import subprocess
import sys

import pytest
from weld_node.parameters import config_file_problems

from weld_driver.node_parameters import WELD_DRIVER

PACKAGE = pathlib.Path(__file__).resolve().parents[1]
EXE = PACKAGE.parents[1] / 'install' / 'weld_driver' / 'lib' / 'weld_driver' / 'weld_driver'


def test_the_config_file_holds_the_table_defaults():
    assert config_file_problems(WELD_DRIVER, PACKAGE / 'config' / 'weld_driver.yaml') == []


def test_help_lists_every_parameter():
    out = subprocess.run([sys.executable, str(EXE), '--help'], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    for name in WELD_DRIVER:
        assert f'\n  {name}' in out.stdout
    assert 'control_rate_hz [Hz]  double, default 200.0, range 100.0..1000.0 Hz, read-only' \
        in out.stdout


@pytest.mark.parametrize('setting, text', [
    ('control_rate_hz:=50.0', 'control_rate_hz = 50.0 Hz: out of range 100.0..1000.0 Hz'),
    ('torch_backend:=plasma', "torch_backend = 'plasma': one of 'relay', 'sim'"),
    ('auto_start:=maybe', "auto_start = 'maybe': expected a bool"),
])
def test_bad_settings_exit_2_before_the_bus_opens(setting, text):
    out = subprocess.run([sys.executable, str(EXE), '--ros-args', '-p', setting],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert text in out.stderr
    assert 'bus' not in out.stdout.lower()      # refused before any serial port was opened
