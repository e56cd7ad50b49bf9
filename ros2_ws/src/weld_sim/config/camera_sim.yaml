# Parameters of the camera_sim node (weld_sim); load with
#   --ros-args --params-file config/camera_sim.yaml
# The table in weld_sim/node_parameters.py is the source (`camera_sim --help`: units, ranges,
# meanings); test_camera_sim_parameters keeps this file equal to it.
camera_sim:
  ros__parameters:
    scenario: ''                # '' = config/scenarios/still.yaml
    fps: 30.0                   # [Hz] frames on the wall-clock grid; late slots are skipped
    encoding: raw               # raw (/camera/image_raw) or jpeg (/camera/image_raw/compressed)
    pixel_format: mono8         # raw images: mono8 or bgr8 (the same grey)
    jpeg_quality: 90            # [1] with encoding jpeg
    frame_id: camera_optical_frame
    ground_truth_period: 1.0    # [s] /ground_truth/seam at least this often (every frame while
    #                             the plates move)
    diagnostics_period: 1.0     # [s]
