"""weld_msgs.cdr: the header stamp of serialised messages, read and replaced in place."""

import pathlib
import sys

import pytest
from rclpy.serialization import deserialize_message, serialize_message

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from sample_messages import SAMPLES  # noqa: E402

from weld_msgs.cdr import (CdrError, header_stamp, header_stamp_ns, restamp,  # noqa: E402
                           string_after_header)


@pytest.mark.parametrize('topic', sorted(SAMPLES))
def test_stamp_of_every_header_first_type(topic):
    msg = SAMPLES[topic]()
    if not hasattr(msg, 'header'):
        pytest.skip(f'{type(msg).__name__} has no header')
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1234, 987654321
    data = serialize_message(msg)
    assert header_stamp(data) == (1234, 987654321)
    assert header_stamp_ns(data) == 1234 * 10 ** 9 + 987654321
    again = restamp(data, 7_000_000_008)
    assert len(again) == len(data) and again[12:] == data[12:]
    back = deserialize_message(again, type(msg))
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (7, 8)
    assert back.header.frame_id == msg.header.frame_id


def test_big_endian_bytes_are_read_in_their_order():
    data = bytes([0, 0, 0, 0]) + (5).to_bytes(4, 'big') + (6).to_bytes(4, 'big') + b'rest'
    assert header_stamp(data) == (5, 6)
    assert header_stamp(restamp(data, 3 * 10 ** 9 + 4)) == (3, 4)
    assert restamp(data, 0)[12:] == b'rest'


def test_short_or_out_of_range_is_refused_with_the_length():
    with pytest.raises(CdrError, match='11 B is too short'):
        header_stamp(bytes(11))
    with pytest.raises(CdrError, match='int32'):
        restamp(bytes(12), 2 ** 31 * 10 ** 9)
    assert issubclass(CdrError, ValueError)


@pytest.mark.parametrize('frame_id, child', [('', ''), ('odom', 'base_link'), ('abc', 'x' * 13)])
def test_the_string_after_the_header(frame_id, child):
    from nav_msgs.msg import Odometry
    msg = Odometry(child_frame_id=child)
    msg.header.frame_id = frame_id
    data = serialize_message(msg)
    assert string_after_header(data) == child
    with pytest.raises(CdrError, match='does not fit|cut before'):
        string_after_header(data[:16 + len(frame_id)])


def test_the_string_after_the_header_big_endian():
    frame, run = b'map\x00', b'run-7\x00'
    data = (bytes([0, 0, 0, 0]) + bytes(8) + len(frame).to_bytes(4, 'big') + frame
            + len(run).to_bytes(4, 'big') + run)
    assert string_after_header(data) == 'run-7'
