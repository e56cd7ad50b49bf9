"""weld_stack.py's command line (pure: parsed, nothing started): the camera source, tracking
on by default only where the torch is in view of a simulated camera, a scenario by name."""

from __future__ import annotations

import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location('weld_stack', ROOT / 'weld_stack.py')
weld_stack = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(weld_stack)


def test_the_demo_replays_the_default_bag_without_tracking():
    args = weld_stack.parse_args([])
    assert args.bag == weld_stack.DEFAULT_BAG and args.scenario is None
    assert args.tracking is False


def test_a_shipped_scenario_by_name_tracks_unless_told_not_to():
    args = weld_stack.parse_args(['--scenario', 'drift_3mm_gap'])
    assert args.scenario == weld_stack.SCENARIOS / 'drift_3mm_gap.yaml'
    assert args.bag is None and args.tracking is True
    assert weld_stack.parse_args(['--scenario', 'still', '--tracking', 'off']).tracking is False
    assert weld_stack.parse_args(['--bag', str(weld_stack.DEFAULT_BAG), '--tracking',
                                  'on']).tracking is True


def test_one_camera_source_only(capsys):
    with pytest.raises(SystemExit) as exit_info:
        weld_stack.parse_args(['--scenario', 'still', '--bag', 'x.mcap'])
    assert exit_info.value.code == 2
    assert 'not allowed with argument' in capsys.readouterr().err
