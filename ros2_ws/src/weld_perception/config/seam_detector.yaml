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
    min_length_frac: 0.25       # [1] shortest joint, fraction of the image short side
    min_contrast: 0.25          # [1] gap darker than both plates by this fraction
    coarse_contrast: 0.3        # [1] coarse line-strength threshold
    station_step_px: 8.0        # [px] profile spacing along the seam
    coarse_size: 640            # [px] long side of the coarse search image
    min_evidence: 0.2           # [1] a seam with a lower P(right) is not reported
    net_search: true            # the seam network's map when the gap and line searches find nothing
    net_check: true             # the network checks their line; prefers its own longer, stronger one
    net_thread: true            # with net_check: the network on a second thread beside them
    min_net_evidence: 0.6       # [1] a line of the network with a lower P(right) is not reported
    net_rival_evidence: 0.4     # [1] nor any, when a second one has this P(right) (and half)
    boundary_search: true       # touching plates and fillet corners when nothing else is found
    min_boundary_evidence: 0.5  # [1] a boundary with a lower P(right) is not reported
    redetect_period: 300        # [frames] full search at least this often while tracking
    temporal_window: 9          # [frames] detections combined by the temporal filter
    outlier_px: 4.0             # [px] mean distance that makes a detection an outlier
    hold_frames: 5              # [frames] frames without a seam that keep the estimate
    seam_image_scale: 0.5       # [1] size of /weld/seam_image relative to the camera image
    diagnostics_period: 1.0     # [s]
    run_id: ''                  # the run this node belongs to (set by weld_stack.py); '' = by hand
    # seam tracking during the weld (README "Seam tracking"); tracking false: none of it runs
    tracking: false             # measure the seam ahead of the torch while EXECUTING
    arm_file: ''                # '' = $WELD_ARM_FILE or the installed arm.yaml
    tracking_station_spacing: 0.002   # [m] stations along the seam ahead of the torch
    tracking_window: 0.006      # [m] half width of the search across the plan's seam
    tracking_lookahead: 0.0     # [m] how far ahead to measure; 0.0 = to the seam's end
    torch_mask_radius: 0.01     # [m] no station this close to the torch tip
    torch_body_radius: 0.008    # [m] no station this close to the plate the torch body hides
    tracking_glare_radius: 0.03   # [m] arc glare around the tip, out of the flash check
    tracking_flash_ratio: 1.12  # [1] median / mean grey above the last frames': a flash
    tracking_flash_saturation: 0.02   # [1] saturated share away from the arc: a flash
    tracking_flash_history: 15  # [frames] recent frames for the flash check
    tracking_min_contrast: 0.2  # [1] gap darker than both plates by this fraction
    tracking_fit_degree: 2      # [1] polynomial degree of the offset along the seam
    tracking_outlier: 0.0003    # [m] lateral distance from the fit that makes an outlier
    tracking_temporal_frames: 5 # [frames] a station checked against its recent median
    tracking_temporal_tolerance: 0.0001   # [m] this far from that median: left out
    tracking_min_stations: 3    # [1] fewest measured stations for a found seam
    tracking_min_fraction: 0.3  # [1] fewest measured of the stations tried
