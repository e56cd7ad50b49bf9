"""bag_recorder: record topics of a running graph into a rosbag2-layout MCAP file.

    bag_recorder -o OUT.mcap --topics T [T ...]      # or --all
                 [--compression zstd|lz4|none] [--chunk-size B] [--flush-interval S]

Like ``ros2 bag record -s mcap``: messages are taken as raw CDR bytes (no deserialization) with
the receive time as log time and the publisher's source time as publish time; each topic's
channel keeps the QoS its publishers offer. The subscription asks for what every publisher can
give (reliable only if all offer reliable, transient local only if all do), as rosbag2 does.
Topics that appear later are picked up (the graph is looked at every ``discovery_period``).
Ctrl-C or SIGTERM closes the file properly (final metadata, summary, footer). The open chunk is
written out at least every ``flush_interval``, so a killed recorder leaves a file readable up
to its last complete chunk.

``TopicRecorder`` does the work on any node, so an entry script can record from its own node::

    recorder = TopicRecorder(node, 'run.mcap', all_topics=True)
    node.create_timer(0.5, recorder.poll)
    ...
    recorder.close()
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
from typing import Iterable

from rclpy.node import Node
from rclpy.parameter import Parameter
from weld_node.node_runner import declare_parameters, run_node

from weld_bags import message_types
from weld_bags.bag_format import COMPRESSION, RecordedQos
from weld_bags.bag_writer import BagWriter
from weld_bags.errors import BagError
from weld_bags.node_parameters import BAG_RECORDER
from weld_bags.playback import split_ros_args

NODE_NAME = 'bag_recorder'


def subscription_qos(offers: list[RecordedQos]):
    """The QoS to subscribe with so that every offering publisher connects (rosbag2's rule)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                   for o in offers)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def _hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


class TopicRecorder:
    """Record topics seen by a node into one MCAP file.

    :param node: the node whose graph view and subscriptions are used
    :param output: the .mcap file to write (parent folders are created)
    :param topics: topic names to record (recorded as soon as a publisher appears)
    :param all_topics: record every topic except hidden ones (a name part starting with _)
    :param exclude: topics never to record
    :param overwrite: replace an existing output file (default: refuse it)
    """

    # The defaults are the bag_recorder node's (its parameter table), written once.
    def __init__(self, node: Node, output: str | pathlib.Path, topics: Iterable[str] = (),
                 all_topics: bool = BAG_RECORDER['all'].default,
                 compression: str = BAG_RECORDER['compression'].default,
                 chunk_size: int = BAG_RECORDER['chunk_size'].default,
                 flush_interval: float = BAG_RECORDER['flush_interval'].default,
                 exclude: Iterable[str] = (),
                 overwrite: bool = BAG_RECORDER['overwrite'].default):
        self.node = node
        self.topics = [t if t.startswith('/') else '/' + t for t in topics]
        self.all_topics = all_topics
        if not self.topics and not all_topics:
            raise BagError('nothing to record: give topics or all_topics')
        self.exclude = set(exclude)
        path = pathlib.Path(output)
        if path.suffix != '.mcap':
            path = path.with_name(path.name + '.mcap')
        path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = BagWriter(path, compression=compression, chunk_size=chunk_size,
                                flush_interval=flush_interval, overwrite=overwrite)
        self.path = path
        self._subscriptions: dict[str, object] = {}
        self._skipped: set[str] = set()
        self.counts: dict[str, int] = {}
        self._closed = False

    def poll(self) -> None:
        """Subscribe to wanted topics that now have publishers; flush the writer if due."""
        if self._closed:
            return
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subscriptions or topic in self._skipped or topic in self.exclude:
                continue
            if self.all_topics:
                if _hidden(topic):
                    continue
            elif topic not in self.topics:
                continue
            self._subscribe(topic, types)
        self.writer.maybe_flush()

    def _subscribe(self, topic: str, types: list[str]) -> None:
        log = self.node.get_logger()
        if len(types) != 1:
            log.warning(f'not recording {topic}: it has {len(types)} types {types}')
            self._skipped.add(topic)
            return
        type_name = types[0]
        try:
            cls = message_types.message_class(type_name)
        except message_types.MessageTypeError as exc:
            log.warning(f'not recording {topic}: {exc}')
            self._skipped.add(topic)
            return
        infos = self.node.get_publishers_info_by_topic(topic)
        if not infos:
            return                                  # only subscribers so far: wait
        offers = [RecordedQos.from_profile(i.qos_profile) for i in infos]
        try:
            self.writer.add_topic(topic, type_name, offers)
        except message_types.MessageTypeError as exc:
            log.warning(f'not recording {topic}: no message definition ({exc})')
            self._skipped.add(topic)
            return

        def on_message(data: bytes, info=None, topic=topic) -> None:
            self._record(topic, data, info)
        self._subscriptions[topic] = self.node.create_subscription(
            cls, topic, on_message, subscription_qos(offers), raw=True)
        self.counts[topic] = 0
        log.info(f'recording {topic} ({type_name})')

    def _record(self, topic: str, data: bytes, info) -> None:
        if self._closed:
            return
        received = int(info.get('received_timestamp', 0)) if isinstance(info, dict) else 0
        source = int(info.get('source_timestamp', 0)) if isinstance(info, dict) else 0
        log_time = received if received > 0 else time.time_ns()
        self.writer.write(topic, data, log_time, source if source > 0 else log_time)
        self.counts[topic] += 1

    @property
    def recorded_topics(self) -> list[str]:
        return sorted(self._subscriptions)

    def close(self) -> None:
        """Stop recording and finish the file (final metadata, summary, footer)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.writer.close()                 # first: the file must be finished whatever
        finally:
            for sub in self._subscriptions.values():
                try:
                    self.node.destroy_subscription(sub)
                except Exception:               # context already shut down by a signal
                    pass


class BagRecorder(Node):
    """The recorder as a node (parameters: node_parameters.BAG_RECORDER)."""

    PARAMETERS = BAG_RECORDER

    def __init__(self, **kwargs):
        # no /rosout: the closing report comes after a signal has shut the context down
        kwargs.setdefault('enable_rosout', False)
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, self.PARAMETERS)
        output, topics, all_topics = values['output'], values['topics'], values['all']
        compression, chunk_size = values['compression'], values['chunk_size']
        flush_interval, period = values['flush_interval'], values['discovery_period']
        overwrite = values['overwrite']
        if not output:
            raise BagError('parameter output is empty: name the .mcap file to write')
        if compression not in COMPRESSION:
            raise BagError(f'compression {compression!r}: use zstd, lz4 or none')
        self.recorder = TopicRecorder(self, output, topics, all_topics, compression,
                                      chunk_size, flush_interval,
                                      exclude=['/parameter_events'] if all_topics else (),
                                      overwrite=overwrite)
        self.get_logger().info(f'recording to {self.recorder.path}: '
                               f'{"all topics" if all_topics else ", ".join(topics)}')
        self.create_timer(period, self.recorder.poll)
        self.recorder.poll()

    def close(self) -> None:
        rec = self.recorder
        rec.close()
        total = sum(rec.counts.values())
        self.get_logger().info(f'closed {rec.path}: {total} messages on '
                               f'{len(rec.counts)} topics')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='bag_recorder',
        description='Record topics into a rosbag2-layout MCAP file (readable by ros2 bag '
                    'play and bag_player). Ctrl-C or SIGTERM finishes the file.',
        epilog=BAG_RECORDER.help_text(), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('-o', '--output', required=True, help='the .mcap file to write')
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--topics', nargs='+', metavar='T', help='topics to record')
    group.add_argument('-a', '--all', action='store_true', help='record all non-hidden topics')
    parser.add_argument('--compression', choices=['zstd', 'lz4', 'none'],
                        help='chunk compression (default zstd)')
    parser.add_argument('--chunk-size', type=int, metavar='B', help='chunk size [B]')
    parser.add_argument('--flush-interval', type=float, metavar='S',
                        help='write the open chunk at least every S seconds (default 1)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace OUT if it exists (default: refuse, exit 2)')
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    ours, ros_args = split_ros_args(argv[1:])
    args = build_parser().parse_args(ours)
    values = {'output': args.output, 'topics': args.topics, 'all': args.all or None,
              'compression': args.compression, 'chunk_size': args.chunk_size,
              'flush_interval': args.flush_interval, 'overwrite': args.overwrite or None}
    overrides = [Parameter(k, value=v) for k, v in values.items() if v is not None]
    return run_node(BagRecorder, argv[:1] + ros_args, check_help=False,
                    node_kwargs={'parameter_overrides': overrides}, fatal_errors=(BagError,),
                    fatal_code=2, cleanup=BagRecorder.close)


if __name__ == '__main__':
    sys.exit(main())
