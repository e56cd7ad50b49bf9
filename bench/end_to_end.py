#!/usr/bin/env python3
"""End-to-end benchmark over DDS between processes.

1. Latency: the bag player (restamping each 1280x1024 frame at publication), seam_detector,
   anfis_ik and trajectory_planner run as separate processes; this program measures, for each
   WeldTrajectory, now minus its header stamp (the stamp of the camera frame it came from), over
   many frames. Baseline in the same run: the age of the camera image itself on arrival in
   this process (the DDS transport of a frame alone).
2. Executed-path error: the whole demo (weld_stack.py) on the same bag, read from its report.
3. Discovery, as a run starts: a subscriber and six idle participants start together, the bag
   player 1 s later; seconds from the player's start to the subscriber's first frame, with the
   stack's Fast DDS profiles (weld_supervisor.graph.fastdds_profile_env) and, alternating in
   the same run as the baseline, with Fast DDS's defaults.

Last line: one JSON object with latency_p50_ms, latency_p99_ms, executed_rms_mm,
executed_max_mm, quantization_floor_rms_mm, discovery_first_frame_p50_s and more.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from weld_supervisor.graph import USER_PROFILE_ENVS, build_graph, fastdds_profile_env
from weld_supervisor.options import StackOptions
from weld_supervisor.processes import NodeProcess, node_command

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_BAG = ROOT / 'bags' / 'oblique.mcap'     # the demo's bag (weld_stack.py's default)


def measure_latency(bag: pathlib.Path, frames: int, timeout: float, rate: float) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import CompressedImage
    from weld_msgs import qos
    from weld_msgs.cdr import header_stamp
    from weld_msgs.msg import WeldTrajectory

    options = StackOptions(bag=bag, only=['bag_player', 'seam_detector', 'anfis_ik',
                                          'trajectory_planner'])
    run_dir = pathlib.Path(tempfile.mkdtemp(prefix='bench_e2e_'))
    graph = build_graph(options, run_dir)
    for spec, overrides in graph:
        if spec.name == 'trajectory_planner':
            # One trajectory per camera frame, even when the seam has not moved.
            overrides['publish_unchanged'] = 'true'
        if spec.name == 'bag_player':
            spec.args += ['--rate', str(rate)]
    children = [NodeProcess(spec, node_command(spec, None, ov), run_dir, cwd=ROOT)
                for spec, ov in graph]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_end_to_end', context=context)
    plan_lat, image_lat = [], []
    lock = threading.Lock()

    def age_ms(sec: int, nanosec: int) -> float:
        now = node.get_clock().now().nanoseconds
        return (now - (sec * 1_000_000_000 + nanosec)) * 1e-6

    # Both taken as raw CDR: the stamp is read without deserialising a 4 MB image or a
    # 0.5 MB trajectory in Python, which would time this program rather than the stack.
    def on_plan(data: bytes):
        with lock:
            plan_lat.append(age_ms(*header_stamp(data)))

    def on_image(data: bytes):
        with lock:
            image_lat.append(age_ms(*header_stamp(data)))

    node.create_subscription(WeldTrajectory, qos.TRAJECTORY, on_plan,
                             rclpy.qos.QoSProfile(depth=50), raw=True)
    node.create_subscription(CompressedImage, qos.IMAGE_COMPRESSED, on_image,
                             qos.qos_for(qos.IMAGE_COMPRESSED), raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    warmup = 10
    try:
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            with lock:
                if len(plan_lat) >= frames + warmup:
                    break
            dead = next((c for c in children if not c.alive()), None)
            if dead is not None:
                raise RuntimeError(f'{dead.spec.name} died:\n{dead.tail()}')
    finally:
        for child in reversed(children):
            child.stop(timeout=5.0)
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    plans = np.array(plan_lat[warmup:])
    images = np.array(image_lat[warmup:])
    if len(plans) < 10:
        raise RuntimeError(f'only {len(plans)} trajectories in {timeout} s')
    return {
        'frames': int(len(plans)),
        'latency_p50_ms': round(float(np.percentile(plans, 50)), 2),
        'latency_p99_ms': round(float(np.percentile(plans, 99)), 2),
        'latency_max_ms': round(float(np.max(plans)), 2),
        'baseline_image_p50_ms': round(float(np.percentile(images, 50)), 2),
        'baseline_image_p99_ms': round(float(np.percentile(images, 99)), 2),
        'ratio_p50_vs_image_transport': round(float(np.percentile(plans, 50)
                                                    / max(np.percentile(images, 50), 1e-3)), 2),
    }


def measure_weld(bag: pathlib.Path) -> dict:
    out = pathlib.Path(tempfile.mkdtemp(prefix='bench_e2e_report_'))
    t0 = time.monotonic()
    result = subprocess.run([sys.executable, str(ROOT / 'weld_stack.py'), '--bag', str(bag),
                             '--report', str(out)], capture_output=True, text=True, cwd=ROOT)
    if result.returncode != 0:
        raise RuntimeError(f'demo failed ({result.returncode}):\n{result.stdout[-2000:]}'
                           f'{result.stderr[-2000:]}')
    summary = json.loads((out / 'summary.json').read_text())
    summary['demo_wall_s'] = round(time.monotonic() - t0, 1)
    return summary


# A participant of measure_discovery: 'first' prints 'ready', then the wall time of its first
# camera_info ('none' after argv[1] s); 'idle' (a node of the stack) spins until stopped.
_PARTICIPANT = """
import sys, time, rclpy
from sensor_msgs.msg import CameraInfo
from weld_msgs.qos import CAMERA_INFO, qos_for
rclpy.init()
node = rclpy.create_node('bench_discovery')
got = []
if sys.argv[2] == 'first':
    node.create_subscription(CameraInfo, CAMERA_INFO, lambda m: got.append(time.time()),
                             qos_for(CAMERA_INFO))
print('ready', flush=True)
deadline = time.monotonic() + float(sys.argv[1])
while not got and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.02)
print(got[0] if got else 'none', flush=True)
"""


def measure_discovery(bag: pathlib.Path, trials: int, others: int = 6, lead: float = 1.0,
                      wait: float = 15.0) -> dict:
    """[s] from the bag player's start to a subscriber's first frame, as in a run: the
    subscriber and `others` idle participants start together, the player lead [s] later.
    trials times with the stack's profiles, as often with Fast DDS's defaults (alternating)."""
    times: dict[str, list[float]] = {'stack': [], 'default': []}
    base = {k: v for k, v in os.environ.items() if k not in USER_PROFILE_ENVS}
    for trial in range(2 * trials):
        mode = ('stack', 'default')[trial % 2]
        node_env, player_env = dict(base), dict(base)
        if mode == 'stack':
            node_env.update(fastdds_profile_env(environ=base))
            player_env.update(fastdds_profile_env(camera=True, environ=base))
        procs = [subprocess.Popen([sys.executable, '-c', _PARTICIPANT, str(wait), role],
                                  env=node_env, stdout=subprocess.PIPE,
                                  stderr=subprocess.DEVNULL, text=True)
                 for role in ['first'] + ['idle'] * others]
        sub = procs[0]
        try:
            if sub.stdout.readline().strip() != 'ready':
                raise RuntimeError('the discovery subscriber did not start')
            time.sleep(lead)
            start = time.time()
            procs.append(subprocess.Popen(
                [sys.executable, '-m', 'weld_bags.bag_player', str(bag), '--loop'],
                env=player_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            first = sub.stdout.readline().strip()
        finally:
            for proc in procs:
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
            for proc in procs:
                try:
                    proc.wait(10.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        times[mode].append(float(first) - start if first not in ('none', '') else wait)
        print(f'  discovery {trial + 1}/{2 * trials} ({mode}): {times[mode][-1]:.2f} s',
              flush=True)
    out = {}
    for mode, key in (('stack', 'discovery_first_frame'),
                      ('default', 'baseline_default_discovery_first_frame')):
        t = np.array(times[mode])
        out[f'{key}_p50_s'] = round(float(np.median(t)), 2)
        out[f'{key}_max_s'] = round(float(np.max(t)), 2)
        out[f'{key}_over_1_5_s'] = int(np.sum(t > 1.5))
    out['discovery_trials'] = trials
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bag', type=pathlib.Path, default=DEFAULT_BAG)
    parser.add_argument('--frames', type=int, default=300,
                        help='trajectories to time after a warm-up of 10')
    parser.add_argument('--timeout', type=float, default=60.0, help='[s] for the latency part')
    parser.add_argument('--rate', type=float, default=6.0,
                        help='bag replay rate for the latency part (the 5 fps bags x 6 = the '
                             "paper's 30 fps camera)")
    parser.add_argument('--discovery-trials', type=int, default=10,
                        help='player starts timed with the stack\'s Fast DDS profiles, and as '
                             'many with the defaults (0: skip)')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(40 + os.getpid() % 40))
    latency = measure_latency(args.bag, args.frames, args.timeout, args.rate)
    print(f'latency camera frame -> WeldTrajectory: p50 {latency["latency_p50_ms"]} ms, '
          f'p99 {latency["latency_p99_ms"]} ms over {latency["frames"]} frames '
          f'(image transport alone p50 {latency["baseline_image_p50_ms"]} ms)', flush=True)
    weld = measure_weld(args.bag)
    print(f'executed: RMS {weld["executed_rms_mm"]} mm, max {weld["executed_max_mm"]} mm, '
          f'servo floor {weld["quantization_floor_rms_mm"]} mm', flush=True)
    discovery = measure_discovery(args.bag, args.discovery_trials) \
        if args.discovery_trials > 0 else {}
    if discovery:
        print(f'first frame after the player starts: p50 '
              f'{discovery["discovery_first_frame_p50_s"]} s, max '
              f'{discovery["discovery_first_frame_max_s"]} s with the stack\'s profiles; '
              f'p50 {discovery["baseline_default_discovery_first_frame_p50_s"]} s, max '
              f'{discovery["baseline_default_discovery_first_frame_max_s"]} s with Fast DDS\'s '
              'defaults', flush=True)
    floor = weld['quantization_floor_rms_mm']
    out = {
        'bench': 'end_to_end', 'bag': args.bag.name, **latency,
        'executed_rms_mm': weld['executed_rms_mm'], 'executed_max_mm': weld['executed_max_mm'],
        'quantization_floor_rms_mm': floor,
        'executed_rms_vs_floor': round(weld['executed_rms_mm'] / floor, 3) if floor else None,
        'detection_rms_mm': weld['detection_rms_mm'],
        'achieved_travel_speed_mm_s': weld['achieved_travel_speed_mm_s'],
        'planned_travel_speed_mm_s': weld['planned_travel_speed_mm_s'],
        'demo_wall_s': weld['demo_wall_s'], **discovery,
    }
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
