# Parameters of the seam_detector node (weld_perception); load with
#   --ros-args --params-file config/seam_detector.yaml
# The table in weld_perception/node_parameters.py is the source (`seam_detector --help`: units,
# ranges, meanings); test_node_parameters keeps this file equal to it.
seam_detector:
  ros__parameters:
    calibration_file: ''        # '' = config/camera_info.yaml + config/camera_extrinsics.yaml
    intrinsics_source: file     # file (camera_info only checked against it) or topic
    camera_info_tolerance_px: 1.0   # [px] largest camera_info / file disagreement (file)
    polarity: dark              # dark gap (black top-hat) or bright bead (white top-hat)
    max_gap_px: 20.0            # [px] widest gap expected (3 mm at 0.2 mm/px = 15 px)
    min_length_frac: 0.3        # [1] shortest joint, fraction of the image short side
    min_contrast: 0.25          # [1] gap darker than both plates by this fraction
    coarse_contrast: 0.3        # [1] coarse line-strength threshold
    station_step_px: 8.0        # [px] profile spacing along the seam
    coarse_size: 640            # [px] long side of the coarse search image
    redetect_period: 300        # [frames] full search at least this often while tracking
    temporal_window: 9          # [frames] detections combined by the temporal filter
    outlier_px: 4.0             # [px] mean distance that makes a detection an outlier
    hold_frames: 5              # [frames] frames without a seam that keep the estimate
    seam_image_scale: 0.5       # [1] size of /weld/seam_image relative to the camera image
    diagnostics_period: 1.0     # [s]
    run_id: ''                  # the run this node belongs to (set by weld_stack.py); '' = by hand
