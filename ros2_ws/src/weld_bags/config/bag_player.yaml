# Defaults of bag_player (weld_bags). Load with:
#   bag_player BAG --ros-args --params-file config/bag_player.yaml
# The table in weld_bags/node_parameters.py is the source (`bag_player --help`: units, ranges);
# a test keeps this file equal to it. topics and remap (string arrays) default to empty.
bag_player:
  ros__parameters:
    bag: ''               # the bag (the BAG argument; read-only)
    rate: 1.0             # [1] playback speed relative to the recorded timing
    loop: false           # start again at the end
    start_offset: 0.0     # [s] skip this much of the beginning of the bag
    clock: 0.0            # [Hz] publish the bag time on /clock; 0 = no /clock
    restamp: false        # header.stamp = time of publishing (to measure latency)
    decompress: false     # also publish .../compressed images as raw sensor_msgs/Image
    delay: 0.0            # [s] wait before the first message (discovery)
