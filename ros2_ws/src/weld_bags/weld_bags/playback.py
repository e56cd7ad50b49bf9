"""Playback helpers of bag_player: remaps, header detection, command-line splitting.

The header stamp of raw CDR is read and replaced by weld_msgs.cdr (one implementation for the
stack: the driver reads trajectory stamps with it too).
"""

from __future__ import annotations

from weld_bags.errors import BagError


# --------------------------------------------------------------------------------------------
# playback helpers (the bag_player node calls these)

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
