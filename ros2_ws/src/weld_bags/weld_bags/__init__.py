"""weld_bags: rosbag2-layout MCAP bags (the public API; see the package README)."""

from weld_bags.bag_format import (COMPRESSION, DEFAULT_CHUNK_SIZE, METADATA_VERSION,
                                  RecordedQos, TopicInfo, emit_yaml, metadata_node,
                                  parse_bag_metadata, parse_qos_profiles,
                                  serialize_qos_profiles)
from weld_bags.bag_reader import BagMessage, BagReader, resolve_bag_path
from weld_bags.bag_writer import BagWriter
from weld_bags.errors import BagError, MessageTypeError
from weld_bags.playback import parse_remaps, split_ros_args, starts_with_header

__all__ = ['COMPRESSION', 'DEFAULT_CHUNK_SIZE', 'METADATA_VERSION', 'RecordedQos', 'TopicInfo',
           'emit_yaml', 'metadata_node', 'parse_bag_metadata', 'parse_qos_profiles',
           'serialize_qos_profiles', 'BagMessage', 'BagReader', 'resolve_bag_path', 'BagWriter',
           'BagError', 'MessageTypeError', 'parse_remaps', 'split_ros_args', 'starts_with_header']
