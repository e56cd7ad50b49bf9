"""BagReader: read rosbag2 MCAP files (ours, rosbag2's), skip corrupt records, recover cut bags."""

from __future__ import annotations

import dataclasses
import io
import os
import pathlib
import struct
from typing import Any, Callable, Iterable, Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from weld_bags import message_types
from weld_bags.bag_format import (MCAP_MAGIC, METADATA_KEY, METADATA_NAME, PROFILE, TopicInfo,
                                  parse_bag_metadata, parse_qos_profiles)
from weld_bags.errors import BagError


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
        self.skipped_records = 0                 # corrupt records skipped by the last pass
        self.skipped_bytes = 0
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
        self.skipped_records = 0
        self.skipped_bytes = 0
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
                    # Its length field is intact (it fits in the file), so the records after
                    # it can still be read: skip this one, say so once per pass.
                    self.skipped_records += 1
                    self.skipped_bytes += 9 + length
                    if self.skipped_records == 1:
                        self.warn(f'{self.path.name}: skipping a corrupt {_opname(opcode)} '
                                  f'of {length} B at byte {offset} ({type(exc).__name__}: '
                                  f'{exc}); reading the intact records after it')
                    offset += 9 + length
                    continue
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
