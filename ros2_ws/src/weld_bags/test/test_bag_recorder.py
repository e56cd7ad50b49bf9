"""bag_recorder: records a live graph into a rosbag2-layout bag; Ctrl-C / SIGTERM finish the
file, SIGKILL leaves it readable up to the last flushed chunk; TopicRecorder in-process."""

import importlib.util
import pathlib
import signal
import subprocess
import sys

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

import weld_bags as rb
from weld_bags.bag_recorder import TopicRecorder, subscription_qos

ROOT = pathlib.Path(__file__).resolve().parents[4]
CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'bag_recorder.yaml'
_spec = importlib.util.spec_from_file_location(
    'weld_msgs_samples', ROOT / 'ros2_ws' / 'src' / 'weld_msgs' / 'test' / 'sample_messages.py')
samples = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(samples)

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def test_subscription_qos_connects_to_every_publisher():
    reliable_latched = rb.RecordedQos(reliability=1, durability=1)
    best_effort = rb.RecordedQos(reliability=2, durability=2)
    q = subscription_qos([reliable_latched, reliable_latched])
    assert q.reliability == ReliabilityPolicy.RELIABLE
    assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL
    q = subscription_qos([reliable_latched, best_effort])
    assert q.reliability == ReliabilityPolicy.BEST_EFFORT
    assert q.durability == DurabilityPolicy.VOLATILE


def _wait_subscribed(ctx, topics, recorder, timeout=30.0):
    ok = ctx.spin_until(lambda: all(ctx.node.count_subscribers(t) > 0 for t in topics)
                        or not recorder.alive(), timeout)
    assert ok and recorder.alive(), recorder.output()


def _count_readable(path):
    try:
        return sum(1 for _ in rb.BagReader(path).messages())
    except rb.BagError:
        return 0


@pytest.mark.e2e
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_records_a_live_graph_and_finishes_the_file_on_a_signal(
        spawn, ros_context, tmp_path, sig):
    from weld_msgs.msg import SeamPath
    from weld_msgs.qos import LATCHED, SEAM_PATH
    out = tmp_path / 'rec.mcap'
    node = ros_context.node
    chatter = node.create_publisher(String, '/chatter', RELIABLE)
    seam_pub = node.create_publisher(SeamPath, SEAM_PATH, LATCHED)
    seam = samples.seam_path()
    seam_pub.publish(seam)                          # before the recorder: latched, still got
    recorder = spawn('node:weld_bags/bag_recorder', '-o', out, '--topics', '/chatter',
                     SEAM_PATH, '--flush-interval', '0.2')
    _wait_subscribed(ros_context, ['/chatter', SEAM_PATH], recorder)
    for i in range(20):
        chatter.publish(String(data=f'n{i}'))
        ros_context.spin_until(lambda: False, 0.01)
    # the file is already readable while recording (flushed every 0.2 s)
    ros_context.spin_until(lambda: _count_readable(out) >= 21 or not recorder.alive(), 30.0)
    assert recorder.stop(sig) == 0, recorder.output()
    reader = rb.BagReader(out)
    assert reader.complete, 'the summary and footer were not written'
    got = list(reader.read_messages())
    assert [m.data for t, m in got if t.topic == '/chatter'] == [f'n{i}' for i in range(20)]
    seams = [m for t, m in got if t.topic == SEAM_PATH]
    assert len(seams) == 1 and seams[0].points == seam.points
    assert seams[0].header == seam.header
    info = reader.topics[SEAM_PATH]
    assert info.type == 'weld_msgs/msg/SeamPath' and info.type_description_hash
    assert info.offered_qos_profiles[0].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert reader.topics['/chatter'].offered_qos_profiles[0].reliability == 1
    logs = [t.log_time_ns for t, _ in got]
    assert logs == sorted(logs) and logs[0] > 1_700_000_000 * 10**9     # receive times
    assert reader.metadata['version'] == 9 and reader.metadata['message_count'] == 21
    assert 'closed' in recorder.output()


@pytest.mark.e2e
def test_killed_recorder_leaves_a_file_readable_to_its_last_chunk(spawn, ros_context, tmp_path):
    out = tmp_path / 'killed.mcap'
    chatter = ros_context.node.create_publisher(String, '/chatter', RELIABLE)
    recorder = spawn('node:weld_bags/bag_recorder', '-o', out, '--topics', '/chatter',
                     '--flush-interval', '0.2')
    _wait_subscribed(ros_context, ['/chatter'], recorder)
    for i in range(10):
        chatter.publish(String(data=f'k{i}'))
        ros_context.spin_until(lambda: False, 0.01)
    ros_context.spin_until(lambda: _count_readable(out) >= 10 or not recorder.alive(), 30.0)
    recorder.stop(signal.SIGKILL)
    reader = rb.BagReader(out)
    assert not reader.complete
    assert [m.data for _, m in reader.read_messages()] == [f'k{i}' for i in range(10)]
    assert 'truncated' in reader.stop_reason


def test_topic_recorder_in_process(ros_context, tmp_path):
    """The class an entry script uses: record from its own node."""
    node = ros_context.node
    pub = node.create_publisher(String, '/inproc', RELIABLE)
    rec = TopicRecorder(node, tmp_path / 'sub' / 'inproc', topics=['/inproc'],
                        flush_interval=0.5)
    assert rec.path.name == 'inproc.mcap' and rec.path.parent.is_dir()
    rec.poll()
    assert rec.recorded_topics == ['/inproc']
    ros_context.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
    for i in range(5):
        pub.publish(String(data=str(i)))
    ros_context.spin_until(lambda: rec.counts['/inproc'] >= 5, 10.0)
    rec.close()
    got = [m.data for _, m in rb.BagReader(rec.path).read_messages()]
    assert got == ['0', '1', '2', '3', '4']
    with pytest.raises(rb.BagError, match='nothing to record'):
        TopicRecorder(node, tmp_path / 'none.mcap')


def test_declared_defaults_match_config_file(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from weld_bags.bag_recorder import BagRecorder
    from weld_bags.node_parameters import BAG_RECORDER
    from weld_node.parameters import config_file_problems
    rec = BagRecorder(context=ros_context.context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'd.mcap')),
        Parameter('topics', value=['/x'])])
    try:
        assert config_file_problems(BAG_RECORDER, CONFIG) == []
        for name, spec in BAG_RECORDER.items():
            if name not in ('output', 'topics'):
                assert rec.get_parameter(name).value == spec.default, name
        assert rec.describe_parameter('output').read_only
        assert '[s]' in rec.describe_parameter('flush_interval').description
    finally:
        rec.close()
        rec.destroy_node()


def test_cli_errors_and_help(tmp_path):
    exe = ROOT / 'ros2_ws' / 'install' / 'weld_bags' / 'lib' / 'weld_bags' / \
        'bag_recorder'
    run = subprocess.run([sys.executable, exe, '-o', tmp_path / 'x.mcap'], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 2 and 'one of the arguments --topics -a/--all' in run.stderr
    run = subprocess.run([sys.executable, exe, '--help'], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0 and 'SIGTERM' in run.stdout
