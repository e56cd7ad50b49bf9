"""The whole stack over DDS between separate processes: bag -> seam -> joints -> trajectory ->
software servo bus and simulated welder, started by weld_stack.py as a user would."""

from __future__ import annotations

import json
import pathlib
import re
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAGS = ROOT / 'bags'
NEGATIVE = ('no_joint', 'empty_table')
FAST = ['--travel-speed', '0.03', '--timeout', '90']

pytestmark = pytest.mark.e2e


def bundled_bags() -> list[pathlib.Path]:
    return sorted(BAGS.glob('*.mcap'))


def run_stack(*args, timeout: float = 150.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / 'weld_stack.py'), *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def started_pids(output: str) -> list[int]:
    return [int(p) for p in re.findall(r'started \S+ \(pid (\d+)\)', output)]


def assert_all_stopped(output: str):
    pids = started_pids(output)
    assert pids, output
    for pid in pids:
        assert not pathlib.Path(f'/proc/{pid}').exists() or \
            'zombie' in pathlib.Path(f'/proc/{pid}/status').read_text().lower(), \
            f'process {pid} still runs after the stack exited'


@pytest.mark.parametrize('bag', [b for b in bundled_bags() if b.stem not in NEGATIVE],
                         ids=lambda b: b.stem)
def test_the_torch_follows_the_ground_truth_seam(bag, tmp_path):
    result = run_stack('--bag', bag, '--report', tmp_path, *FAST)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['reference'] == 'ground truth'
    assert summary['arc_on_s'] > 0.5 * summary['planned_arc_on_s']
    assert summary['executed_rms_mm'] < 0.5, summary
    assert summary['executed_max_mm'] < 1.5, summary
    assert summary['achieved_travel_speed_mm_s'] == pytest.approx(
        summary['planned_travel_speed_mm_s'], rel=0.03)
    assert (tmp_path / 'report.png').stat().st_size > 10_000
    assert_all_stopped(result.stdout)


@pytest.mark.parametrize('bag', [BAGS / f'{n}.mcap' for n in NEGATIVE], ids=lambda b: b.stem)
def test_no_seam_no_weld(bag, tmp_path):
    if not bag.exists():
        pytest.skip(f'{bag.name} is not bundled')
    result = run_stack('--bag', bag, '--report', tmp_path, '--timeout', '12')
    assert result.returncode == 4, result.stdout[-3000:] + result.stderr[-3000:]
    assert 'seam not found' in result.stdout
    assert 'starting the weld' not in result.stdout
    assert not (tmp_path / 'summary.json').exists()
    assert_all_stopped(result.stdout)


def test_refuses_to_start_on_a_missing_bag(tmp_path):
    result = run_stack('--bag', tmp_path / 'nope.mcap')
    assert result.returncode == 2
    assert 'nope.mcap: no such file' in result.stderr


def test_refuses_hardware_without_a_port():
    result = run_stack('--hardware')
    assert result.returncode == 2
    assert '--hardware needs --port' in result.stderr
