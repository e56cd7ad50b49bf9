"""The header stamp of serialised messages, read and replaced without deserialising them.

Pure Python (struct only), installed as ``weld_msgs.cdr`` beside the generated types. For any
message whose first field is a ``std_msgs/Header`` (every weld_msgs type, sensor_msgs/Image,
CameraInfo, ...), serialised as rclpy hands it to a ``raw=True`` subscriber or as a bag stores
it: a 4-byte encapsulation header (byte 1 bit 0: little-endian), then ``header.stamp.sec``
(int32) and ``header.stamp.nanosec`` (uint32) at bytes 4..12. A latency probe reads a
4400-point trajectory's stamp this way in microseconds instead of ~50 ms of deserialising.
"""

from __future__ import annotations

import struct

_STAMP = {True: struct.Struct('<iI'), False: struct.Struct('>iI')}
#: Bytes up to the end of header.stamp.
STAMP_END = 12


class CdrError(ValueError):
    """Bytes that cannot hold a header stamp (too short); the text says how long they were."""


def _check(data: bytes) -> bool:
    if len(data) < STAMP_END:
        raise CdrError(f'{len(data)} B is too short for a serialised message with a header '
                       f'(needs {STAMP_END} B)')
    return data[1] & 1 == 1


def header_stamp(data: bytes) -> tuple[int, int]:
    """(sec, nanosec) of header.stamp of the CDR bytes of a Header-first message.

    :raises CdrError: for fewer than 12 bytes
    """
    return _STAMP[_check(data)].unpack_from(data, 4)


def header_stamp_ns(data: bytes) -> int:
    """[ns] header.stamp of the CDR bytes of a Header-first message (sec * 1e9 + nanosec)."""
    sec, nanosec = header_stamp(data)
    return sec * 1_000_000_000 + nanosec


def restamp(data: bytes, stamp_ns: int) -> bytes:
    """The same CDR bytes with header.stamp replaced by stamp_ns [ns] (in the data's byte order).

    :raises CdrError: for fewer than 12 bytes, or a stamp outside int32 seconds
    """
    little = _check(data)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    if not -2 ** 31 <= sec < 2 ** 31:
        raise CdrError(f'stamp {stamp_ns} ns: {sec} s does not fit header.stamp.sec (int32)')
    return bytes(data[:4]) + _STAMP[little].pack(sec, nanosec) + bytes(data[STAMP_END:])


def string_after_header(data: bytes) -> str:
    """The string field that follows the header, read without deserialising the rest: the
    ``run_id`` of the plan messages, ``child_frame_id`` of a nav_msgs/Odometry.

    Layout (XCDR1): header.stamp (8 B), header.frame_id (uint32 length with its NUL, bytes), then
    the next string's uint32 length, aligned to 4 from the end of the encapsulation header.
    :raises CdrError: bytes too short for the header, or a length that runs past the data
    """
    little = _check(data)
    order = '<I' if little else '>I'
    offset = STAMP_END
    for field in ('header.frame_id', 'the string after the header'):
        offset += -(offset - 4) % 4
        if offset + 4 > len(data):
            raise CdrError(f'{len(data)} B: cut before the length of {field}')
        (length,) = struct.unpack_from(order, data, offset)
        if length == 0 or offset + 4 + length > len(data):
            raise CdrError(f'{field}: length {length} at byte {offset} does not fit in '
                           f'{len(data)} B')
        start, offset = offset + 4, offset + 4 + length
    return bytes(data[start:offset - 1]).decode('utf-8')
