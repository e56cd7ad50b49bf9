# Live scenario for camera_sim (weld_sim.cell_scenario; README "The live camera"): the scene,
# the camera, how the plates move over heat time (seconds since the torch first reported
# arc_on, 0 before) and what the arc does to the image. Lengths [m], times [s].
name: drift_3mm_gap
description: the oblique butt joint; over 20 s of welding the seam end drifts 3 mm and the start
  0.5 mm sideways, and the gap opens by 0.8 mm at the end
scene:
  base: oblique
  tack_welds: 0
camera:
  calibration_file: ''  # '' = weld_perception's config/camera_info.yaml + camera_extrinsics.yaml
motion:
  start_drift: 0.0005   # [m] lateral drift of the seam start (+ towards plate A: left of the weld)
  end_drift: 0.003      # [m] lateral drift of the seam end
  gap_opening: 0.0008   # [m] extra gap at the seam end (0 at the start, linear along the seam)
  ramp_time: 20.0       # [s] heat time at which every motion reaches its final value
  ramp_blend: 0.1       # [1] share of ramp_time over which the rate eases in and out
arc:
  flash_fraction: 0.05  # [1] share of arc-on frames with an arc flash
  spatter: 1.0          # [1] spatter strength (streak count scale, 0 = none)
  glare_radius: 0.006   # [m] radius around the arc that saturates
  bead_width: 0.005     # [m] bead left behind the torch
torch:                  # as drawn: cylinders along the forearm (FK of /joint_states)
  nozzle_radius: 0.008  # [m] gas nozzle around the contact tip
  nozzle_length: 0.025  # [m] from the tip up the torch axis
  body_radius: 0.011    # [m] torch neck
  body_length: 0.110    # [m] from the tip to the end of the neck
  arm_radius: 0.018     # [m] forearm and upper-arm links
  shadow_strength: 0.45 # [1] share of the lamp's light the torch's shadow takes away
  light_direction: [0.35, 0.45, 0.82]   # towards the lamp (base_link), normalised on load
ground_truth_points: 41 # samples of /ground_truth/seam, start to end
