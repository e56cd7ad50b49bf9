"""Bag throughput: write a 1.3 MP raw-image bag, read it back, replay it over DDS.

    make bench NAME=bag_replay        (or tools/env.sh python bench/bag_replay.py [--frames N])

Steps, all on real-sized data (1280 x 1024 bgr8 sensor_msgs/Image, 3.9 MB a frame, plus
camera_info and ground truth per frame, recorded at the paper's 30 fps):

1. write: BagWriter.write_message (serialize, zero padding, chunk) of N frames, no chunk
   compression (rosbag2's default) and with zstd -> write_fps, write_fps_zstd
2. baseline: reading the file's bytes from disk (page cache) -> file_read_fps
3. read + deserialize: BagReader.read_messages into sensor_msgs/Image -> read_fps
4. replay over DDS: the bag_player node (rate 1000, i.e. as fast as it goes) reads the bag
   and publishes the recorded CDR bytes -> replay_fps = frames published per second,
   realtime_factor = replay_fps / 30 fps; a subscriber in another process takes and
   deserializes them into sensor_msgs/Image -> delivered_fps and replay_delivered.

The image topic is best effort (weld_msgs.qos), as a camera's is, so frames the subscriber
cannot take in time are dropped; ``replay_delivered`` says how many arrived. The baseline of
the ratios is real time (30 fps) and, for reading, the raw file read in the same run.
The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import tempfile
import time

RECORDED_FPS = 30.0


def _frames(n_distinct: int = 3):
    from sensor_msgs.msg import Image
    from weld_sim import scene_renderer as sr
    from weld_perception.image_conversion import fill_image_msg
    spec = sr.scene_by_name('horizontal')
    out = []
    for k in range(n_distinct):
        frame = sr.render_frame(spec, k)
        out.append((fill_image_msg(Image(), frame.image, 'bgr8'), frame))
    return out


def write_bag(path: pathlib.Path, n: int, compression: str, frames) -> float:
    """Write n frames; return the seconds it took."""
    from builtin_interfaces.msg import Time
    from weld_msgs.qos import CAMERA_INFO, GROUND_TRUTH_SEAM, IMAGE_RAW, qos_for
    from weld_sim import make_bags, scene_renderer as sr
    from weld_perception.camera_model import load_camera_model
    from weld_bags import BagWriter, RecordedQos
    camera = load_camera_model()
    t0 = time.perf_counter()
    with BagWriter(path, compression=compression, ros_distro='jazzy') as bag:
        for topic, type_name in ((IMAGE_RAW, 'sensor_msgs/msg/Image'),
                                 (CAMERA_INFO, 'sensor_msgs/msg/CameraInfo'),
                                 (GROUND_TRUTH_SEAM, 'weld_msgs/msg/SeamPath')):
            bag.add_topic(topic, type_name, [RecordedQos.from_profile(qos_for(topic), True)])
        for k in range(n):
            stamp = make_bags.T0_NS + round(k * 1e9 / RECORDED_FPS)
            image, frame = frames[k % len(frames)]
            image.header.stamp = Time(sec=stamp // 10**9, nanosec=stamp % 10**9)
            image.header.frame_id = 'camera_optical_frame'
            bag.write_message(IMAGE_RAW, image, stamp + make_bags.LOG_DELAY_NS)
            bag.write_message(CAMERA_INFO, make_bags.camera_info_msg(camera, stamp),
                              stamp + make_bags.LOG_DELAY_NS)
            bag.write_message(GROUND_TRUTH_SEAM, sr.ground_truth_msg(frame, image.header.stamp),
                              stamp + make_bags.LOG_DELAY_NS)
    return time.perf_counter() - t0


def file_read_seconds(path: pathlib.Path) -> float:
    t0 = time.perf_counter()
    with open(path, 'rb') as f:
        while f.read(8 << 20):
            pass
    return time.perf_counter() - t0


def read_seconds(path: pathlib.Path) -> tuple[float, int]:
    from weld_msgs.qos import IMAGE_RAW
    from weld_bags import BagReader
    t0 = time.perf_counter()
    n = 0
    for _, msg in BagReader(path).read_messages([IMAGE_RAW]):
        n += int(msg.width == 1280)
    return time.perf_counter() - t0, n


SUBSCRIBER = r"""
import json, sys, time
import rclpy
from sensor_msgs.msg import Image
from weld_msgs.qos import IMAGE_RAW, qos_for
n = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node('bench_replay_subscriber')
arrivals = []
node.create_subscription(Image, IMAGE_RAW,
                         lambda m: arrivals.append((time.monotonic(), m.width)),
                         qos_for(IMAGE_RAW))
print('ready', flush=True)
last = time.monotonic()
deadline = last + 120.0
while len(arrivals) < n and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
    if arrivals and time.monotonic() - arrivals[-1][0] > 3.0:
        break
print(json.dumps({'count': len(arrivals), 'last': arrivals[-1][0] if arrivals else None,
                  'widths_ok': all(w == 1280 for _, w in arrivals)}), flush=True)
"""


def replay(path: pathlib.Path, n: int, rate: float) -> tuple[float, int, float]:
    """Play at rate (x real time): (seconds from the first publish to the last arrival,
    frames received by another process, seconds the player took to publish them)."""
    import subprocess
    import sys
    import rclpy
    from rclpy.parameter import Parameter
    from weld_msgs.qos import IMAGE_RAW
    from weld_bags.bag_player import BagPlayer
    sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER, str(n)], stdout=subprocess.PIPE,
                           text=True)
    assert sub.stdout.readline().strip() == 'ready'
    from sensor_msgs.msg import Image
    from weld_msgs.qos import qos_for
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    # wait until this process's DDS participant has discovered the subscriber (on a loaded
    # machine that can take seconds), then give the player's own publisher a moment
    probe_node = rclpy.create_node('bench_replay_probe', context=ctx)
    probe = probe_node.create_publisher(Image, IMAGE_RAW, qos_for(IMAGE_RAW))
    deadline = time.monotonic() + 60.0
    while probe.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    probe_node.destroy_node()
    delay = 1.0
    player = BagPlayer(context=ctx, parameter_overrides=[
        Parameter('bag', value=str(path)), Parameter('rate', value=rate),
        Parameter('topics', value=[IMAGE_RAW]), Parameter('delay', value=delay)])
    started = time.monotonic() + delay
    player.finished.wait(timeout=600)
    publish_s = time.monotonic() - started
    out, _ = sub.communicate(timeout=180)
    player.stop()
    player.destroy_node()
    ctx.try_shutdown()
    stats = json.loads(out.strip().splitlines()[-1])
    if not stats['count'] or not stats['widths_ok']:
        return float('nan'), 0, publish_s
    return stats['last'] - started, int(stats['count']), publish_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--frames', type=int, default=60, help='frames to write and replay')
    args = parser.parse_args()
    # keep the replay to this machine and away from other runs' camera topics
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    n = args.frames
    frames = _frames()
    with tempfile.TemporaryDirectory(prefix='bag_replay_') as tmp:
        raw = pathlib.Path(tmp) / 'raw.mcap'
        zstd = pathlib.Path(tmp) / 'zstd.mcap'
        write_s = write_bag(raw, n, 'none', frames)
        write_zstd_s = write_bag(zstd, max(10, n // 4), 'zstd', frames)
        size = raw.stat().st_size
        file_read_seconds(raw)                            # warm the page cache
        file_s = file_read_seconds(raw)
        read_s, decoded = read_seconds(raw)
        arrive_s, received, publish_s = replay(raw, n, rate=1000.0)
    replay_fps = n / publish_s
    delivered_fps = received / arrive_s if received else 0.0
    result = {
        'frames': n,
        'image': '1280x1024 bgr8 sensor_msgs/Image + CameraInfo + SeamPath per frame',
        'bag_bytes_per_frame': round(size / n),
        'write_fps': round(n / write_s, 1),
        'write_fps_zstd': round(max(10, n // 4) / write_zstd_s, 1),
        'write_mb_per_s': round(size / write_s / 1e6, 1),
        'file_read_fps': round(n / file_s, 1),
        'read_fps': round(decoded / read_s, 1),
        'replay_fps': round(replay_fps, 1),
        'replay_delivered': f'{received}/{n}',
        'delivered_fps': round(delivered_fps, 1),
        'recorded_fps': RECORDED_FPS,
        'realtime_factor': round(replay_fps / RECORDED_FPS, 2),
        'read_realtime_factor': round(decoded / read_s / RECORDED_FPS, 2),
        'replay_mode': 'replay_fps: bag_player node reading the bag and publishing the '
                       'recorded CDR over DDS (default rmw) as fast as it can; delivered_fps: '
                       'what a best-effort Python subscriber in another process took and '
                       'deserialized; read_fps: read + deserialize without DDS',
        'note': 'shared 2-core machine with other jobs running: timings are noisy',
    }
    print(json.dumps(result))


if __name__ == '__main__':
    main()
