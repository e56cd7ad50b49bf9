# Parameters of the camera_node (weld_perception); load with
#   --ros-args --params-file config/camera_node.yaml
# The table in weld_perception/node_parameters.py is the source (`camera_node --help`: units,
# ranges, meanings); test_node_parameters keeps this file equal to it.
camera_node:
  ros__parameters:
    source: /dev/video0         # device index, /dev/videoN, video file or pipeline
    width: 1280                 # [px] published size (frames are resized to it)
    height: 1024                # [px]
    fps: 30.0                   # [Hz] asked of the device; files are paced at it
    frame_id: camera_optical_frame
    calibration_file: ''        # '' = config/camera_info.yaml
    loop: true                  # start a video file again at its end
    reopen_period: 1.0          # [s] between attempts to reopen a lost source
    publish_compressed: false   # also publish /camera/image_raw/compressed (JPEG)
