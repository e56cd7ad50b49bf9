"""ROS 2 message types by name: the Python class, the full .msg definition text, the type hash.

Pure (no rclpy). What a bag writer needs to describe a topic the way rosbag2 does:

- ``message_class('sensor_msgs/msg/Image')`` imports ``sensor_msgs.msg.Image``;
- ``message_definition('sensor_msgs/msg/Image')`` is the ``ros2msg`` schema text rosbag2 writes:
  the type's .msg file, then for each dependency not yet included, in sorted order and depth
  first, a line of 80 ``=``, ``MSG: pkg/Type`` and that type's .msg text;
- ``type_hash('sensor_msgs/msg/Image')`` is the ``RIHS01_...`` type description hash from the
  ``share/<pkg>/msg/<Type>.json`` file rosidl generated, or '' when there is none.

Packages are found the way ament does, through the ``share/ament_index`` marker under each
prefix of ``AMENT_PREFIX_PATH``.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import pathlib
import re

from weld_bags.errors import MessageTypeError

PRIMITIVE_TYPES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
                             'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string',
                             'wstring'})
DELIMITER = '=' * 80 + '\n'
MAX_DEPTH = 50

_TYPE_NAME = re.compile(r'^([A-Za-z0-9_]+)/(?:msg/)?([A-Za-z0-9_]+)$')
# A field's type at the start of a line, optionally with array brackets, then whitespace
# (the same rule rosbag2's local message definition source uses to find dependencies).
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')


def split_type_name(type_name: str) -> tuple[str, str]:
    """('pkg', 'Type') of 'pkg/msg/Type' or 'pkg/Type'."""
    match = _TYPE_NAME.match(type_name or '')
    if not match:
        raise MessageTypeError(f'message type {type_name!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(2)


def canonical_type_name(type_name: str) -> str:
    """'pkg/msg/Type' for 'pkg/msg/Type' or 'pkg/Type'."""
    pkg, name = split_type_name(type_name)
    return f'{pkg}/msg/{name}'


def message_class(type_name: str) -> type:
    """The generated Python class of a message type, e.g. sensor_msgs.msg.Image."""
    pkg, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f'{pkg}.msg')
    except ImportError as exc:
        raise MessageTypeError(f'message type {type_name!r}: cannot import {pkg}.msg '
                               f'({exc}); is the package built and sourced?') from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        raise MessageTypeError(f'message type {type_name!r}: {pkg}.msg has no class {name}')
    return cls


def type_name_of(msg_or_class) -> str:
    """'pkg/msg/Type' of a generated message class or instance."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    parts = cls.__module__.split('.')
    if len(parts) < 2 or parts[1] != 'msg':
        raise MessageTypeError(f'{cls!r} is not a generated ROS message class')
    return f'{parts[0]}/msg/{cls.__name__}'


def _prefixes() -> list[pathlib.Path]:
    return [pathlib.Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
            if p]


@functools.lru_cache(maxsize=256)
def _share_dir_cached(pkg: str, prefix_path: str) -> pathlib.Path | None:
    for prefix in _prefixes():
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
        if marker.exists():
            return prefix / 'share' / pkg
    return None


def share_dir(pkg: str) -> pathlib.Path:
    """The share/<pkg> folder of an installed package (first prefix in AMENT_PREFIX_PATH)."""
    found = _share_dir_cached(pkg, os.environ.get('AMENT_PREFIX_PATH', ''))
    if found is None:
        raise MessageTypeError(f'package {pkg!r} not found under AMENT_PREFIX_PATH '
                               f'({os.environ.get("AMENT_PREFIX_PATH", "") or "unset"})')
    return found


def msg_file_text(type_name: str) -> str:
    """The text of the type's .msg file, as installed."""
    pkg, name = split_type_name(type_name)
    path = share_dir(pkg) / 'msg' / f'{name}.msg'
    try:
        return path.read_text()
    except OSError as exc:
        raise MessageTypeError(f'message type {type_name!r}: cannot read {path}: '
                               f'{exc.strerror}') from None


def dependencies(text: str, package: str) -> list[str]:
    """Sorted 'pkg/Type' names of the non-primitive field types in a .msg text."""
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@functools.lru_cache(maxsize=256)
def message_definition(type_name: str) -> str:
    """The full ros2msg definition of a type with all its dependencies, as rosbag2 writes it."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageTypeError(f'{type_name}: dependencies nest deeper than {MAX_DEPTH}')
        pkg, _ = split_type_name(name)
        text = msg_file_text(name)
        out = text
        for dep in dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
        return out

    return append(type_name, MAX_DEPTH)


@functools.lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """The RIHS01 type description hash of a type, or '' when its .json file is missing."""
    pkg, name = split_type_name(type_name)
    try:
        path = share_dir(pkg) / 'msg' / f'{name}.json'
        data = json.loads(path.read_text())
    except (MessageTypeError, OSError, ValueError):
        return ''
    wanted = canonical_type_name(type_name)
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == wanted:
            return str(entry.get('hash_string', ''))
    return ''


# --------------------------------------------------------------------------------------------
# deterministic CDR: zero the alignment padding

_BASIC_SIZES = {'boolean': 1, 'octet': 1, 'char': 1, 'uint8': 1, 'int8': 1, 'uint16': 2,
                'int16': 2, 'wchar': 2, 'float': 4, 'uint32': 4, 'int32': 4, 'double': 8,
                'uint64': 8, 'int64': 8, 'long double': 8}
_CDR_ORIGIN = 4                          # alignment counts from the end of the encapsulation


def zero_cdr_padding(data: bytes, msg_class: type) -> bytes:
    """The same CDR message with every alignment padding byte set to 0.

    rclpy's serializer leaves padding bytes (after a string, before an 8-byte field)
    uninitialised, so serializing the same message twice can give different bytes. The bags in
    bags/ must be bit-for-bit reproducible, so the writer passes messages through this.
    Classic (XCDR1) little- or big-endian CDR as rmw_fastrtps writes it.

    :raises MessageTypeError: when the bytes do not fit the type's layout
    """
    from rosidl_parser import definition as d
    buf = bytearray(data)
    if len(buf) < _CDR_ORIGIN:
        raise MessageTypeError(f'{len(buf)} B is too short for a CDR message')
    little = buf[1] & 1 == 1
    buf[2:4] = b'\x00\x00'                  # encapsulation options: unused, zero
    pos = _CDR_ORIGIN

    def need(n):
        if pos + n > len(buf):
            raise MessageTypeError(f'CDR data of {msg_class.__name__} ends at {len(buf)} B, '
                                   f'needs {pos + n}')

    def align(n):
        nonlocal pos
        pad = (-(pos - _CDR_ORIGIN)) % n
        need(pad)
        buf[pos:pos + pad] = bytes(pad)
        pos += pad

    def u32():
        nonlocal pos
        align(4)
        need(4)
        value = int.from_bytes(buf[pos:pos + 4], 'little' if little else 'big')
        pos += 4
        return value

    def walk(slot):
        nonlocal pos
        if isinstance(slot, d.BasicType):
            size = _BASIC_SIZES[slot.typename]
            align(size)
            need(size)
            pos += size
        elif isinstance(slot, d.AbstractWString):
            n = u32()
            need(2 * n)
            pos += 2 * n
        elif isinstance(slot, d.AbstractString):
            n = u32()
            need(n)
            pos += n
        elif isinstance(slot, d.NamespacedType):
            cls = message_class('/'.join(slot.namespaces[:1] + [slot.name]))
            for member in cls.SLOT_TYPES:
                walk(member)
        elif isinstance(slot, (d.Array, d.AbstractSequence)):
            count = slot.size if isinstance(slot, d.Array) else u32()
            inner = slot.value_type
            if isinstance(inner, d.BasicType):
                size = _BASIC_SIZES[inner.typename]
                if count:
                    align(size)
                need(size * count)
                pos += size * count
            else:
                for _ in range(count):
                    walk(inner)
        else:
            raise MessageTypeError(f'{msg_class.__name__}: cannot walk CDR type {slot!r}')

    for member in msg_class.SLOT_TYPES:
        walk(member)
    buf[pos:] = bytes(len(buf) - pos)        # trailing padding, if any
    return bytes(buf)
