"""Pre-flight checks: every refusal names what to change, before any process starts."""

from __future__ import annotations

import pytest

from weld_supervisor.errors import StackError
from weld_supervisor.options import StackOptions
from weld_supervisor.preflight import preflight


def test_hardware_needs_both_ports():
    with pytest.raises(StackError, match='--hardware needs --port'):
        preflight(StackOptions(sim=False, hardware=True, camera='/dev/video0'))
    with pytest.raises(StackError, match='--hardware needs --torch-port'):
        preflight(StackOptions(sim=False, hardware=True, camera='/dev/video0',
                               port='/dev/ttyUSB0'))


def test_a_missing_bag_or_params_file_is_named(tmp_path):
    with pytest.raises(StackError, match=r'nope.mcap: no such file \(bundled bags are in /b\)'):
        preflight(StackOptions(bag=tmp_path / 'nope.mcap'), bundled_bags='/b')
    bag = tmp_path / 'a.mcap'
    bag.write_bytes(b'')
    with pytest.raises(StackError, match='--params .*p.yaml: no such file'):
        preflight(StackOptions(bag=bag, params=tmp_path / 'p.yaml'))


def test_the_bundled_files_pass(tmp_path):
    bag = tmp_path / 'a.mcap'
    bag.write_bytes(b'')
    preflight(StackOptions(bag=bag, report=tmp_path / 'report'))
