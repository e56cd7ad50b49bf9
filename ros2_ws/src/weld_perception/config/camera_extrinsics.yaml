# Pose of camera_optical_frame in base_link, and the plate plane the seam lies on.
# The camera looks straight down from 0.5 m above the middle of the workspace; image up is
# base_link +x (away from the robot), image right is base_link -y.
parent_frame: base_link
child_frame: camera_optical_frame
translation: [0.25, 0.0, 0.5]          # [m] optical centre in base_link
# Rotation base_link <- camera_optical_frame, row-major 3x3 (columns: optical x, y, z in base).
rotation: [0.0, -1.0, 0.0,
           -1.0, 0.0, 0.0,
           0.0, 0.0, -1.0]
plate_surface_z: 0.0                   # [m] plate top surface in base_link (matches arm.yaml)
