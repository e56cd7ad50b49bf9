# Parameters of the trajectory_planner node (weld_kinematics). Load with
#   trajectory_planner --ros-args --params-file config/trajectory_planner.yaml
# Units: m, s, m/s, rad, V. Ranges and meanings: `trajectory_planner --help`. The table in
# weld_kinematics/node_parameters.py is the source; test_trajectory_planner checks that these
# values are its defaults.
trajectory_planner:
  ros__parameters:
    travel_speed: 0.008        # [m/s] torch travel speed along the seam (JointPath.travel_speed > 0 overrides)
    min_travel_speed: 0.001    # [m/s] refuse when the joint limits allow less than this
    sample_period: 0.01        # [s] time between trajectory points
    arc_start_dwell: 0.5       # [s] arc on, torch still at the seam start
    crater_fill_dwell: 0.5     # [s] arc on, torch still at the seam end
    approach_height: 0.03      # [m] above the seam start; the torch descends straight down from here
    retract_height: 0.03       # [m] the torch lifts straight up this far from the seam end
    max_joint_step: 0.05       # [rad] larger joint change between neighbouring path points is refused
    linear_speed: 0.03         # [m/s] peak tool speed of the straight descent and lift
    speed_ramp_time: 0.1       # [s] smoothstep speed ramp at the weld start and end
    wire_feed_speed: 0.08      # [m/s] wire feed speed set-point during the weld (4.8 m/min; 0.01..0.5)
    voltage: 18.0              # [V] arc voltage set-point during the weld (10..50 V, as the driver)
    republish_tolerance: 0.0001  # [rad] an unchanged joint path (within this) is not replanned
    tool_path_spacing: 0.002   # [m] tool travel between /weld/planned_tool_path poses
    publish_unchanged: false   # true: plan and publish every JointPath (latency measurements)
    arm_file: ''               # arm description; '' = $WELD_ARM_FILE or the installed arm.yaml
    run_id: ''                 # the run this node belongs to (set by weld_stack.py); '' = by hand
