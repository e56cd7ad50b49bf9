"""The parameter tables of the bag_player and bag_recorder nodes (no rclpy, no work at import).

Their command-line options are these parameters (an option given overrides the file);
config/bag_player.yaml and config/bag_recorder.yaml are tested to hold these defaults.
"""

from weld_node.parameters import (ParameterTable, boolean, double, integer, string,
                                  string_array)

from weld_bags.bag_format import COMPRESSION, DEFAULT_CHUNK_SIZE

BAG_PLAYER = ParameterTable('bag_player', [
    string('bag', '', 'bag to play: a .mcap file or a rosbag2 bag folder (the BAG argument)',
           read_only=True),
    double('rate', 1.0, '1', 0.01, 1000.0, 'playback speed relative to the recorded timing'),
    boolean('loop', False, 'start again at the end'),
    double('start_offset', 0.0, 's', 0.0, 1e9, 'skip this much of the beginning of the bag'),
    string_array('topics', 'topics to play (recorded names); empty = all'),
    string_array('remap', 'topic remaps, each /from:=/to'),
    double('clock', 0.0, 'Hz', 0.0, 1000.0,
           'publish the bag time on /clock at this rate; 0 = no /clock'),
    boolean('restamp', False,
            'set header.stamp to the time of publishing instead of the recorded stamp'),
    boolean('decompress', False, 'also publish .../compressed images decoded as '
            'sensor_msgs/Image on the topic without /compressed'),
    double('delay', 0.0, 's', 0.0, 3600.0,
           'wait this long after start-up before the first message (discovery)'),
], config_file='weld_bags/config/bag_player.yaml')

BAG_RECORDER = ParameterTable('bag_recorder', [
    string('output', '', 'the .mcap file to write (-o)', read_only=True),
    string_array('topics', 'topics to record', read_only=True),
    boolean('all', False, 'record every non-hidden topic', read_only=True),
    string('compression', 'zstd', 'chunk compression', read_only=True,
           choices=tuple(name for name in COMPRESSION if name)),
    integer('chunk_size', DEFAULT_CHUNK_SIZE, 'B', 1024, 1 << 30,
            'a chunk is written when it grows past this', read_only=True),
    double('flush_interval', 1.0, 's', 0.05, 3600.0,
           'write the open chunk at least this often; bounds what a kill loses'),
    double('discovery_period', 0.5, 's', 0.05, 60.0, 'look for new topics this often'),
    boolean('overwrite', False, 'replace an existing output file (false: refuse to start)',
            read_only=True),
], config_file='weld_bags/config/bag_recorder.yaml')
