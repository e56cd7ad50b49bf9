"""BagWriter: write a rosbag2-layout MCAP file (the layout is described in bag_format)."""

from __future__ import annotations

import os
import pathlib
import time
from typing import Any, Callable, Iterable

from mcap.writer import IndexType, Writer

from weld_bags import message_types
from weld_bags.bag_format import (COMPRESSION, DEFAULT_CHUNK_SIZE, LIBRARY, MESSAGE_ENCODING,
                                  METADATA_KEY, METADATA_NAME, METADATA_VERSION, PROFILE,
                                  RecordedQos, SCHEMA_ENCODING, TopicInfo, emit_yaml,
                                  metadata_node, serialize_qos_profiles)
from weld_bags.errors import BagError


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
    :param overwrite: replace an existing file at path (False: refuse it with a BagError)
    """

    def __init__(self, path: str | os.PathLike, compression: str = 'zstd',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, flush_interval: float | None = None,
                 metadata_version: int = METADATA_VERSION, ros_distro: str | None = None,
                 library: str = LIBRARY, clock: Callable[[], float] = time.monotonic,
                 overwrite: bool = True):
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
            self._file = open(self.path, 'wb' if overwrite else 'xb')
        except FileExistsError:
            raise BagError(f'bag {self.path} already exists; not overwriting it (choose '
                           'another name, or ask for overwrite)') from None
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
