# weld_driver defaults. Load with: weld_driver --ros-args --params-file config/weld_driver.yaml
# Units: [s], [rad], [Hz], [ms], [m], [m/s], [m/s^2]. Hardware names (port, baud_rate, torch_port) are read-only.
# The table in weld_driver/node_parameters.py is the source (`weld_driver --help`: units,
# ranges); test_node_parameters keeps this file equal to it.
weld_driver:
  ros__parameters:
    port: /dev/ttyUSB0          # Dynamixel bus (U2D2 / USB-RS485); the software bus: its --link
    baud_rate: 1000000          # [bit/s]
    latency_timer_ms: 12.0      # [ms] USB latency timer (reply timeout = 2 x this + 2 ms + wire); hardware: set the adapter to 1, use 1.0
    bus_retries: 2              # extra sync reads after a missing/corrupt reply before a fault
    servo_model: XM430-W350     # checked against the model number PING reports
    arm_file: ''                # '' = weld_kinematics config/arm.yaml (ids, offsets, directions, limits)
    torch_backend: sim          # 'relay' (LCUS USB relay board on torch_port) or 'sim'
    torch_port: ''              # e.g. /dev/ttyUSB1, or welder_sim's --link
    control_rate_hz: 200.0      # [Hz] >= 100
    publish_rate_hz: 50.0       # [Hz] /joint_states, /weld/tcp_pose
    following_error_limit: 0.1  # [rad] abort (arc off) above this
    watchdog_timeout: 0.2       # [s] control loop stall -> arc off, abort; also the servos' bus watchdog
    preflow_time: 0.3           # [s] gas before the arc
    postflow_time: 0.5          # [s] gas after the arc
    start_tolerance: 0.02       # [rad] farther than this from the first point: approach move first
    auto_start: false           # true: execute the first valid plan without /weld/start (once)
    hold_on_fault: true         # after a fault: hold position (true) or torque off (false)
    torque_off_on_shutdown: true  # torque off after arc off on shutdown (arm rests on its weight)
    tracking: false             # true: correct the running plan by /weld/seam_tracked (read-only)
    tracking_max_lateral_offset: 0.005    # [m] a measured offset beyond this ends the weld (arc off first)
    tracking_max_correction_rate: 0.002   # [m/s] fastest change of the applied lateral offset
    tracking_max_correction_accel: 0.01   # [m/s^2] its largest acceleration (smoothness limit)
    tracking_max_lost_distance: 0.02      # [m] weld travel without a found seam -> end the weld
    run_id: ''                  # the run this node belongs to (set by weld_stack.py); '' = by hand
