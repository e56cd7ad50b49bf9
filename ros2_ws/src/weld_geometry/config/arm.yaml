# The weld arm: a 3-DOF Dynamixel X-series arm (base yaw, shoulder, elbow) carrying a MIG torch,
# the arm of AL-Karkhi et al. 2022 (eqs. 16-24). Every package reads this one file through
# weld_geometry.arm_model.load_arm() (override the file with $WELD_ARM_FILE).
#
# Units: lengths [m], angles [rad], joint speeds [rad/s], accelerations [rad/s^2].
# Frames: base_link at the robot base on the plate plane (x forward, y left, z up); tool0 is the
# torch contact tip, at the end of the forearm (DH frame 3).
name: weld_arm_3dof

# Standard Denavit-Hartenberg parameters (alpha1 = 90 deg, alpha2 = alpha3 = 0).
# Sized so that the plate area under the camera (workspace below) lies well inside the reach
# (0.183 m to 0.379 m from the shoulder axis) with the elbow above the table.
dh:
  d1: 0.120    # [m] base_link to shoulder axis, along z
  a2: 0.220    # [m] shoulder axis to elbow axis
  a3: 0.220    # [m] elbow axis to torch contact tip

# Dynamixel XM430-W350-R on every joint: 4096 ticks per revolution, 46 rpm (4.8 rad/s) no-load
# at 12 V. Limits below keep a margin for a torch and cable payload.
servo_model: XM430-W350
ticks_per_revolution: 4096

joints:
  - name: base_yaw          # theta1, about base_link z
    servo_id: 1
    zero_offset_ticks: 2048   # [ticks] reading at theta = 0
    direction: 1              # +1: ticks increase with theta; -1: they decrease
    min_position: -1.5708     # [rad]
    max_position: 1.5708      # [rad]
    max_velocity: 2.0         # [rad/s]
    max_acceleration: 8.0     # [rad/s^2]
  - name: shoulder          # theta2, upper arm elevation above the horizontal
    servo_id: 2
    zero_offset_ticks: 1024
    direction: 1
    min_position: -0.3
    max_position: 2.0
    max_velocity: 2.0
    max_acceleration: 8.0
  - name: elbow             # theta3, forearm relative to upper arm (elbow up: theta3 <= 0)
    servo_id: 3
    zero_offset_ticks: 3072
    direction: 1
    min_position: -2.7
    max_position: 0.3
    max_velocity: 2.0
    max_acceleration: 8.0

# [rad] folded back: torch tip at (0.118, 0, 0.193) m, 0.19 m above the plates and, with the
# whole arm, outside the camera's view (which at that height covers x >= 0.19 m), so the seam
# is seen unobstructed while the arm waits.
home_position: [0.0, 1.8, -2.5]

# Elbow branch used everywhere (IK, ANFIS training, planner): 'up' keeps the elbow above the
# table for every point of the workspace.
elbow: up

torch:
  contact_tip_to_work: 0.015   # [m] CTWD: torch tip height above the seam while welding

# [m] height of the plate top surface in base_link. This file owns it: a camera calibration
# states the plane it saw too, and every load of one is checked against this value
# (ArmModel.check_plate_surface_z); a mismatch stops the stack with both files named.
plate_surface_z: 0.0

# The plate area under the fixed camera, at the plate surface [m, base_link].
workspace:
  x: [0.15, 0.35]
  y: [-0.12, 0.12]
