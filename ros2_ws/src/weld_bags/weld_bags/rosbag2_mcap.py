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

The reader walks the file record by record. A truncated or corrupt file yields every message up
to the last intact chunk and then says where and why it stopped (``BagReader.stop_reason``); a
file that is not MCAP raises ``BagError``; a message type that cannot be imported is skipped with
one warning (``read_messages``).
"""

from __future__ import annotations

import dataclasses
import io
import os
import pathlib
import struct
import time
from typing import Any, Callable, Iterable, Iterator

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer, __version__ as MCAP_VERSION

from weld_bags import message_types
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


# --------------------------------------------------------------------------------------------
# writer

class BagWriter:
    """Write a rosbag2-layout MCAP file.

    :param path: the .mcap file to create (its parent folder must exist)
    :param compression: chunk compression, 'zstd', 'lz4' or 'none'
    :param chunk_size: [B] a chunk is written once it holds more than this
    :param flush_interval: [s] also write the open chunk and flush the file when it is this old
        (a killed recorder then loses at most this much); None = only by size (deterministic)
    :param metadata_version: 9 (Jazzy) or 8 (Iron) layout of the rosbag2 metadata
    :param ros_distro: stored in the metadata; default $ROS_DISTRO, else 'jazzy'
    :param library: the MCAP header's library string
    :param clock: wall-clock function [s] for flush_interval (tests pass a fake one)
    """

    def __init__(self, path: str | os.PathLike, compression: str = 'zstd',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, flush_interval: float | None = None,
                 metadata_version: int = METADATA_VERSION, ros_distro: str | None = None,
                 library: str = LIBRARY, clock: Callable[[], float] = time.monotonic):
        if compression not in COMPRESSION:
            raise BagError(f'compression {compression!r}: use one of zstd, lz4, none')
        if metadata_version not in (8, 9):
            raise BagError(f'metadata_version {metadata_version!r}: rosbag2 layouts 8 and 9 '
                           'are supported')
        if chunk_size <= 0:
            raise BagError(f'chunk_size {chunk_size!r} B must be positive')
        self.path = pathlib.Path(path)
        self.compression = compression
        self.metadata_version = metadata_version
        self.ros_distro = ros_distro if ros_distro is not None else \
            os.environ.get('ROS_DISTRO', '') or 'jazzy'
        self._flush_interval = flush_interval
        self._clock = clock
        try:
            self._file = open(self.path, 'wb')
        except OSError as exc:
            raise BagError(f'cannot create bag {self.path}: {exc.strerror}') from None
        # no attachment index: rosbag2 writes no attachments, and libmcap leaves the empty
        # group out of the summary
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=COMPRESSION[compression],
                              index_types=IndexType.CHUNK | IndexType.MESSAGE
                              | IndexType.METADATA)
        self._writer.start(profile=PROFILE, library=library)
        self._topics: dict[str, TopicInfo] = {}
        self._schemas: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self.message_count = 0
        self._pending = 0
        self._chunk_opened = clock()
        self._closed = False
        self._writer.add_metadata(METADATA_NAME, {METADATA_KEY: self._metadata_text()})
        self._file.flush()

    # -- topics
    def add_topic(self, topic: str, type_name: str,
                  offered_qos_profiles: Iterable[RecordedQos] | None = None,
                  definition: str | None = None, type_hash: str | None = None,
                  serialization_format: str = MESSAGE_ENCODING) -> TopicInfo:
        """Declare a topic (Schema once per type, then its Channel).

        :param definition: ros2msg text; default from the installed .msg files
        :param type_hash: RIHS01 hash; default from the installed .json file ('' if none)
        """
        self._check_open()
        if topic in self._topics:
            return self._topics[topic]
        if not topic.startswith('/'):
            raise BagError(f'topic {topic!r} must be an absolute name (start with /)')
        type_name = message_types.canonical_type_name(type_name)
        if definition is None:
            definition = message_types.message_definition(type_name)
        if type_hash is None:
            type_hash = message_types.type_hash(type_name)
        profiles = list(offered_qos_profiles or [])
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=SCHEMA_ENCODING, data=definition.encode())
        channel_meta = {'offered_qos_profiles': serialize_qos_profiles(profiles,
                                                                       self.metadata_version),
                        'topic_type_hash': type_hash}
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=serialization_format,
            schema_id=self._schemas[type_name], metadata=channel_meta)
        info = TopicInfo(name=topic, type=type_name, serialization_format=serialization_format,
                         offered_qos_profiles=profiles, type_description_hash=type_hash,
                         definition=definition, channel_id=channel_id)
        self._topics[topic] = info
        return info

    @property
    def topics(self) -> dict[str, TopicInfo]:
        return dict(self._topics)

    # -- messages
    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message.

        :param log_time_ns: receive time [ns since the epoch]
        :param publish_time_ns: send time [ns]; default = log_time_ns
        """
        self._check_open()
        info = self._topics.get(topic)
        if info is None:
            raise BagError(f'{self.path}: topic {topic!r} was not added (add_topic first); '
                           f'known: {sorted(self._topics)}')
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise BagError(f'{self.path}: log time {log_time_ns} ns on {topic} is negative')
        before = self._file.tell()
        self._writer.add_message(channel_id=info.channel_id, log_time=log_time_ns,
                                 data=bytes(data),
                                 publish_time=log_time_ns if publish_time_ns is None
                                 else int(publish_time_ns), sequence=0)
        info.message_count += 1
        self.message_count += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns,
                                                                        log_time_ns)
        self._end_ns = log_time_ns if self._end_ns is None else max(self._end_ns, log_time_ns)
        if self._file.tell() != before:            # a chunk went out: make it reach the disk
            self._file.flush()
            self._pending = 0
            self._chunk_opened = self._clock()
        else:
            self._pending += 1
        self.maybe_flush()

    def write_message(self, topic: str, msg: Any, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
        """Serialize a message object with rclpy.serialization and append it.

        The CDR padding bytes (which rclpy leaves uninitialised) are zeroed, so the same
        messages always give the same file.
        """
        from rclpy.serialization import serialize_message
        data = message_types.zero_cdr_padding(serialize_message(msg), type(msg))
        self.write(topic, data, log_time_ns, publish_time_ns)

    def maybe_flush(self) -> bool:
        """Write the open chunk if flush_interval has passed since it began; True if it did."""
        if (self._flush_interval is not None and self._pending
                and self._clock() - self._chunk_opened >= self._flush_interval):
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Write the open chunk and flush the file (the bag is then readable up to here)."""
        self._check_open()
        self._writer.flush()
        self._pending = 0
        self._chunk_opened = self._clock()

    def bytes_written(self) -> int:
        return self._file.tell()

    def _metadata_text(self, final: bool = False) -> str:
        """serialized_metadata: at open (no topics, start = max int64, as rosbag2) or final."""
        if not final:
            return emit_yaml(metadata_node(self.metadata_version, self.path.name, [], None, None,
                                           0, self.ros_distro))
        return emit_yaml(metadata_node(self.metadata_version, self.path.name,
                                       list(self._topics.values()), self._start_ns,
                                       self._end_ns, self.message_count, self.ros_distro))

    def close(self) -> None:
        """Write the final rosbag2 metadata, the summary and the footer; close the file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.flush()                  # the last chunk goes before the metadata
            self._writer.add_metadata(METADATA_NAME,
                                      {METADATA_KEY: self._metadata_text(final=True)})
            self._writer.finish()
        finally:
            self._file.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self):
        if self._closed:
            raise BagError(f'{self.path} is already closed')

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# reader

@dataclasses.dataclass
class BagMessage:
    """One message as stored: CDR bytes and times."""

    topic: str
    type: str
    data: bytes
    log_time_ns: int                  # [ns] receive time
    publish_time_ns: int              # [ns] send time
    channel_id: int


_RECORD_HEADER = struct.Struct('<BQ')


def resolve_bag_path(path: str | os.PathLike) -> pathlib.Path:
    """The .mcap file of a bag: the path itself, or the one .mcap inside a rosbag2 bag folder."""
    path = pathlib.Path(path)
    if path.is_dir():
        files = sorted(path.glob('*.mcap'))
        if len(files) != 1:
            raise BagError(f'{path} is a folder with {len(files)} .mcap files '
                           f'({", ".join(f.name for f in files) or "none"}); pass one file')
        return files[0]
    return path


class BagReader:
    """Read a rosbag2 MCAP file (ours, or one ``ros2 bag record -s mcap`` wrote).

    Opening reads the header and, when the file is complete, its summary (topics, counts, time
    range). ``messages()`` walks the data section in file order; if the file ends early or a
    record is corrupt, it stops there and ``stop_reason`` says where and why.

    :param on_warning: called with each warning text (default: collected in ``warnings``)
    """

    def __init__(self, path: str | os.PathLike, on_warning: Callable[[str], None] | None = None):
        self.path = resolve_bag_path(path)
        self.warnings: list[str] = []
        self._on_warning = on_warning
        try:
            self.size = self.path.stat().st_size
            with open(self.path, 'rb') as f:
                head = f.read(len(MCAP_MAGIC))
        except OSError as exc:
            raise BagError(f'cannot open bag {self.path}: {exc.strerror}') from None
        if head != MCAP_MAGIC:
            hint = (' (an SQLite bag: convert it, or record with -s mcap)'
                    if head.startswith(b'SQLite f') else '')
            raise BagError(f'{self.path} is not an MCAP file: it starts with {head[:8]!r}, '
                           f'not the MCAP magic{hint}')
        self.profile = ''
        self.library = ''
        self.metadata: dict | None = None
        self.stop_reason: str | None = None
        self.stop_offset: int | None = None
        self.complete = False
        self._topics: dict[str, TopicInfo] = {}
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.message_count: int | None = None
        self._read_header_and_summary()

    def warn(self, text: str) -> None:
        self.warnings.append(text)
        if self._on_warning is not None:
            self._on_warning(text)

    # -- structure
    def _read_header_and_summary(self) -> None:
        from mcap.reader import make_reader
        with open(self.path, 'rb') as f:
            try:
                f.seek(len(MCAP_MAGIC))
                opcode, length = _RECORD_HEADER.unpack(f.read(9))
                if opcode != Opcode.HEADER:
                    raise BagError(f'{self.path}: first record has opcode {opcode:#x}, '
                                   'not an MCAP header')
                header = Header.read(ReadDataStream(io.BytesIO(f.read(length))))
                self.profile, self.library = header.profile, header.library
            except (struct.error, McapError, EOFError) as exc:
                raise BagError(f'{self.path}: MCAP header unreadable ({exc!r})') from None
            try:
                f.seek(0)
                summary = make_reader(f).get_summary()
            except Exception:                      # truncated: no footer / summary to trust
                summary = None
            if summary is not None and summary.statistics is not None:
                self.complete = True
                self._schemas.update(summary.schemas)
                for cid, ch in summary.channels.items():
                    self._add_channel(ch, summary.statistics.channel_message_counts.get(cid, 0))
                st = summary.statistics
                self.message_count = st.message_count
                if st.message_count:
                    self.start_ns, self.end_ns = st.message_start_time, st.message_end_time
                # the final rosbag2 metadata record, via the metadata index
                for index in summary.metadata_indexes:
                    if index.name == METADATA_NAME:
                        f.seek(index.offset)
                        opcode, length = _RECORD_HEADER.unpack(f.read(9))
                        rec = Metadata.read(ReadDataStream(io.BytesIO(f.read(length))))
                        self._take_metadata(rec)
        if self.profile != PROFILE:
            self.warn(f'{self.path}: MCAP profile is {self.profile!r}, not {PROFILE!r}; '
                      'reading it as a ROS 2 bag anyway')

    def _take_metadata(self, rec: Metadata) -> None:
        if rec.name != METADATA_NAME:
            return
        text = rec.metadata.get(METADATA_KEY)
        if text:
            try:
                self.metadata = parse_bag_metadata(text)
            except BagError as exc:
                self.warn(f'{self.path}: rosbag2 metadata record unreadable: {exc}')
        elif self.metadata is None:
            # Humble-era bags: a rosbag2 record with only ROS_DISTRO; offered QoS are v8 ints
            self.metadata = {'version': 8, 'ros_distro': rec.metadata.get('ROS_DISTRO', ''),
                             'topics': {}}

    def _add_channel(self, ch: Channel, count: int | None = None) -> None:
        self._channels[ch.id] = ch
        schema = self._schemas.get(ch.schema_id)
        try:
            profiles = parse_qos_profiles(ch.metadata.get('offered_qos_profiles', ''))
        except BagError as exc:
            self.warn(f'{self.path}: topic {ch.topic}: {exc}; using default QoS')
            profiles = []
        info = self._topics.get(ch.topic)
        if info is None:
            info = TopicInfo(name=ch.topic, type=schema.name if schema else '',
                             serialization_format=ch.message_encoding,
                             offered_qos_profiles=profiles,
                             type_description_hash=ch.metadata.get('topic_type_hash', ''),
                             definition=schema.data.decode(errors='replace') if schema else '',
                             channel_id=ch.id)
            self._topics[ch.topic] = info
        if count is not None:
            info.message_count += count

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics known so far: all of them for a complete file; for a truncated one, those
        whose channel record has been read (call ``scan()`` to read them all)."""
        return dict(self._topics)

    @property
    def metadata_version(self) -> int | None:
        return None if self.metadata is None else int(self.metadata.get('version', 0))

    def scan(self) -> 'BagReader':
        """Read the whole data section once (for a truncated file: topics, counts, times)."""
        if not self.complete:
            counts: dict[str, int] = {}
            start = end = None
            n = 0
            for m in self.messages():
                counts[m.topic] = counts.get(m.topic, 0) + 1
                start = m.log_time_ns if start is None else min(start, m.log_time_ns)
                end = m.log_time_ns if end is None else max(end, m.log_time_ns)
                n += 1
            for name, info in self._topics.items():
                info.message_count = counts.get(name, 0)
            self.start_ns, self.end_ns, self.message_count = start, end, n
        return self

    # -- messages
    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages in file order (= receive order for rosbag2 and our writer).

        :param topics: only these topics (None = all)
        :param start_ns: [ns] skip messages logged before this time
        :param end_ns: [ns] skip messages logged at or after this time
        """
        wanted = None if topics is None else set(topics)
        self.stop_reason = None
        self.stop_offset = None
        with open(self.path, 'rb') as f:
            f.seek(len(MCAP_MAGIC))
            offset = len(MCAP_MAGIC)
            while True:
                head = f.read(9)
                if len(head) == 0:
                    self._stop(offset, 'the file ends without a footer (truncated)')
                    return
                if len(head) < 9:
                    self._stop(offset, f'a record header is cut off after {len(head)} of 9 B '
                                       '(truncated)')
                    return
                opcode, length = _RECORD_HEADER.unpack(head)
                if length > self.size - offset - 9:
                    self._stop(offset, f'record {_opname(opcode)} of {length} B runs past the '
                                       f'end of the {self.size} B file (truncated)')
                    return
                payload = f.read(length)
                try:
                    records = self._parse(opcode, payload)
                except Exception as exc:       # corrupt record: zstd/lz4/CRC/struct errors
                    self._stop(offset, f'record {_opname(opcode)} of {length} B is corrupt '
                                       f'({type(exc).__name__}: {exc})')
                    return
                offset += 9 + length
                for rec in records:
                    if isinstance(rec, Message):
                        ch = self._channels.get(rec.channel_id)
                        if ch is None:
                            continue
                        if wanted is not None and ch.topic not in wanted:
                            continue
                        if start_ns is not None and rec.log_time < start_ns:
                            continue
                        if end_ns is not None and rec.log_time >= end_ns:
                            continue
                        yield BagMessage(topic=ch.topic, type=self._topics[ch.topic].type,
                                         data=rec.data, log_time_ns=rec.log_time,
                                         publish_time_ns=rec.publish_time, channel_id=ch.id)
                    elif isinstance(rec, Schema):
                        self._schemas.setdefault(rec.id, rec)
                    elif isinstance(rec, Channel):
                        if rec.id not in self._channels:
                            self._add_channel(rec)
                    elif isinstance(rec, Metadata):
                        if not self.complete:
                            self._take_metadata(rec)
                if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                    return

    def _stop(self, offset: int, reason: str) -> None:
        self.stop_offset = offset
        self.stop_reason = f'{self.path.name}: stopped at byte {offset} of {self.size}: {reason}'
        self.warn(self.stop_reason)

    @staticmethod
    def _parse(opcode: int, payload: bytes) -> list:
        stream = ReadDataStream(io.BytesIO(payload))
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            if chunk.compression not in ('', 'zstd', 'lz4'):
                raise BagError(f'unknown chunk compression {chunk.compression!r}')
            return breakup_chunk(chunk, validate_crc=True)     # CRC checked when not 0
        if opcode == Opcode.MESSAGE:
            return [Message.read(stream, len(payload))]
        if opcode == Opcode.SCHEMA:
            return [Schema.read(stream)]
        if opcode == Opcode.CHANNEL:
            return [Channel.read(stream)]
        if opcode == Opcode.METADATA:
            return [Metadata.read(stream)]
        return []

    def read_messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                      end_ns: int | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(BagMessage, deserialized message) pairs; a type that cannot be imported is
        skipped with one warning per type, a message that does not deserialize with one
        warning per topic."""
        from rclpy.serialization import deserialize_message
        classes: dict[str, type | None] = {}
        bad_topics: set[str] = set()
        for m in self.messages(topics, start_ns, end_ns):
            if m.type not in classes:
                try:
                    classes[m.type] = message_types.message_class(m.type)
                except message_types.MessageTypeError as exc:
                    classes[m.type] = None
                    self.warn(f'skipping topic {m.topic} (and any other of type {m.type}): '
                              f'{exc}')
            cls = classes[m.type]
            if cls is None:
                continue
            try:
                yield m, deserialize_message(m.data, cls)
            except Exception as exc:            # rclpy raises bare RuntimeError-ish errors
                if m.topic not in bad_topics:
                    bad_topics.add(m.topic)
                    self.warn(f'{m.topic}: a {len(m.data)} B message does not deserialize '
                              f'as {m.type} ({exc}); skipping such messages')


def _opname(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f'opcode {opcode:#x}'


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
