"""bag_player: playback over DDS (timing, QoS, remap, topic selection, restamp, decompress,
/clock), bad bags, and the bundled bags in bags/ (content, size, bit-for-bit regeneration)."""

import pathlib
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from weld_msgs.cdr import header_stamp_ns, restamp

from weld_sim import make_bags
import weld_bags as rb
from weld_sim import scene_renderer as sr

ROOT = pathlib.Path(__file__).resolve().parents[4]
BAGS = ROOT / 'bags'
CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'bag_player.yaml'
T0 = 1_765_700_000 * 10**9


def _jpeg_msg(k):
    from sensor_msgs.msg import CompressedImage
    from builtin_interfaces.msg import Time
    img = np.full((48, 64, 3), 40 * k, np.uint8)
    ok, enc = cv2.imencode('.jpg', img)
    msg = CompressedImage(format='jpeg', data=enc.tobytes())
    msg.header.stamp = Time(sec=T0 // 10**9 + k, nanosec=0)
    msg.header.frame_id = 'camera_optical_frame'
    return msg


def _test_bag(path):
    """10 /chatter strings 0.1 s apart (reliable, transient local as offered), 3 JPEG images
    and 3 ground-truth seams, and a topic of a type that is not installed."""
    from std_msgs.msg import String
    from weld_msgs.qos import GROUND_TRUTH_SEAM, IMAGE_COMPRESSED, qos_for
    sample = sr.ground_truth_msg(sr.RenderedFrame(
        image=None, seam_px=np.array([[1.0, 2.0], [3.0, 4.0]]),
        seam_base=np.array([[0.2, 0.0, 0.0], [0.3, 0.0, 0.0]]), gap_m=1e-3, gap_px=5.0,
        has_seam=True, joint_type=1, orientation=1, frame_index=0, time_s=0.0, flash=False,
        scene='test'), 0.0)
    with rb.BagWriter(path) as w:
        w.add_topic('/chatter', 'std_msgs/msg/String', [rb.RecordedQos(reliability=1,
                                                                       durability=1)])
        w.add_topic(IMAGE_COMPRESSED, 'sensor_msgs/msg/CompressedImage',
                    [rb.RecordedQos.from_profile(qos_for(IMAGE_COMPRESSED), True)])
        w.add_topic(GROUND_TRUTH_SEAM, 'weld_msgs/msg/SeamPath')
        w.add_topic('/alien', 'alien_msgs/msg/Probe', definition='float64 x\n', type_hash='')
        for i in range(10):
            t = T0 + i * 100_000_000
            w.write_message('/chatter', String(data=f'msg {i}'), t)
            w.write('/alien', bytes(12), t)
            if i % 3 == 0:
                k = i // 3
                w.write_message(IMAGE_COMPRESSED, _jpeg_msg(k), t)
                sample.header.stamp = _jpeg_msg(k).header.stamp
                w.write_message(GROUND_TRUTH_SEAM, sample, t)
    return path


def _collect(ctx, topic, msg_type, qos):
    """Subscribe in the test's context; return (messages, arrival times, subscription)."""
    got = []
    stamps = []
    sub = ctx.node.create_subscription(
        msg_type, topic, lambda m: (got.append(m), stamps.append(time.monotonic())), qos)
    return got, stamps, sub


# ---- pure helpers

def test_remaps_restamp_and_header_detection():
    from sensor_msgs.msg import Image
    from std_msgs.msg import Bool
    from rclpy.serialization import deserialize_message, serialize_message
    assert rb.parse_remaps(['/a:=/b', '/c/d:=/e']) == {'/a': '/b', '/c/d': '/e'}
    with pytest.raises(rb.BagError, match="remap 'a:=/b'"):
        rb.parse_remaps(['a:=/b'])
    with pytest.raises(rb.BagError, match="remap '/a=/b'"):
        rb.parse_remaps(['/a=/b'])
    assert rb.starts_with_header(Image) and not rb.starts_with_header(Bool)
    img = Image(height=1, width=2, encoding='mono8', step=2, data=b'\x01\x02')
    img.header.stamp.sec, img.header.stamp.nanosec = 7, 8
    data = serialize_message(img)
    assert header_stamp_ns(data) == 7_000_000_008            # what the player restamps with
    out = deserialize_message(restamp(data, 1_765_700_123_456_789_012), Image)
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == (1_765_700_123, 456_789_012)
    assert bytes(out.data) == b'\x01\x02' and out.width == 2


def test_declared_defaults_match_config_file(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from weld_bags.bag_player import BagPlayer
    from weld_bags.node_parameters import BAG_PLAYER
    from weld_node.parameters import config_file_problems
    bag = _test_bag(tmp_path / 'p.mcap')
    player = BagPlayer(context=ros_context.context, parameter_overrides=[
        Parameter('bag', value=str(bag)), Parameter('delay', value=100.0)])
    try:
        assert config_file_problems(BAG_PLAYER, CONFIG) == []
        for name, spec in BAG_PLAYER.items():
            if name not in ('bag', 'delay') and spec.type is not list:   # arrays: unset
                assert player.get_parameter(name).value == spec.default, name
        desc = player.describe_parameter('rate')
        assert '[1]' in desc.description and desc.floating_point_range[0].from_value > 0
        assert player.describe_parameter('bag').read_only
    finally:
        player.stop()
        player.destroy_node()


# ---- over DDS

@pytest.mark.e2e
def test_plays_with_recorded_timing_qos_and_remap(spawn, ros_context, tmp_path):
    from std_msgs.msg import String
    bag = _test_bag(tmp_path / 'play.mcap')
    got, stamps, _ = _collect(ros_context, '/talk', String,
                              QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL))
    # --delay: discovery's time before the first message; beside two busy loops on 2 cores
    # 1.5 s was once too short (the player published to nobody and ended)
    player = spawn('node:weld_bags/bag_player', bag, '--remap', '/chatter:=/talk',
                   '--rate', '2.0', '--delay', '5.0')
    ros_context.spin_until(lambda: len(got) >= 10 or not player.alive(), timeout=40.0)
    assert [m.data for m in got] == [f'msg {i}' for i in range(10)], player.output()
    # 0.9 s of bag at rate 2 cannot arrive faster than 0.45 s (load only slows it down)
    assert stamps[-1] - stamps[0] >= 0.4
    infos = ros_context.node.get_publishers_info_by_topic('/talk')
    assert infos and infos[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert infos[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
    ros_context.spin_until(lambda: not player.alive(), timeout=30.0)
    assert player.stop() == 0
    out = player.output()
    assert out.count('skipping /alien') == 1 and 'alien_msgs/msg/Probe' in out
    assert 'done: published' in out


@pytest.mark.e2e
def test_restamp_decompress_topic_selection_and_clock(spawn, ros_context, tmp_path):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image
    from weld_msgs.msg import SeamPath
    from weld_msgs.qos import GROUND_TRUTH_SEAM, IMAGE_RAW, qos_for
    bag = _test_bag(tmp_path / 'restamp.mcap')
    images, _, _ = _collect(ros_context, IMAGE_RAW, Image, qos_for(IMAGE_RAW))
    seams, _, _ = _collect(ros_context, GROUND_TRUTH_SEAM, SeamPath,
                           qos_for(GROUND_TRUTH_SEAM))
    clocks, _, _ = _collect(ros_context, '/clock', Clock,
                            QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    player = spawn('node:weld_bags/bag_player', bag, '--topics',
                   '/camera/image_raw/compressed', '/ground_truth/seam', '--restamp',
                   '--decompress', '--clock', '50', '--loop', '--delay', '1.0')
    ok = ros_context.spin_until(lambda: (len(images) >= 2 and seams and clocks)
                                or not player.alive(), timeout=40.0)
    ok = ok and player.alive()
    assert ok, player.output()
    now_ns = ros_context.node.get_clock().now().nanoseconds
    image = images[-1]
    assert (image.width, image.height, image.encoding) == (64, 48, 'bgr8')
    stamp = image.header.stamp.sec * 10**9 + image.header.stamp.nanosec
    assert abs(stamp - now_ns) < 60 * 10**9            # restamped: now, not 2025-12-14
    assert stamp > T0 + 10**9 * 3600
    seam_stamp = seams[-1].header.stamp.sec * 10**9 + seams[-1].header.stamp.nanosec
    assert abs(seam_stamp - now_ns) < 60 * 10**9 and seams[-1].found
    clock_ns = clocks[-1].clock.sec * 10**9 + clocks[-1].clock.nanosec
    assert T0 <= clock_ns <= T0 + 2 * 10**9                 # bag time, not wall time
    assert not ros_context.node.get_publishers_info_by_topic('/chatter')   # not selected
    assert player.alive()                                   # --loop keeps it going


@pytest.mark.e2e
def test_truncated_bag_plays_what_is_intact(spawn, ros_context, tmp_path):
    full = _test_bag(tmp_path / 'full.mcap')
    with rb.BagWriter(tmp_path / 'big.mcap', chunk_size=200) as w:
        from std_msgs.msg import String
        w.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(30):
            w.write_message('/chatter', String(data=f'{i:03d}' + 'y' * 300), T0 + i * 10**7)
    data = (tmp_path / 'big.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    assert full.exists()
    player = spawn('node:weld_bags/bag_player', cut)
    ros_context.spin_until(lambda: not player.alive(), timeout=30.0)
    assert player.stop() == 0
    out = player.output()
    assert 'bag ended early' in out and 'stopped at byte' in out and 'truncated' in out


def test_bad_paths_and_help():
    exe = ROOT / 'ros2_ws' / 'install' / 'weld_bags' / 'lib' / 'weld_bags' / \
        'bag_player'
    text = ROOT / 'README.md'
    run = subprocess.run([sys.executable, exe, text], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 2 and 'is not an MCAP file' in run.stderr
    run = subprocess.run([sys.executable, exe, '/no/such.mcap'], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 2 and 'cannot open bag /no/such.mcap' in run.stderr
    run = subprocess.run([sys.executable, exe, '--help'], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0 and '--restamp' in run.stdout and '--start-offset' in run.stdout
    run = subprocess.run([sys.executable, exe, text, '--remap', 'x'], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 2 and "remap 'x'" in run.stderr
    bag = BAGS / 'horizontal.mcap'
    run = subprocess.run([sys.executable, exe, bag, '--rate', '5000'], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 2 and 'rate = 5000.0: out of range 0.01..1000.0' in run.stderr


def test_start_offset_skips_the_beginning(ros_context, tmp_path):
    """In-process: the node's schedule with start_offset drops what lies before it."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from weld_bags.bag_player import BagPlayer
    bag = _test_bag(tmp_path / 'offset.mcap')
    got, _, _ = _collect(ros_context, '/chatter', String,
                         QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
    player = BagPlayer(context=ros_context.context, parameter_overrides=[
        Parameter('bag', value=str(bag)), Parameter('start_offset', value=0.55),
        Parameter('rate', value=5.0), Parameter('topics', value=['/chatter'])])
    ros_context.executor.add_node(player)
    try:
        ros_context.spin_until(lambda: player.finished.is_set() and len(got) >= 4, 30.0)
        assert [m.data for m in got] == ['msg 6', 'msg 7', 'msg 8', 'msg 9']
    finally:
        player.stop()
        ros_context.executor.remove_node(player)
        player.destroy_node()


# ---- the bundled bags

def test_bundled_bags_are_complete_and_small_enough():
    from rclpy.serialization import deserialize_message
    from weld_msgs.msg import SeamPath
    plans = make_bags.bag_plans()
    assert len(plans) >= 7
    total = 0
    for plan in plans:
        path = BAGS / f'{plan.name}.mcap'
        assert path.exists(), f'{path} missing: run make bags'
        total += path.stat().st_size
        reader = rb.BagReader(path)
        assert reader.complete and reader.profile == 'ros2' and reader.metadata_version == 9
        topics = reader.topics
        assert set(topics) == {plan.image_topic, '/camera/camera_info', '/ground_truth/seam'}
        assert all(t.message_count == plan.frames for t in topics.values())
        assert topics[plan.image_topic].offered_qos_profiles[0].reliability == 2
        assert topics['/ground_truth/seam'].offered_qos_profiles[0].durability == 1
        duration = (reader.end_ns - reader.start_ns) / 1e9
        assert duration == pytest.approx((plan.frames - 1) / plan.scene.fps)
        first = next(reader.messages(['/ground_truth/seam']))
        seam = deserialize_message(first.data, SeamPath)
        truth = sr.scene_ground_truth(plan.scene)
        assert seam.found == truth.has_seam and seam.header.frame_id == 'base_link'
        points = np.array([[p.x, p.y, p.z] for p in seam.points]).reshape(-1, 3)
        assert np.array_equal(points, truth.seam_base)
    assert total <= 40e6, f'bags/ holds {total / 1e6:.1f} MB, more than 40 MB'


def test_a_bundled_image_decodes_to_the_camera_size():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CompressedImage
    from weld_perception.image_conversion import compressed_to_array
    reader = rb.BagReader(BAGS / 'noisy_flash.mcap')
    m = next(reader.messages(['/camera/image_raw/compressed']))
    msg = deserialize_message(m.data, CompressedImage)
    assert msg.format == 'jpeg' and compressed_to_array(msg).shape == (1024, 1280, 3)


@pytest.mark.parametrize('name', ['empty_table', 'horizontal_raw'])
def test_make_bags_regenerates_the_committed_bag_bit_for_bit(tmp_path, name):
    plan = next(p for p in make_bags.bag_plans() if p.name == name)
    path = make_bags.write_bag(plan, tmp_path)
    assert path.read_bytes() == (BAGS / f'{name}.mcap').read_bytes(), \
        f'{name}: make bags output differs from bags/{name}.mcap'


def test_make_bags_command_line(capsys):
    assert make_bags.main(['--list']) == 0
    listed = capsys.readouterr().out
    assert all(p.name in listed for p in make_bags.bag_plans())
    with pytest.raises(SystemExit) as exc:
        make_bags.main(['--only', 'nope'])
    assert exc.value.code == 2 and "unknown bag(s) ['nope']" in capsys.readouterr().err


def test_a_topic_not_stored_as_cdr_or_of_a_changed_type_is_refused(ros_context, tmp_path):
    """JSON (or any non-CDR) messages, or messages of a type whose definition changed since
    recording, would go out as bytes no ROS subscriber reads right."""
    from rclpy.parameter import Parameter
    from weld_bags.bag_player import BagPlayer
    path = tmp_path / 'json.mcap'
    with rb.BagWriter(path) as w:
        w.add_topic('/chatter', 'std_msgs/msg/String', serialization_format='json')
        w.write('/chatter', b'{"data": "hello"}', T0)
    with pytest.raises(rb.BagError, match='nothing to play'):
        BagPlayer(context=ros_context.context, parameter_overrides=[
            Parameter('bag', value=str(path)), Parameter('delay', value=100.0)])
    mixed = _test_bag(tmp_path / 'mixed.mcap')
    with rb.BagWriter(tmp_path / 'both.mcap') as w:
        w.add_topic('/json', 'std_msgs/msg/String', serialization_format='json')
        w.write('/json', b'{"data": "x"}', T0)
        for m in rb.BagReader(mixed).messages(['/chatter']):
            w.add_topic('/chatter', 'std_msgs/msg/String')
            w.write('/chatter', m.data, m.log_time_ns)
        # a type whose definition changed since recording (its hash differs from the installed)
        w.add_topic('/old', 'std_msgs/msg/String', type_hash='RIHS01_' + '0' * 64)
        w.write('/old', bytes(12), T0)
    player = BagPlayer(context=ros_context.context, parameter_overrides=[
        Parameter('bag', value=str(tmp_path / 'both.mcap')), Parameter('delay', value=100.0)])
    try:
        assert player._topic_pubs['/json'] is None and player._topic_pubs['/chatter']
        assert player._topic_pubs['/old'] is None
    finally:
        player.stop()
        player.destroy_node()
