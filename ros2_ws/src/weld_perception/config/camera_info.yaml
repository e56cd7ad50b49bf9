# Intrinsics of the fixed overhead camera, in the layout of ROS camera_calibration /
# camera_info_manager. 1.3 MP (1280 x 1024) as in AL-Karkhi et al. 2022; a 12 mm lens on a
# 4.8 um-pixel sensor (f = 2500 px) 0.5 m above the plates sees about 256 x 205 mm, 0.2 mm/px.
image_width: 1280
image_height: 1024
camera_name: weld_camera
camera_matrix:
  rows: 3
  cols: 3
  data: [2500.0, 0.0, 640.0, 0.0, 2500.0, 512.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.08, 0.05, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [2500.0, 0.0, 640.0, 0.0, 0.0, 2500.0, 512.0, 0.0, 0.0, 0.0, 1.0, 0.0]
