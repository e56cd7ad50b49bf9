"""Playback helpers of bag_player: remaps, header detection and restamping of raw CDR."""

from __future__ import annotations

import struct


from weld_bags.errors import BagError


# --------------------------------------------------------------------------------------------
# playback helpers (the bag_player node calls these)

_STAMP = {True: struct.Struct('<iI'), False: struct.Struct('>iI')}


def parse_remaps(items: list[str]) -> dict[str, str]:
    """{from: to} of 'FROM:=TO' items (absolute topic names)."""
    remaps = {}
    for item in items:
        src, sep, dst = item.partition(':=')
        if not sep or not src.startswith('/') or not dst.startswith('/'):
            raise BagError(f'remap {item!r}: expected /from/topic:=/to/topic')
        remaps[src] = dst
    return remaps


def starts_with_header(msg_class: type) -> bool:
    """True when the message's first field is a std_msgs/Header (its stamp can be patched)."""
    slots = getattr(msg_class, 'SLOT_TYPES', ())
    if not slots:
        return False
    first = slots[0]
    return (getattr(first, 'name', None) == 'Header'
            and list(getattr(first, 'namespaces', [])) == ['std_msgs', 'msg'])


def header_stamp_ns(data: bytes) -> int:
    """[ns] header.stamp of the CDR bytes of a Header-first message."""
    if len(data) < 12:
        raise BagError(f'{len(data)} B is too short for a message with a header')
    sec, nanosec = _STAMP[data[1] & 1 == 1].unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def restamp_cdr(data: bytes, stamp_ns: int) -> bytes:
    """CDR bytes of a Header-first message with header.stamp replaced (sec, nanosec)."""
    if len(data) < 12:
        raise BagError(f'{len(data)} B is too short for a message with a header')
    little = data[1] & 1 == 1
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return data[:4] + _STAMP[little].pack(sec, nanosec) + data[12:]


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(our options, ROS arguments) of a command line: everything between --ros-args and a
    lone -- (or the end) is ROS's. Unlike rclpy's remove_ros_args this keeps our own
    'FROM:=TO' remap options, which rcl would take for its deprecated remap syntax."""
    ours, ros = [], []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
        elif inside:
            ros.append(arg)
        else:
            ours.append(arg)
    return ours, ros
