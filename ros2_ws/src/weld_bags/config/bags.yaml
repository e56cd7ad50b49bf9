# Defaults of the bag tools (the nodes declare the same values; a test keeps them equal).
# Load with: bag_player BAG --ros-args --params-file config/bags.yaml
bag_player:
  ros__parameters:
    rate: 1.0             # [1] playback speed relative to the recorded timing
    loop: false           # start again at the end
    start_offset: 0.0     # [s] skip this much of the beginning of the bag
    clock: 0.0            # [Hz] publish the bag time on /clock; 0 = no /clock
    restamp: false        # header.stamp = time of publishing (to measure latency)
    decompress: false     # also publish .../compressed images as raw sensor_msgs/Image
    delay: 0.0            # [s] wait before the first message (discovery)
bag_recorder:
  ros__parameters:
    compression: zstd     # chunk compression: zstd, lz4 or none
    chunk_size: 786432    # [B] 768 KiB, rosbag2_storage_mcap's default
    flush_interval: 1.0   # [s] the open chunk is written at least this often
    discovery_period: 0.5 # [s] look for new topics this often
    all: false            # record every non-hidden topic
    overwrite: false      # replace an existing output file (false: refuse to start)
