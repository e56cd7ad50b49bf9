"""bag_player: publish the topics of an MCAP bag with their recorded timing and QoS.

    bag_player BAG [--rate R] [--loop] [--start-offset S] [--topics T ...]
               [--remap FROM:=TO ...] [--clock [HZ]] [--restamp] [--decompress] [--delay S]

Like ``ros2 bag play`` for the bags in bags/ and for bags ``ros2 bag record -s mcap`` wrote
(a .mcap file or a rosbag2 bag folder). Messages go out as the recorded CDR bytes (no
deserialization) at their log (receive) times, scaled by ``rate``. QoS: a weld-stack topic gets
its profile from ``weld_msgs.qos``; any other topic the reliability and durability its
publishers offered when it was recorded. ``--restamp`` rewrites ``header.stamp`` to the time of
publishing (messages that shared a stamp keep sharing one), so the stack's latency can be
measured; without it the recorded stamps stay. ``--decompress`` also publishes each
``.../compressed`` image decoded as ``sensor_msgs/Image`` on the topic without the suffix
(``/camera/image_raw``), for nodes that take raw images. Playback runs in its own thread; the
executor only serves the ``/clock`` timer. A truncated bag plays up to its last intact chunk and
the player says where it stopped; a topic whose type is not installed is skipped with one
warning.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

from rclpy.node import Node
from rclpy.parameter import Parameter
from weld_node.node_runner import declare_parameters, run_node

from weld_bags import message_types
from weld_bags.bag_format import MESSAGE_ENCODING, TopicInfo
from weld_bags.bag_reader import BagMessage, BagReader
from weld_bags.errors import BagError
from weld_bags.node_parameters import BAG_PLAYER
from weld_bags.playback import parse_remaps, split_ros_args, starts_with_header
from weld_msgs.cdr import header_stamp_ns, restamp

NODE_NAME = 'bag_player'


class BagPlayer(Node):
    """Publish one bag (parameters: node_parameters.BAG_PLAYER)."""

    PARAMETERS = BAG_PLAYER

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, self.PARAMETERS)
        self.bag_path = values['bag']
        self.rate = values['rate']
        self.loop = values['loop']
        self.start_offset = values['start_offset']
        self.only_topics = values['topics']
        remap_items = values['remap']
        self.clock_hz = values['clock']
        self.restamp = values['restamp']
        self.decompress = values['decompress']
        self.delay = values['delay']
        if not self.bag_path:
            raise BagError('parameter bag is empty: name the .mcap file to play')
        self.remaps = parse_remaps(remap_items)
        self.reader = BagReader(self.bag_path, on_warning=self.get_logger().warning)
        self._topic_pubs: dict[str, object] = {}
        self._classes: dict[str, type | None] = {}
        self._header_first: dict[str, bool] = {}
        self._raw_image_pubs: dict[str, object] = {}
        self._stamp_map: dict[int, int] = {}
        self.published = 0
        self.finished = threading.Event()
        self._stop = threading.Event()
        self._bag_time_ns: int | None = None
        self._clock_anchor: tuple[float, int] | None = None
        self._clock_pub = None
        if self.clock_hz > 0:
            from rosgraph_msgs.msg import Clock
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            self._clock_pub = self.create_publisher(
                Clock, '/clock', QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
            self.create_timer(1.0 / self.clock_hz, self._publish_clock)
        for info in self.reader.topics.values():
            if self._wanted(info.name):
                self._publisher_for(info)
        if self.reader.complete and self._topic_pubs and \
                not any(pub is not None for pub in self._topic_pubs.values()):
            raise BagError(f'{self.reader.path}: nothing to play: no selected topic can be '
                           'published (see the warnings above)')
        missing = sorted(set(self.only_topics) - set(self.reader.topics))
        if missing and self.reader.complete:
            self.get_logger().warning(f'not in the bag: {missing}; it has '
                                      f'{sorted(self.reader.topics)}')
        n = len(self.reader.topics)
        self.get_logger().info(
            f'playing {self.reader.path} ({n} topics'
            f'{"" if self.reader.complete else " known so far: no summary, truncated?"}) at rate '
            f'{self.rate:g}{", looping" if self.loop else ""}'
            f'{", restamping" if self.restamp else ""}')
        self._thread = threading.Thread(target=self._run, name='bag_player', daemon=True)
        self._thread.start()

    # -- topics and publishers
    def _wanted(self, topic: str) -> bool:
        return not self.only_topics or topic in self.only_topics

    def _publisher_for(self, info: TopicInfo):
        if info.name in self._topic_pubs:
            return self._topic_pubs[info.name]
        pub = None
        if info.serialization_format != MESSAGE_ENCODING:
            # ROS 2 publishes CDR; bytes in another encoding (json, protobuf...) would go out
            # as garbage that every subscriber fails to read
            self.get_logger().warning(
                f'skipping {info.name}: its messages are stored as '
                f'{info.serialization_format!r}, not {MESSAGE_ENCODING!r}; bag_player '
                'publishes CDR only')
            self._topic_pubs[info.name] = None
            return None
        installed = message_types.type_hash(info.type)
        if info.type_description_hash and installed and info.type_description_hash != installed:
            # The message layout changed since the bag was recorded: its bytes would not
            # deserialize as the installed type (or worse, would, into wrong fields).
            self.get_logger().warning(
                f'skipping {info.name}: recorded as {info.type} with type hash '
                f'{info.type_description_hash}, but the installed {info.type} has '
                f'{installed}; the message definition changed since the bag was recorded '
                '(regenerate or convert the bag)')
            self._topic_pubs[info.name] = None
            return None
        cls = self._class_of(info)
        if cls is not None:
            out = self.remaps.get(info.name, info.name)
            pub = self.create_publisher(cls, out, self._qos_for(info, out))
            self._header_first[info.name] = starts_with_header(cls)
            if self.decompress and info.type == 'sensor_msgs/msg/CompressedImage' and \
                    out.endswith('/compressed'):
                from sensor_msgs.msg import Image
                raw_topic = out[:-len('/compressed')]
                self._raw_image_pubs[info.name] = self.create_publisher(
                    Image, raw_topic, self._qos_for(info, raw_topic))
        self._topic_pubs[info.name] = pub
        return pub

    def _class_of(self, info: TopicInfo) -> type | None:
        if info.type not in self._classes:
            try:
                self._classes[info.type] = message_types.message_class(info.type)
            except message_types.MessageTypeError as exc:
                self._classes[info.type] = None
                self.get_logger().warning(f'skipping {info.name}: {exc}')
        return self._classes[info.type]

    @staticmethod
    def _qos_for(info: TopicInfo, topic: str):
        from weld_msgs.qos import TOPICS, qos_for
        for name in (topic, info.name):
            if name in TOPICS:
                return qos_for(name)
        if info.offered_qos_profiles:
            return info.offered_qos_profiles[0].to_profile()
        from rclpy.qos import QoSProfile
        return QoSProfile(depth=10)

    # -- playback
    def _run(self) -> None:
        try:
            if self.delay > 0 and self._stop.wait(self.delay):
                return
            loops = 0
            while not self._stop.is_set():
                self._play_once(first=loops == 0)
                loops += 1
                if not self.loop or self.published == 0:
                    break
            done = (f'published {self.published} messages'
                    f'{f" in {loops} loops" if loops > 1 else ""}')
            if self.context.ok():
                self.get_logger().info(f'done: {done}')
            else:   # stopped by a signal: the node's log would fail to reach /rosout
                print(f'bag_player: stopped: {done}', file=sys.stderr, flush=True)
        except Exception as exc:                                   # report, never hang
            self.get_logger().error(f'playback failed: {type(exc).__name__}: {exc}')
        finally:
            self.finished.set()

    def _play_once(self, first: bool) -> None:
        start = self.reader.start_ns
        offset_ns = int(self.start_offset * 1e9)
        bag0 = wall0 = None
        for m in self.reader.messages(self.only_topics or None):
            if self._stop.is_set():
                return
            if start is None:
                start = m.log_time_ns
            if m.log_time_ns < start + offset_ns:
                continue
            if bag0 is None:
                bag0, wall0 = start + offset_ns, time.monotonic()
                self._clock_anchor = (wall0, bag0)
                self._stamp_map.clear()
            target = wall0 + (m.log_time_ns - bag0) / 1e9 / self.rate
            delay = target - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            self._publish(m)
        if first and self.reader.stop_reason:
            self.get_logger().warning(f'bag ended early; {self.published} messages played '
                                      f'({self.reader.stop_reason})')

    def _publish(self, m: BagMessage) -> None:
        info = self.reader.topics.get(m.topic)
        if info is None:
            return
        pub = self._topic_pubs.get(m.topic) if m.topic in self._topic_pubs else \
            self._publisher_for(info)
        if pub is None:
            return
        data = m.data
        if self.restamp and self._header_first.get(m.topic):
            key = header_stamp_ns(data)
            if key not in self._stamp_map:
                if len(self._stamp_map) > 256:
                    self._stamp_map.clear()
                self._stamp_map[key] = self.get_clock().now().nanoseconds
            data = restamp(data, self._stamp_map[key])
        pub.publish(data)
        self.published += 1
        self._bag_time_ns = m.log_time_ns
        raw_pub = self._raw_image_pubs.get(m.topic)
        if raw_pub is not None:
            self._publish_decoded(raw_pub, data, m.topic)

    def _publish_decoded(self, pub, data: bytes, topic: str) -> None:
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import CompressedImage, Image
        from weld_perception.errors import ImageConversionError
        from weld_perception.image_conversion import compressed_to_array, fill_image_msg
        try:
            compressed = deserialize_message(data, CompressedImage)
            image = fill_image_msg(Image(), compressed_to_array(compressed), 'bgr8')
        except ImageConversionError as exc:
            self.get_logger().warning(f'{topic}: cannot decode an image ({exc})',
                                      throttle_duration_sec=5.0)
            return
        image.header = compressed.header
        pub.publish(image)

    def _publish_clock(self) -> None:
        if self._clock_anchor is None or self._clock_pub is None:
            return
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock
        wall0, bag0 = self._clock_anchor
        now = bag0 + int((time.monotonic() - wall0) * self.rate * 1e9)
        if self.finished.is_set() and self._bag_time_ns is not None:
            now = self._bag_time_ns
        sec, nanosec = divmod(now, 1_000_000_000)
        self._clock_pub.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='bag_player',
        description='Publish the topics of an MCAP bag (ours or one ros2 bag record wrote) '
                    'with their recorded timing and QoS. ROS arguments (--ros-args ...) are '
                    'passed on; options given here override config/bag_player.yaml.',
        epilog=BAG_PLAYER.help_text(), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='.mcap file or rosbag2 bag folder')
    parser.add_argument('--rate', type=float, help='playback speed, 1 = as recorded')
    parser.add_argument('--loop', action='store_true', default=None, help='play forever')
    parser.add_argument('--start-offset', type=float, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--topics', nargs='+', metavar='T', help='play only these topics')
    parser.add_argument('--remap', nargs='+', metavar='FROM:=TO', help='rename topics')
    parser.add_argument('--clock', type=float, nargs='?', const=40.0, metavar='HZ',
                        help='publish the bag time on /clock (default 40 Hz when given)')
    parser.add_argument('--restamp', action='store_true', default=None,
                        help='set header.stamp = now (to measure latency downstream)')
    parser.add_argument('--decompress', action='store_true', default=None,
                        help='also publish .../compressed images decoded as raw Image')
    parser.add_argument('--delay', type=float, metavar='S',
                        help='wait S seconds before the first message (discovery)')
    return parser


def overrides_from_args(args: argparse.Namespace) -> list[Parameter]:
    """Parameters for the options given on the command line (the others keep defaults)."""
    values = {'bag': args.bag, 'rate': args.rate, 'loop': args.loop,
              'start_offset': args.start_offset, 'topics': args.topics, 'remap': args.remap,
              'clock': args.clock, 'restamp': args.restamp, 'decompress': args.decompress,
              'delay': args.delay}
    return [Parameter(k, value=v) for k, v in values.items() if v is not None]


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    ours, ros_args = split_ros_args(argv[1:])
    args = build_parser().parse_args(ours)
    try:
        parse_remaps(args.remap or [])
    except BagError as exc:
        print(f'bag_player: {exc}', file=sys.stderr)
        return 2
    return run_node(BagPlayer, argv[:1] + ros_args, check_help=False,
                    node_kwargs={'parameter_overrides': overrides_from_args(args)},
                    fatal_errors=(BagError,), fatal_code=2, cleanup=BagPlayer.stop,
                    finished=lambda node: node.finished.is_set())


if __name__ == '__main__':
    sys.exit(main())
