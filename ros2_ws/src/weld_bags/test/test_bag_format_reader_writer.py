"""weld_bags format, reader, writer, recovery: rosbag2 layout, round trips, rosbag2-written
fixtures, truncation and corruption, bad input."""

import importlib.util
import pathlib
import shutil

import pytest
from builtin_interfaces.msg import Time
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
from rclpy.serialization import serialize_message

import weld_bags as rb
from weld_bags import bag_recover, message_types

HERE = pathlib.Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location(
    'weld_msgs_samples', HERE.parents[1] / 'weld_msgs' / 'test' / 'sample_messages.py')
samples = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(samples)


def _image(w=4, h=3):
    from sensor_msgs.msg import Image
    return Image(header=samples.header(), height=h, width=w, encoding='bgr8', step=3 * w,
                 data=bytes(range(3 * w * h)))


def _messages_of_every_type():
    """(topic, type, message) for every topic of weld_msgs.qos plus the image variants."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Pose, PoseStamped
    from nav_msgs.msg import Path
    from sensor_msgs.msg import CameraInfo, CompressedImage, JointState
    from std_msgs.msg import Bool
    from weld_msgs.qos import TOPICS
    by_type = {
        'sensor_msgs/msg/Image': _image(),
        'sensor_msgs/msg/CompressedImage': CompressedImage(header=samples.header(),
                                                           format='jpeg', data=b'\xff\xd8xyz'),
        'sensor_msgs/msg/CameraInfo': CameraInfo(header=samples.header(), width=1280,
                                                 height=1024, distortion_model='plumb_bob',
                                                 d=[-0.08, 0.05, 0.0, 0.0, 0.0],
                                                 k=[2500.0, 0, 640, 0, 2500, 512, 0, 0, 1]),
        'weld_msgs/msg/SeamPath': samples.seam_path(),
        'weld_msgs/msg/JointPath': samples.joint_path(),
        'weld_msgs/msg/WeldTrajectory': samples.weld_trajectory(),
        'weld_msgs/msg/TorchState': samples.torch_state(),
        'weld_msgs/msg/ExecutionState': samples.execution_state(),
        'weld_msgs/msg/TrackingCorrection': samples.tracking_correction(),
        'nav_msgs/msg/Path': Path(header=samples.header(),
                                  poses=[PoseStamped(header=samples.header(), pose=Pose())]),
        'sensor_msgs/msg/JointState': JointState(header=samples.header(), name=samples.JOINTS,
                                                 position=[0.1, 0.2, 0.3]),
        'geometry_msgs/msg/PoseStamped': PoseStamped(header=samples.header()),
        'std_msgs/msg/Bool': Bool(data=True),
        'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray(
            header=samples.header(), status=[DiagnosticStatus(
                level=DiagnosticStatus.WARN, name='bus', message='slow',
                values=[KeyValue(key='rate', value='40')])]),
    }
    return [(topic, type_name, by_type[type_name]) for topic, (type_name, _) in TOPICS.items()]


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_round_trip_of_every_type_we_use(tmp_path, compression):
    from weld_msgs.qos import qos_for
    path = tmp_path / 'all.mcap'
    items = _messages_of_every_type()
    with rb.BagWriter(path, compression=compression, chunk_size=2000) as w:
        for topic, type_name, _ in items:
            w.add_topic(topic, type_name, [rb.RecordedQos.from_profile(qos_for(topic), True)])
        for k in range(3):
            for i, (topic, _, msg) in enumerate(items):
                w.write_message(topic, msg, 1_765_700_000_000_000_000 + k * 10_000 + i)
    reader = rb.BagReader(path)
    assert reader.complete and reader.message_count == 3 * len(items)
    got = list(reader.read_messages())
    assert len(got) == 3 * len(items) and not reader.warnings and reader.stop_reason is None
    for (m, msg), (topic, type_name, want) in zip(got, items * 3):
        assert (m.topic, m.type) == (topic, type_name)
        assert msg == want, topic
    assert [m.log_time_ns for m, _ in got] == sorted(m.log_time_ns for m, _ in got)
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == \
        {'' if compression == 'none' else compression}
    assert len(summary.chunk_indexes) > 3                         # small chunks
    for topic, type_name, _ in items:
        info = reader.topics[topic]
        assert info.type == type_name and info.message_count == 3
        assert info.offered_qos_profiles == [rb.RecordedQos.from_profile(qos_for(topic), True)]


def test_layout_is_rosbag2s(tmp_path):
    path = tmp_path / 'layout.mcap'
    with rb.BagWriter(path, ros_distro='jazzy') as w:
        w.add_topic('/camera/image_raw', 'sensor_msgs/msg/Image',
                    [rb.RecordedQos(reliability=2, durability=2)])
        w.write_message('/camera/image_raw', _image(), 5_000_000_123, 5_000_000_000)
    with open(path, 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        metas = list(reader.iter_metadata())
        f.seek(0)
        (schema, channel, message), = list(reader.iter_messages())
    assert header.profile == 'ros2'
    assert header.library.startswith('weld_perception rosbag2_mcap')
    assert schema.name == 'sensor_msgs/msg/Image' and schema.encoding == 'ros2msg'
    text = schema.data.decode()
    assert text.startswith(message_types.msg_file_text('sensor_msgs/msg/Image'))
    assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
    assert '\n' + '=' * 80 + '\nMSG: builtin_interfaces/Time\n' in text
    assert text.count('MSG: builtin_interfaces/Time') == 1      # each dependency once
    assert channel.message_encoding == 'cdr'
    assert channel.metadata['topic_type_hash'] == message_types.type_hash(schema.name)
    assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    assert channel.metadata['offered_qos_profiles'].startswith(
        '- history: unknown\n  depth: 0\n  reliability: best_effort\n  durability: volatile\n')
    assert message.log_time == 5_000_000_123 and message.publish_time == 5_000_000_000
    # rclpy leaves CDR alignment padding uninitialised; the writer zeroes it
    from sensor_msgs.msg import Image
    assert message.data == message_types.zero_cdr_padding(serialize_message(_image()), Image)
    assert [m.name for m in metas] == ['rosbag2', 'rosbag2']     # at open and at close
    first = rb.parse_bag_metadata(metas[0].metadata['serialized_metadata'])
    final = rb.parse_bag_metadata(metas[1].metadata['serialized_metadata'])
    assert first['message_count'] == 0 and first['topics'] == {}
    assert first['starting_time']['nanoseconds_since_epoch'] == 2 ** 63 - 1
    assert final['version'] == 9 and final['ros_distro'] == 'jazzy'
    assert final['storage_identifier'] == 'mcap' and final['relative_file_paths'] == \
        ['layout.mcap']
    assert final['starting_time']['nanoseconds_since_epoch'] == 5_000_000_123
    assert final['topics']['/camera/image_raw'].message_count == 1
    # the final metadata comes after the last chunk, as rosbag2 writes it at close
    assert summary.metadata_indexes[1].offset > summary.chunk_indexes[-1].chunk_start_offset


# ---- exact text, transcribed from files rosbag2 wrote (rosbag2_tests resources, Iron/Jazzy)

ROSBAG2_V8_QOS = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n'
                  '    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n'
                  '    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n'
                  '    sec: 9223372036\n    nsec: 854775807\n'
                  '  avoid_ros_namespace_conventions: false')
ROSBAG2_V9_QOS_SENSOR = (
    '- history: unknown\n  depth: 0\n  reliability: best_effort\n  durability: volatile\n'
    '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n'
    '    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n'
    '    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false')
ROSBAG2_OPEN_METADATA = (
    'version: 8\nstorage_identifier: mcap\nduration:\n  nanoseconds: 0\nstarting_time:\n'
    '  nanoseconds_since_epoch: 9223372036854775807\nmessage_count: 0\n'
    'topics_with_message_count:\n  []\ncompression_format: ""\ncompression_mode: ""\n'
    'relative_file_paths:\n  - abc_0.mcap\nfiles:\n  - path: abc_0.mcap\n    starting_time:\n'
    '      nanoseconds_since_epoch: 9223372036854775807\n    duration:\n      nanoseconds: 0\n'
    '    message_count: 0\ncustom_data: ~\nros_distro: rolling')


def _v9_final_metadata(file_name, topics, start, duration, count):
    """serialized_metadata as rosbag2 Jazzy writes it at close (version 9, nested QoS)."""
    qos = '\n'.join('        ' + line for line in ROSBAG2_V9_QOS_SENSOR.split('\n'))
    blocks = ''.join(
        f'  - topic_metadata:\n      name: {name}\n      type: {type_name}\n'
        f'      serialization_format: cdr\n      offered_qos_profiles:\n{qos}\n'
        f'      type_description_hash: {message_types.type_hash(type_name)}\n'
        f'    message_count: {n}\n' for name, type_name, n in topics)
    return (f'version: 9\nstorage_identifier: mcap\nduration:\n  nanoseconds: {duration}\n'
            f'starting_time:\n  nanoseconds_since_epoch: {start}\nmessage_count: {count}\n'
            f'topics_with_message_count:\n{blocks}compression_format: ""\n'
            f'compression_mode: ""\nrelative_file_paths:\n  - {file_name}\nfiles:\n'
            f'  - path: {file_name}\n    starting_time:\n      nanoseconds_since_epoch: {start}\n'
            f'    duration:\n      nanoseconds: {duration}\n    message_count: {count}\n'
            f'custom_data: ~\nros_distro: jazzy')


def test_yaml_text_matches_rosbag2_byte_for_byte():
    offered = rb.RecordedQos(history=3, depth=0, reliability=1, durability=2)
    assert rb.serialize_qos_profiles([offered], version=8) == ROSBAG2_V8_QOS
    sensor = rb.RecordedQos(reliability=2, durability=2)
    assert rb.serialize_qos_profiles([sensor], version=9) == ROSBAG2_V9_QOS_SENSOR
    assert rb.emit_yaml(rb.metadata_node(8, 'abc_0.mcap', [], None, None, 0, 'rolling')) == \
        ROSBAG2_OPEN_METADATA
    topics = [rb.TopicInfo('/camera/image_raw', 'sensor_msgs/msg/Image',
                           offered_qos_profiles=[sensor],
                           type_description_hash=message_types.type_hash(
                               'sensor_msgs/msg/Image'), message_count=3)]
    assert rb.emit_yaml(rb.metadata_node(9, 'b.mcap', topics, 100, 300, 3, 'jazzy')) == \
        _v9_final_metadata('b.mcap', [('/camera/image_raw', 'sensor_msgs/msg/Image', 3)],
                           100, 200, 3)
    # both QoS dialects parse to the same profile
    assert rb.parse_qos_profiles(ROSBAG2_V8_QOS) == [offered]
    assert rb.parse_qos_profiles(ROSBAG2_V9_QOS_SENSOR) == [sensor]
    assert sensor.to_profile().reliability == 2 and sensor.to_profile().depth == 10


def _rosbag2_fixture(path, version, compression, humble=False):
    """A bag laid out record for record as rosbag2_storage_mcap writes it (libmcap writer
    options: profile ros2, no chunk CRC, 768 KiB chunks, all indexes; rosbag2 metadata records
    at open and close), built with the mcap package's own Writer rather than ours."""
    from std_msgs.msg import String
    stream = open(path, 'wb')
    w = Writer(stream, chunk_size=768 * 1024, compression=compression, enable_crcs=False,
               index_types=IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA)
    w.start(profile='ros2', library='libmcap 1.3.0')
    if humble:
        w.add_metadata('rosbag2', {'ROS_DISTRO': 'humble'})
    else:
        w.add_metadata('rosbag2', {'serialized_metadata': ROSBAG2_OPEN_METADATA.replace(
            'version: 8', f'version: {version}').replace('abc_0.mcap', path.name).replace(
            'rolling', 'jazzy' if version == 9 else 'iron')})
    qos = ROSBAG2_V9_QOS_SENSOR if version == 9 else ROSBAG2_V8_QOS.replace(
        'reliability: 1', 'reliability: 2')
    topics = [('/camera/image_raw', 'sensor_msgs/msg/Image'), ('/chatter', 'std_msgs/msg/String')]
    channels = {}
    for topic, type_name in topics:
        sid = w.register_schema(type_name, 'ros2msg',
                                message_types.message_definition(type_name).encode())
        meta = {'offered_qos_profiles': qos}
        if not humble:
            meta['topic_type_hash'] = message_types.type_hash(type_name)
        channels[topic] = w.register_channel(topic, 'cdr', sid, meta)
    t0 = 1_700_000_000_000_000_000
    for i in range(5):
        w.add_message(channels['/camera/image_raw'], t0 + i * 100_000_000,
                      serialize_message(_image()), t0 + i * 100_000_000 - 5, 0)
        w.add_message(channels['/chatter'], t0 + i * 100_000_000 + 1,
                      serialize_message(String(data=f'hello {i}')), t0 + i * 100_000_000, 0)
    if not humble:
        text = _v9_final_metadata(path.name, [(t, ty, 5) for t, ty in topics], t0,
                                  4 * 100_000_000 + 1, 10)
        if version == 8:
            text = text.replace('version: 9', 'version: 8').replace('jazzy', 'iron')
        w.flush()
        w.add_metadata('rosbag2', {'serialized_metadata': text})
    w.finish()
    stream.close()
    return path


@pytest.mark.parametrize('version, compression, humble', [
    (9, CompressionType.ZSTD, False), (9, CompressionType.NONE, False),
    (8, CompressionType.NONE, False), (8, CompressionType.LZ4, False),
    (8, CompressionType.ZSTD, True)])
def test_reads_bags_laid_out_as_rosbag2_writes_them(tmp_path, version, compression, humble):
    path = _rosbag2_fixture(tmp_path / f'rosbag2_v{version}.mcap', version, compression, humble)
    reader = rb.BagReader(path)
    assert reader.complete and reader.library == 'libmcap 1.3.0'
    assert reader.metadata_version == (8 if humble else version)
    if not humble:
        assert reader.metadata['topics']['/chatter'].message_count == 5
    assert set(reader.topics) == {'/camera/image_raw', '/chatter'}
    image_topic = reader.topics['/camera/image_raw']
    assert image_topic.type == 'sensor_msgs/msg/Image' and image_topic.message_count == 5
    assert image_topic.offered_qos_profiles[0].reliability == 2             # best effort
    got = list(reader.read_messages())
    assert [m.topic for m, _ in got] == ['/camera/image_raw', '/chatter'] * 5
    assert got[1][1].data == 'hello 0' and got[8][1] == _image()
    assert not reader.warnings and reader.stop_reason is None


def _bag_with_chunks(path, n=40, chunk_size=3000):
    from std_msgs.msg import String
    with rb.BagWriter(path, chunk_size=chunk_size, compression='zstd') as w:
        w.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(n):
            w.write_message('/chatter', String(data=f'{i:04d}' + 'x' * 400), 10**9 + i * 10**7)
    return path


def test_truncated_file_plays_what_is_intact_and_says_where_it_stopped(tmp_path):
    full = _bag_with_chunks(tmp_path / 'full.mcap')
    with open(full, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 4
    data = full.read_bytes()
    # cut in the middle of the third chunk: the first two chunks' messages survive
    third = chunks[2]
    cut = third.chunk_start_offset + third.chunk_length // 2
    short = tmp_path / 'short.mcap'
    short.write_bytes(data[:cut])
    warnings = []
    reader = rb.BagReader(short, on_warning=warnings.append)
    assert not reader.complete
    texts = [msg.data for _, msg in reader.read_messages()]
    intact = sum(_chunk_counts(full)[:2])
    assert len(texts) == intact and texts[0].startswith('0000')
    assert reader.stop_offset == third.chunk_start_offset
    assert f'stopped at byte {third.chunk_start_offset} of {cut}' in reader.stop_reason
    assert 'CHUNK' in reader.stop_reason and 'truncated' in reader.stop_reason
    assert warnings == [reader.stop_reason]
    assert '/chatter' in reader.topics
    # cut inside the summary: every message is still there, read linearly
    summary_cut = tmp_path / 'no_footer.mcap'
    summary_cut.write_bytes(data[:-30])
    reader = rb.BagReader(summary_cut)
    assert not reader.complete and len(list(reader.messages())) == 40
    assert reader.scan().message_count == 40
    # only the magic and half a header
    stub = tmp_path / 'stub.mcap'
    stub.write_bytes(data[:12])
    with pytest.raises(rb.BagError, match='header unreadable'):
        rb.BagReader(stub)


def _chunk_counts(path):
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = []
        for c in summary.chunk_indexes:
            counts.append(sum(1 for m in reader.iter_messages(
                starting_at=c.message_start_time, ending_before=c.message_end_time + 1)))
        return counts


def _corrupt_second_chunk(full, out):
    with open(full, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    data = bytearray(full.read_bytes())
    second = chunks[1]
    middle = second.chunk_start_offset + second.chunk_length - 40
    data[middle:middle + 16] = b'\x00' * 16
    out.write_bytes(bytes(data))
    return second


def test_a_corrupt_chunk_is_skipped_once_and_the_chunks_after_it_play(tmp_path):
    full = _bag_with_chunks(tmp_path / 'full.mcap')
    second = _corrupt_second_chunk(full, tmp_path / 'bad.mcap')
    warnings = []
    reader = rb.BagReader(tmp_path / 'bad.mcap', on_warning=warnings.append)
    got = list(reader.messages())
    counts = _chunk_counts(full)
    assert len(got) == sum(counts) - counts[1]
    assert got[-1].data == next(m for m in rb.BagReader(full).messages()
                                if m.log_time_ns == got[-1].log_time_ns).data
    assert reader.skipped_records == 1 and reader.stop_reason is None
    assert len(warnings) == 1 and 'corrupt CHUNK' in warnings[0]
    assert str(second.chunk_start_offset) in warnings[0]


def test_recover_a_cut_bag_into_a_complete_one_every_reader_opens(tmp_path):
    full = _bag_with_chunks(tmp_path / 'full.mcap')
    data = full.read_bytes()
    with open(full, 'rb') as f:
        third = make_reader(f).get_summary().chunk_indexes[2]
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:third.chunk_start_offset + third.chunk_length // 2])
    result = bag_recover.recover(cut, tmp_path / 'fixed.mcap')
    intact = sum(_chunk_counts(full)[:2])
    assert result.messages == intact and result.topics == 1 and 'truncated' in result.stop_reason
    fixed = rb.BagReader(tmp_path / 'fixed.mcap')
    assert fixed.complete and fixed.metadata_version == 9 and not fixed.warnings
    assert fixed.message_count == intact
    original = rb.BagReader(full).topics['/chatter']
    topic = fixed.topics['/chatter']
    assert (topic.type, topic.definition, topic.type_description_hash) == \
        (original.type, original.definition, original.type_description_hash)
    with open(tmp_path / 'fixed.mcap', 'rb') as f:         # the mcap package's own reader
        summary = make_reader(f).get_summary()
        assert summary.statistics.message_count == intact
        f.seek(0)
        assert sum(1 for _ in make_reader(f).iter_messages()) == intact
    assert fixed.metadata['message_count'] == intact      # rosbag2's metadata record too
    # the command: default output beside the input, refuses to overwrite, names what it lost
    assert bag_recover.main([str(cut)]) == 0
    assert (tmp_path / 'cut.recovered.mcap').exists()
    assert bag_recover.main([str(cut)]) == 2
    assert bag_recover.main([str(cut), '--overwrite']) == 0
    # a corrupt chunk in the middle: recovered without it
    _corrupt_second_chunk(full, tmp_path / 'bad.mcap')
    result = bag_recover.recover(tmp_path / 'bad.mcap', tmp_path / 'bad_fixed.mcap')
    assert result.skipped_records == 1 and result.stop_reason is None
    assert 'corrupt record' in result.describe()
    with pytest.raises(rb.BagError, match='another file'):
        bag_recover.recover(cut, cut, overwrite=True)


def test_writer_refuses_an_existing_file_unless_told(tmp_path):
    path = _bag_with_chunks(tmp_path / 'x.mcap', n=2)
    before = path.read_bytes()
    with pytest.raises(rb.BagError, match='already exists'):
        rb.BagWriter(path, overwrite=False)
    assert path.read_bytes() == before
    rb.BagWriter(path, overwrite=True).close()
    assert path.read_bytes() != before


def test_unknown_type_is_skipped_with_one_warning(tmp_path):
    from std_msgs.msg import String
    path = tmp_path / 'unknown.mcap'
    with rb.BagWriter(path) as w:
        w.add_topic('/chatter', 'std_msgs/msg/String')
        w.add_topic('/alien', 'alien_msgs/msg/Probe', definition='float64 x\n', type_hash='')
        for i in range(4):
            w.write('/alien', b'\x00\x01\x00\x00' + bytes(8), 10**9 + i)
            w.write_message('/chatter', String(data=str(i)), 10**9 + i)
    reader = rb.BagReader(path)
    got = [msg.data for _, msg in reader.read_messages()]
    assert got == ['0', '1', '2', '3']
    assert len(reader.warnings) == 1 and 'alien_msgs/msg/Probe' in reader.warnings[0]
    assert reader.topics['/alien'].definition == 'float64 x\n'


def test_not_an_mcap_file_is_a_clear_error(tmp_path):
    text = tmp_path / 'notes.txt'
    text.write_text('hello, not a bag\n')
    with pytest.raises(rb.BagError, match=r'notes.txt is not an MCAP file: it starts with'):
        rb.BagReader(text)
    sqlite = tmp_path / 'old.db3'
    sqlite.write_bytes(b'SQLite format 3\x00' + bytes(100))
    with pytest.raises(rb.BagError, match='SQLite bag'):
        rb.BagReader(sqlite)
    with pytest.raises(rb.BagError, match='cannot open bag .*missing.mcap'):
        rb.BagReader(tmp_path / 'missing.mcap')
    with pytest.raises(rb.BagError, match='is a folder with 0 .mcap files'):
        rb.BagReader(tmp_path)
    folder = tmp_path / 'rosbag2_folder'
    folder.mkdir()
    _bag_with_chunks(folder / 'rosbag2_folder_0.mcap', n=3)
    assert rb.BagReader(folder).path.name == 'rosbag2_folder_0.mcap'   # as ros2 bag play


def test_writer_rejects_bad_use(tmp_path):
    with pytest.raises(rb.BagError, match="compression 'gzip'"):
        rb.BagWriter(tmp_path / 'a.mcap', compression='gzip')
    with pytest.raises(rb.BagError, match='metadata_version 7'):
        rb.BagWriter(tmp_path / 'b.mcap', metadata_version=7)
    w = rb.BagWriter(tmp_path / 'c.mcap')
    with pytest.raises(rb.BagError, match="topic '/nope' was not added"):
        w.write('/nope', b'', 0)
    with pytest.raises(rb.BagError, match='absolute name'):
        w.add_topic('relative', 'std_msgs/msg/String')
    with pytest.raises(message_types.MessageTypeError, match='not of the form'):
        w.add_topic('/x', 'String')
    w.close()
    with pytest.raises(rb.BagError, match='already closed'):
        w.write('/x', b'', 0)
    with pytest.raises(rb.BagError, match='cannot create bag'):
        rb.BagWriter(tmp_path / 'no' / 'such' / 'dir.mcap')


def test_flush_interval_makes_an_open_bag_readable_up_to_the_last_chunk(tmp_path):
    """What a killed recorder leaves: everything flushed before the kill is readable."""
    from std_msgs.msg import String
    now = [0.0]
    path = tmp_path / 'live.mcap'
    w = rb.BagWriter(path, flush_interval=1.0, clock=lambda: now[0])
    w.add_topic('/chatter', 'std_msgs/msg/String')
    for i in range(10):
        now[0] = i * 0.25                       # 4 messages per flush interval
        w.write_message('/chatter', String(data=str(i)), 10**9 + i)
    snapshot = tmp_path / 'killed.mcap'
    shutil.copy(path, snapshot)                 # the file as a SIGKILL would leave it
    reader = rb.BagReader(snapshot)
    got = [msg.data for _, msg in reader.read_messages()]
    assert got == [str(i) for i in range(9)]    # flushed at t = 1.0 and 2.0 (after message 8)
    assert 'truncated' in reader.stop_reason
    w.close()
    assert len(list(rb.BagReader(path).messages())) == 10


def test_message_types_resolve_and_describe():
    from sensor_msgs.msg import Image
    assert message_types.message_class('sensor_msgs/msg/Image') is Image
    assert message_types.message_class('sensor_msgs/Image') is Image
    assert message_types.type_name_of(Image()) == 'sensor_msgs/msg/Image'
    text = message_types.message_definition('weld_msgs/msg/SeamPath')
    blocks = [b.split('\n', 1)[0] for b in text.split('=' * 80 + '\n')[1:]]
    assert blocks == ['MSG: geometry_msgs/Point', 'MSG: geometry_msgs/Point32',
                      'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    with pytest.raises(message_types.MessageTypeError, match="cannot import nope_msgs.msg"):
        message_types.message_class('nope_msgs/msg/Thing')
    with pytest.raises(message_types.MessageTypeError, match='has no class Nope'):
        message_types.message_class('std_msgs/msg/Nope')
    assert message_types.type_hash('nope_msgs/msg/Thing') == ''
    t = Time(sec=1, nanosec=2)
    assert message_types.type_name_of(t) == 'builtin_interfaces/msg/Time'


def test_cdr_padding_is_zeroed_and_only_padding():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CameraInfo
    msg = CameraInfo(header=samples.header(), width=1280, height=1024,
                     distortion_model='plumb_bob', d=[0.1] * 5)
    data = serialize_message(msg)
    # after the 4 B encapsulation: stamp 8 B, frame_id 'base_link' (4 + 10 B) -> 2 B pad
    # before height; 'plumb_bob' (4 + 10 B) -> 2 B pad before d's count; d's doubles are
    # 8-aligned -> 4 B pad after the count
    padding = [26, 27, 50, 51, 56, 57, 58, 59]
    junk = bytearray(data)
    for i in padding:
        junk[i] = 0x5a
    junk = bytes(junk)
    assert deserialize_message(junk, CameraInfo) == msg              # padding is padding
    clean = message_types.zero_cdr_padding(junk, CameraInfo)
    assert [i for i in range(len(junk)) if clean[i] != junk[i]] == padding
    assert all(clean[i] == 0 for i in padding)
    assert message_types.zero_cdr_padding(data, CameraInfo) == clean
    with pytest.raises(message_types.MessageTypeError, match='ends at'):
        message_types.zero_cdr_padding(data[:30], CameraInfo)


def test_writer_output_is_reproducible(tmp_path):
    paths = []
    for k in range(2):
        path = tmp_path / f'run{k}' / 'same.mcap'
        path.parent.mkdir()
        with rb.BagWriter(path, ros_distro='jazzy') as w:
            for topic, type_name, msg in _messages_of_every_type():
                w.add_topic(topic, type_name)
                w.write_message(topic, msg, 10**18)
        paths.append(path.read_bytes())
    assert paths[0] == paths[1]
