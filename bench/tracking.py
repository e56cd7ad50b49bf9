#!/usr/bin/env python3
"""Seam tracking benchmark: the whole stack (weld_stack.py --scenario) on the live simulated
camera, plates that drift while they are welded, with and without tracking.

1. Welds: each scenario once with tracking (the default with --scenario) and the still and
   drift ones once more with --tracking off, in the same run (the baseline). The error is the
   distance of the torch tip (FK of the joints read back from the servos) from the ground
   truth of the moment, at contact-tip height, over the weld (the report's executed error).
2. The camera: frames per second of the live renderer at 1280x1024 with the torch, arc glare
   and bead drawn, on one core, against the bag renderer (weld_sim.scene_renderer) as the
   baseline.

Last line: one JSON object with tracked_rms_mm, tracked_max_mm, untracked_rms_mm (3 mm drift),
quantization_floor_rms_mm, untracked_vs_tracked, correction_latency_p50_ms/_p99_ms,
camera_sim_fps, flash_frames_rejected, false_corrections and per-scenario numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / 'ros2_ws' / 'src' / 'weld_sim' / 'config' / 'scenarios'
# (scenario, run it once more without tracking)
RUNS = (('still', True), ('drift_1mm', True), ('drift_3mm_gap', True), ('flash_heavy', False))
STILL = ('still', 'flash_heavy')      # plates that do not move: a correction there is false
FALSE_CORRECTION_M = 0.1e-3           # [m] an applied offset beyond this on still plates
HEADLINE = 'drift_3mm_gap'


def weld(scenario: str, tracking: bool, out: pathlib.Path, timeout: float) -> dict:
    """One run of the entry script; its summary.json plus the corrections it made."""
    t0 = time.monotonic()
    args = [sys.executable, str(ROOT / 'weld_stack.py'), '--scenario',
            str(SCENARIOS / f'{scenario}.yaml'), '--tracking', 'on' if tracking else 'off',
            '--report', str(out), '--timeout', str(timeout)]
    result = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    if result.returncode != 0:
        raise RuntimeError(f'{scenario} (tracking {tracking}) ended with exit '
                           f'{result.returncode}:\n{result.stdout[-3000:]}{result.stderr[-2000:]}')
    summary = json.loads((out / 'summary.json').read_text())
    summary['wall_s'] = round(time.monotonic() - t0, 1)
    lines = (out / 'corrections.jsonl').read_text().splitlines() \
        if (out / 'corrections.jsonl').is_file() else []
    summary['corrections'] = [json.loads(line) for line in lines]
    return summary


def camera_fps(frames: int) -> dict:
    """Frames per second of the live renderer (plates moving, torch along the seam, arc on,
    bead growing) and of the bag renderer, 1280x1024, in this process (one core)."""
    from weld_geometry.arm_model import load_arm
    from weld_kinematics.kinematics import inverse_position
    from weld_sim.cell_scenario import load_scenario
    from weld_sim.live_camera import BeadTrack, LiveCamera, torch_pose_from_joints
    from weld_sim.scene_renderer import render_frame
    from weld_sim.scene_spec import scene_by_name
    arm = load_arm()
    scenario = load_scenario(SCENARIOS / f'{HEADLINE}.yaml')
    camera = LiveCamera(scenario)
    seam = scenario.seam_at(0.0, n=frames)
    q = inverse_position(arm, seam + [0.0, 0.0, arm.contact_tip_to_work]).q
    bead = BeadTrack()
    camera.render(0, 0.0, torch_pose_from_joints(arm, q[0]))      # warm-up: the static base
    ramp = scenario.motion.ramp_time
    t0 = time.perf_counter()
    for k in range(frames):
        bead.add(seam[k, :2], True)
        camera.render(k + 1, ramp * k / frames, torch_pose_from_joints(arm, q[k]), arc_on=True,
                      bead=bead)
    live = frames / (time.perf_counter() - t0)
    spec = scene_by_name('oblique')
    render_frame(spec, 0)
    n_bag = max(frames // 4, 5)
    t0 = time.perf_counter()
    for k in range(n_bag):
        render_frame(spec, k + 1)
    bag = n_bag / (time.perf_counter() - t0)
    return {'camera_sim_fps': round(live, 1), 'bag_renderer_fps': round(bag, 1),
            'camera_sim_vs_bag_renderer': round(live / bag, 2),
            'camera_size': [camera.width, camera.height]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--timeout', type=float, default=150.0,
                        help='[s] per weld before the entry script gives up')
    parser.add_argument('--frames', type=int, default=120, help='frames timed for the camera')
    parser.add_argument('--only', default='',
                        help='comma-separated scenarios to run (default: all four)')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(40 + os.getpid() % 40))
    wanted = {s for s in args.only.split(',') if s}
    out_root = pathlib.Path(tempfile.mkdtemp(prefix='bench_tracking_'))
    results: dict[str, dict] = {}
    for scenario, with_baseline in RUNS:
        if wanted and scenario not in wanted:
            continue
        for tracking in ((True, False) if with_baseline else (True,)):
            key = f'{scenario}_{"tracked" if tracking else "untracked"}'
            summary = weld(scenario, tracking, out_root / key, args.timeout)
            results[key] = summary
            tracking_keys = summary.get('tracking', {})
            print(f'{key}: RMS {summary["executed_rms_mm"]} mm, max '
                  f'{summary["executed_max_mm"]} mm, seam moved '
                  f'{summary.get("seam_moved_mm")} mm, corrections '
                  f'{tracking_keys.get("corrections_accepted")}, latency p99 '
                  f'{tracking_keys.get("correction_latency_p99_ms")} ms '
                  f'({summary["wall_s"]} s)', flush=True)
    camera = camera_fps(args.frames)
    print(f'camera: {camera["camera_sim_fps"]} fps live renderer, '
          f'{camera["bag_renderer_fps"]} fps bag renderer', flush=True)

    def get(key: str, field: str, sub: str | None = None):
        summary = results.get(key)
        if summary is None:
            return None
        return summary.get(sub, {}).get(field) if sub else summary.get(field)

    latencies = [c['latency'] for key, s in results.items() if key.endswith('_tracked')
                 for c in s['corrections'] if c['accepted']]
    false_corrections = sum(1 for scenario in STILL
                            for c in (results.get(f'{scenario}_tracked') or {}).get(
                                'corrections', [])
                            if c['accepted'] and abs(c['applied_offset']) > FALSE_CORRECTION_M)
    import numpy as np
    tracked = get(f'{HEADLINE}_tracked', 'executed_rms_mm')
    untracked = get(f'{HEADLINE}_untracked', 'executed_rms_mm')
    floor = get(f'{HEADLINE}_tracked', 'quantization_floor_rms_mm')
    out = {
        'bench': 'tracking',
        'tracked_rms_mm': tracked,
        'tracked_max_mm': get(f'{HEADLINE}_tracked', 'executed_max_mm'),
        'untracked_rms_mm': untracked,
        'untracked_max_mm': get(f'{HEADLINE}_untracked', 'executed_max_mm'),
        'untracked_vs_tracked': round(untracked / tracked, 2) if tracked and untracked else None,
        'quantization_floor_rms_mm': floor,
        'tracked_rms_vs_floor': round(tracked / floor, 3) if tracked and floor else None,
        'first_plan_rms_mm': get(f'{HEADLINE}_tracked', 'first_plan_rms_mm', 'tracking'),
        'correction_latency_p50_ms': (round(float(np.percentile(latencies, 50)) * 1e3, 2)
                                      if latencies else None),
        'correction_latency_p99_ms': (round(float(np.percentile(latencies, 99)) * 1e3, 2)
                                      if latencies else None),
        'corrections': len(latencies),
        **camera,
        'flash_frames_rejected': get('flash_heavy_tracked', 'flash_frames_rejected', 'tracking'),
        'false_corrections': false_corrections,
        'still_tracked_rms_mm': get('still_tracked', 'executed_rms_mm'),
        'still_untracked_rms_mm': get('still_untracked', 'executed_rms_mm'),
        'drift_1mm_tracked_rms_mm': get('drift_1mm_tracked', 'executed_rms_mm'),
        'drift_1mm_untracked_rms_mm': get('drift_1mm_untracked', 'executed_rms_mm'),
        'flash_heavy_tracked_rms_mm': get('flash_heavy_tracked', 'executed_rms_mm'),
        'seam_moved_mm': get(f'{HEADLINE}_tracked', 'seam_moved_mm'),
        'reports': str(out_root),
    }
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
