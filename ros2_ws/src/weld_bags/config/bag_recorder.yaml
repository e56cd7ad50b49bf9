# Defaults of bag_recorder (weld_bags). Load with:
#   bag_recorder -o OUT.mcap --all --ros-args --params-file config/bag_recorder.yaml
# The table in weld_bags/node_parameters.py is the source (`bag_recorder --help`: units,
# ranges); a test keeps this file equal to it. topics (a string array) defaults to empty.
bag_recorder:
  ros__parameters:
    output: ''            # the .mcap file to write (-o; read-only)
    all: false            # record every non-hidden topic
    compression: zstd     # chunk compression: zstd, lz4 or none
    chunk_size: 786432    # [B] 768 KiB, rosbag2_storage_mcap's default
    flush_interval: 1.0   # [s] the open chunk is written at least this often
    discovery_period: 0.5 # [s] look for new topics this often
    overwrite: false      # replace an existing output file (false: refuse to start)
