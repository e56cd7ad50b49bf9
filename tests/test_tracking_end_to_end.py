"""Seam tracking over DDS between separate processes, started by weld_stack.py as a user would:
the live simulated camera (camera_sim) sees plates that drift while they are welded, the
detector measures the seam ahead of the torch, the driver corrects the rest of the plan, and
the report compares the torch with the ground truth of each moment."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.e2e


def test_a_drifting_seam_is_followed_and_the_first_plan_would_have_missed_it(
        tmp_path, check_travel_speed):
    # 20 mm/s: 170 mm in 8.5 s of arc; the seam's end drifts about 1 mm by then.
    result = subprocess.run([sys.executable, str(ROOT / 'weld_stack.py'), '--scenario',
                             'drift_3mm_gap', '--travel-speed', '0.02', '--report', tmp_path,
                             '--timeout', '120'], capture_output=True, text=True, timeout=240,
                            cwd=ROOT)
    out = result.stdout[-4000:] + result.stderr[-3000:]
    assert result.returncode == 0, out
    summary = json.loads((tmp_path / 'summary.json').read_text())
    tracking = summary['tracking']
    assert summary['seam_moved_mm'] > 0.6, summary          # the plates did move
    assert tracking['corrections_accepted'] > 30, tracking
    assert tracking['corrections_refused'] == 0 and not tracking['ended_by_tracking'], tracking
    assert tracking['tracked_frames'] > 30 and tracking['correction_latency_p50_ms'] > 0
    # with tracking the torch stays on the moving seam; the first plan drifts off it
    assert summary['executed_rms_mm'] < 0.4, summary
    assert summary['executed_max_mm'] < 1.2, summary
    assert tracking['first_plan_max_mm'] > summary['seam_moved_mm'] * 0.8, summary
    assert tracking['first_plan_rms_mm'] > 1.5 * summary['executed_rms_mm'], summary
    assert summary['planned_travel_speed_mm_s'] == pytest.approx(20.0)
    check_travel_speed(summary)
    lines = (tmp_path / 'corrections.jsonl').read_text().splitlines()
    assert len(lines) == tracking['corrections_accepted'] + tracking['corrections_refused']
    assert 'without tracking' in result.stdout and 'seam moved' in result.stdout
