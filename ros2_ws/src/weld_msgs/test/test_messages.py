"""weld_msgs: every type round-trips through CDR and crosses DDS between two processes."""

import pathlib
import sys

import pytest
from rclpy.serialization import deserialize_message, serialize_message

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from sample_messages import SAMPLES  # noqa: E402

from weld_msgs.msg import SeamPath, TorchState  # noqa: E402
from weld_msgs.qos import LATCHED, TOPICS, qos_for  # noqa: E402


@pytest.mark.parametrize('topic', sorted(SAMPLES))
def test_cdr_round_trip(topic):
    msg = SAMPLES[topic]()
    data = serialize_message(msg)
    back = deserialize_message(data, type(msg))
    assert back == msg
    assert serialize_message(back) == data


def test_constants_start_at_unknown_zero():
    assert SeamPath.ORIENTATION_UNKNOWN == 0 and SeamPath.JOINT_UNKNOWN == 0
    assert TorchState.STATE_UNKNOWN == 0
    assert SeamPath().orientation == SeamPath.ORIENTATION_UNKNOWN


def test_every_numeric_field_comment_names_its_unit():
    msg_dir = pathlib.Path(__file__).parents[1] / 'msg'
    for path in msg_dir.glob('*.msg'):
        for line in path.read_text().splitlines():
            code = line.split('#')[0].strip()
            if not code or '=' in code or code.startswith('std_msgs/Header'):
                continue
            ftype = code.split()[0]
            numeric = ftype.rstrip('[]').startswith(('float', 'int', 'uint'))
            if numeric:
                comment = line.split('#', 1)[-1]
                assert '[' in comment or 'one of' in comment, \
                    f'{path.name}: no [unit] in {line!r}'


def test_qos_for_names_an_unknown_topic():
    assert qos_for('/weld/trajectory') is LATCHED
    with pytest.raises(KeyError, match='/weld/nope'):
        qos_for('/weld/nope')
    assert all(name.startswith('/') for name in TOPICS)


def test_every_type_crosses_dds_between_processes(spawn, wait_for_message):
    publisher = spawn(sys.executable, pathlib.Path(__file__).parent / 'publish_samples.py')
    for topic, factory in sorted(SAMPLES.items()):
        expected = factory()
        got = wait_for_message(topic, type(expected), LATCHED, timeout=20.0)
        assert got is not None, f'nothing received on {topic}; publisher said:\n' \
                                f'{publisher.output()}'
        assert got == expected
    assert publisher.alive()
