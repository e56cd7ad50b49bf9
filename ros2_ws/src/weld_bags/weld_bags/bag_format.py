"""MCAP bags laid out as rosbag2 (Jazzy, storage plugin ``mcap``) writes them, and a reader.

Pure core: no node code. It uses the ``mcap`` package for the container, ``rclpy.serialization``
for CDR and ``rclpy.qos`` only to convert QoS profiles.

What a file written here holds, record by record, as ``rosbag2_storage_mcap`` does:

- Header: profile ``ros2``; library names this writer.
- A ``rosbag2`` Metadata record right after the header (the bag metadata at open: no topics,
  start time = max int64) and another one with the final metadata just before the summary. Its
  one key ``serialized_metadata`` holds the ``BagMetadata`` YAML (version 9 by default; 8 for
  Iron-style bags), emitted in yaml-cpp's block style.
- Per type a Schema (encoding ``ros2msg``, the full definition text with ``====``/``MSG:``
  dependency blocks, see ``message_types.message_definition``), per topic a Channel (message
  encoding ``cdr``; metadata ``offered_qos_profiles``, the YAML list rosbag2 writes, and
  ``topic_type_hash``).
- Messages in chunks (zstd, lz4 or none), log time = receive time [ns], publish time = send time,
  sequence 0, message indexes, then the summary: schemas, channels, statistics, chunk and
  metadata indexes, summary offsets and footer.

The reader walks the file record by record. A corrupt record (bad CRC, undecodable chunk) whose
length still fits in the file is skipped with one warning and the intact records after it are
read (``BagReader.skipped_records``); a truncated file yields every message up to the last
intact chunk and then says where and why it stopped (``BagReader.stop_reason``); ``recover()``
rewrites what is intact as a complete bag (what ``mcap recover`` does); a file that is not MCAP
raises ``BagError``; a message type that cannot be imported is skipped with
one warning (``read_messages``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Iterable

import yaml
from mcap.writer import CompressionType, __version__ as MCAP_VERSION

from weld_bags.errors import BagError

MCAP_MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
# The writer's name as bags/ were written with it (kept so that `make bags` stays bit for bit).
LIBRARY = f'weld_perception rosbag2_mcap (mcap-python {MCAP_VERSION})'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
METADATA_NAME = 'rosbag2'
METADATA_KEY = 'serialized_metadata'
METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
DEFAULT_CHUNK_SIZE = 768 * 1024          # [B] rosbag2_storage_mcap's (libmcap's) default
INT64_MAX = 2 ** 63 - 1
INFINITE = (9223372036, 854775807)       # [s, ns] RMW_DURATION_INFINITE as rmw reports it
COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
               'none': CompressionType.NONE, '': CompressionType.NONE}

# rmw QoS enum values (as rclpy.qos and rmw/types.h define them) <-> rmw's policy strings
HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
               4: 'best_available'}
DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
              4: 'best_available'}
LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
              4: 'unknown', 5: 'best_available'}


# --------------------------------------------------------------------------------------------
# QoS as recorded in offered_qos_profiles

@dataclasses.dataclass(frozen=True)
class RecordedQos:
    """One offered QoS profile as rosbag2 stores it (rmw enum values, durations as sec/nsec)."""

    history: int = 3                      # rmw_qos_history_policy_t; 3 = unknown
    depth: int = 0
    reliability: int = 1                  # 1 reliable, 2 best effort
    durability: int = 2                   # 1 transient local, 2 volatile
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: int = 1                   # 1 automatic
    liveliness_lease_duration: tuple[int, int] = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def to_yaml_node(self, version: int = METADATA_VERSION) -> dict:
        """The mapping rosbag2 emits for this profile (enum ints before version 9)."""
        def enum(table, value):
            return int(value) if version < 9 else table.get(int(value), 'unknown')

        def dur(value):
            return {'sec': int(value[0]), 'nsec': int(value[1])}
        return {'history': enum(HISTORY, self.history), 'depth': int(self.depth),
                'reliability': enum(RELIABILITY, self.reliability),
                'durability': enum(DURABILITY, self.durability),
                'deadline': dur(self.deadline), 'lifespan': dur(self.lifespan),
                'liveliness': enum(LIVELINESS, self.liveliness),
                'liveliness_lease_duration': dur(self.liveliness_lease_duration),
                'avoid_ros_namespace_conventions': bool(self.avoid_ros_namespace_conventions)}

    @classmethod
    def from_yaml_node(cls, node: dict) -> 'RecordedQos':
        """Parse one profile; enums may be ints (version <= 8) or strings (version 9)."""
        def enum(table, value, field):
            if isinstance(value, bool):
                raise BagError(f'QoS {field}: {value!r} is not a policy')
            if isinstance(value, int):
                return value
            for k, name in table.items():
                if name == str(value):
                    return k
            raise BagError(f'QoS {field}: unknown policy {value!r}; known: '
                           f'{sorted(table.values())}')

        def dur(value, field):
            try:
                return (int(value['sec']), int(value['nsec']))
            except (KeyError, TypeError, ValueError):
                raise BagError(f'QoS {field}: {value!r} is not a {{sec, nsec}} duration') from None
        if not isinstance(node, dict):
            raise BagError(f'QoS profile {node!r} is not a mapping')
        try:
            return cls(history=enum(HISTORY, node['history'], 'history'),
                       depth=int(node.get('depth', 0)),
                       reliability=enum(RELIABILITY, node['reliability'], 'reliability'),
                       durability=enum(DURABILITY, node['durability'], 'durability'),
                       deadline=dur(node['deadline'], 'deadline'),
                       lifespan=dur(node['lifespan'], 'lifespan'),
                       liveliness=enum(LIVELINESS, node['liveliness'], 'liveliness'),
                       liveliness_lease_duration=dur(node['liveliness_lease_duration'],
                                                     'liveliness_lease_duration'),
                       avoid_ros_namespace_conventions=bool(
                           node.get('avoid_ros_namespace_conventions', False)))
        except KeyError as exc:
            raise BagError(f'QoS profile lacks {exc.args[0]!r}: {node!r}') from None

    @classmethod
    def from_profile(cls, profile: Any, as_offered: bool = False) -> 'RecordedQos':
        """From an rclpy QoSProfile.

        :param as_offered: describe it as DDS discovery reports a publisher with this profile
            (what ``ros2 bag record`` stores): history unknown, depth 0, unspecified durations
            infinite
        """
        def dur(d):
            ns = int(d.nanoseconds)
            if ns == 0 and as_offered:
                return INFINITE
            if ns >= INT64_MAX:
                return INFINITE
            return (ns // 1_000_000_000, ns % 1_000_000_000)
        liveliness = int(profile.liveliness)
        if as_offered and liveliness == 0:
            liveliness = 1
        return cls(history=3 if as_offered else int(profile.history),
                   depth=0 if as_offered else int(profile.depth),
                   reliability=int(profile.reliability), durability=int(profile.durability),
                   deadline=dur(profile.deadline), lifespan=dur(profile.lifespan),
                   liveliness=liveliness,
                   liveliness_lease_duration=dur(profile.liveliness_lease_duration),
                   avoid_ros_namespace_conventions=bool(
                       profile.avoid_ros_namespace_conventions))

    def to_profile(self, default_depth: int = 10) -> Any:
        """An rclpy QoSProfile to publish with: recorded reliability, durability, lifespan and
        deadline; keep-last history (depth default_depth when the offer did not say)."""
        from rclpy.duration import Duration
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                               ReliabilityPolicy)

        def dur(value):
            if tuple(value) == INFINITE or value[0] >= 2 ** 31 - 1:
                return Duration()                 # unspecified = infinite for rmw
            return Duration(seconds=value[0], nanoseconds=value[1])
        history = HistoryPolicy.KEEP_ALL if self.history == 2 else HistoryPolicy.KEEP_LAST
        reliability = (ReliabilityPolicy(self.reliability) if self.reliability in (1, 2)
                       else ReliabilityPolicy.RELIABLE)
        durability = (DurabilityPolicy(self.durability) if self.durability in (1, 2)
                      else DurabilityPolicy.VOLATILE)
        liveliness = (LivelinessPolicy(self.liveliness) if self.liveliness in (1, 3)
                      else LivelinessPolicy.SYSTEM_DEFAULT)
        return QoSProfile(history=history, depth=self.depth if self.depth > 0 else default_depth,
                          reliability=reliability, durability=durability,
                          deadline=dur(self.deadline), lifespan=dur(self.lifespan),
                          liveliness=liveliness,
                          liveliness_lease_duration=dur(self.liveliness_lease_duration),
                          avoid_ros_namespace_conventions=self.avoid_ros_namespace_conventions)


def serialize_qos_profiles(profiles: Iterable[RecordedQos], version: int = METADATA_VERSION
                           ) -> str:
    """The offered_qos_profiles text rosbag2 writes (yaml-cpp Dump of the profile list)."""
    return emit_yaml([p.to_yaml_node(version) for p in profiles])


def parse_qos_profiles(text: str) -> list[RecordedQos]:
    """Parse offered_qos_profiles text of any metadata version ('' -> [])."""
    if not text or not text.strip():
        return []
    try:
        nodes = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f'offered_qos_profiles is not YAML: {exc}') from None
    if nodes is None:
        return []
    if not isinstance(nodes, list):
        raise BagError(f'offered_qos_profiles is not a list: {text[:80]!r}')
    return [RecordedQos.from_yaml_node(n) for n in nodes]


# --------------------------------------------------------------------------------------------
# yaml-cpp block-style emitter (the exact text rosbag2's YAML::Dump produces for its metadata)

_PLAIN_UNSAFE_START = set('-?:,[]{}#&*!|>\'"%@` ')
_YAML_SPECIAL = {'', '~', 'null', 'Null', 'NULL', 'true', 'True', 'TRUE', 'false', 'False',
                 'FALSE', 'yes', 'Yes', 'YES', 'no', 'No', 'NO', 'on', 'On', 'ON', 'off', 'Off',
                 'OFF', 'y', 'Y', 'n', 'N'}


def _scalar(value: Any) -> str:
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    needs_quotes = (text in _YAML_SPECIAL or text[0] in _PLAIN_UNSAFE_START
                    or text[-1] == ' ' or ': ' in text or ' #' in text or '\n' in text
                    or '\t' in text or text.endswith(':'))
    if not needs_quotes:
        try:
            float(text)
            needs_quotes = True
        except ValueError:
            pass
    if not needs_quotes:
        return text
    escaped = (text.replace('\\', '\\\\').replace('"', '\\"').replace('\n', '\\n')
               .replace('\t', '\\t'))
    return f'"{escaped}"'


def _emit_lines(value: Any) -> list[str]:
    if isinstance(value, dict):
        lines = []
        for key, item in value.items():
            if isinstance(item, dict) and item:
                lines.append(f'{key}:')
                lines += ['  ' + line for line in _emit_lines(item)]
            elif isinstance(item, dict) or item is None:
                lines.append(f'{key}: ~')
            elif isinstance(item, list) and item:
                lines.append(f'{key}:')
                lines += ['  ' + line for line in _emit_lines(item)]
            elif isinstance(item, list):
                lines += [f'{key}:', '  []']
            else:
                lines.append(f'{key}: {_scalar(item)}')
        return lines
    if isinstance(value, list):
        lines = []
        for item in value:
            sub = _emit_lines(item) if isinstance(item, (dict, list)) and item else \
                [_scalar(item) if not isinstance(item, (dict, list)) else
                 ('[]' if isinstance(item, list) else '~')]
            lines.append('- ' + sub[0])
            lines += ['  ' + line for line in sub[1:]]
        return lines
    return [_scalar(value)]


def emit_yaml(value: Any) -> str:
    """yaml-cpp's YAML::Dump block style: 2-space indent, no trailing newline."""
    return '\n'.join(_emit_lines(value))


# --------------------------------------------------------------------------------------------
# bag metadata

@dataclasses.dataclass
class TopicInfo:
    """One topic of a bag."""

    name: str
    type: str                                   # 'pkg/msg/Type'
    serialization_format: str = MESSAGE_ENCODING
    offered_qos_profiles: list[RecordedQos] = dataclasses.field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0
    definition: str = ''                        # ros2msg schema text
    channel_id: int = 0


def metadata_node(version: int, file_name: str, topics: list[TopicInfo], start_ns: int | None,
                  end_ns: int | None, message_count: int, ros_distro: str,
                  compression_format: str = '', compression_mode: str = '',
                  custom_data: dict | None = None) -> dict:
    """The BagMetadata mapping in rosbag2's key order (what goes into serialized_metadata)."""
    starting = INT64_MAX if start_ns is None else int(start_ns)
    duration = 0 if start_ns is None or end_ns is None else int(end_ns - start_ns)
    topic_nodes = []
    for t in topics:
        qos = ([p.to_yaml_node(version) for p in t.offered_qos_profiles] if version >= 9
               else serialize_qos_profiles(t.offered_qos_profiles, version))
        topic_nodes.append({'topic_metadata': {
            'name': t.name, 'type': t.type, 'serialization_format': t.serialization_format,
            'offered_qos_profiles': qos, 'type_description_hash': t.type_description_hash},
            'message_count': int(t.message_count)})
    return {
        'version': int(version),
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': starting},
        'message_count': int(message_count),
        'topics_with_message_count': topic_nodes,
        'compression_format': compression_format,
        'compression_mode': compression_mode,
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': starting},
                   'duration': {'nanoseconds': duration}, 'message_count': int(message_count)}],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def parse_bag_metadata(text: str) -> dict:
    """Parse serialized_metadata (or a metadata.yaml) into a plain dict with ``topics``.

    ``topics`` maps topic name -> TopicInfo (offered QoS parsed for every version).
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f'rosbag2 metadata is not YAML: {exc}') from None
    if isinstance(data, dict) and 'rosbag2_bagfile_information' in data:
        data = data['rosbag2_bagfile_information']
    if not isinstance(data, dict) or 'version' not in data:
        raise BagError(f'rosbag2 metadata has no version: {str(text)[:80]!r}')
    topics = {}
    for entry in data.get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata', {})
        qos = meta.get('offered_qos_profiles', '')
        profiles = (parse_qos_profiles(qos) if isinstance(qos, str)
                    else [RecordedQos.from_yaml_node(n) for n in (qos or [])])
        topics[meta.get('name', '')] = TopicInfo(
            name=meta.get('name', ''), type=meta.get('type', ''),
            serialization_format=meta.get('serialization_format', MESSAGE_ENCODING),
            offered_qos_profiles=profiles,
            type_description_hash=meta.get('type_description_hash', '') or '',
            message_count=int(entry.get('message_count', 0)))
    data = dict(data)
    data['topics'] = topics
    return data
