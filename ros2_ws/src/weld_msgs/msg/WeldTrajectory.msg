# A time-parameterised weld: approach (arc off), arc-start dwell, the weld at constant torch
# travel speed, crater-fill dwell, retract and return home (arc off).
#
# All times are from the start of trajectory (trajectory.points[i].time_from_start).
# The arc is on from arc_on_time to arc_off_time; the torch moves along the seam from
# weld_start_time to weld_end_time. 0 <= arc_on_time <= weld_start_time < weld_end_time
# <= arc_off_time <= the last point's time_from_start.

std_msgs/Header header                      # stamp of the seam image this plan came from
string run_id                               # the run of the JointPath it was planned from; the driver executes only its own run's

trajectory_msgs/JointTrajectory trajectory  # positions [rad], velocities [rad/s], accelerations [rad/s^2]
float64 arc_on_time                         # [s] arc strikes (start of the arc-start dwell)
float64 weld_start_time                     # [s] torch starts to travel along the seam
float64 weld_end_time                       # [s] torch reaches the end of the seam
float64 arc_off_time                        # [s] arc off (end of the crater-fill dwell)
float64 travel_speed                        # [m/s] planned torch travel speed along the seam
float64 requested_travel_speed              # [m/s] what was asked for; > travel_speed when limited
float64 seam_length                         # [m] length of the welded path
float64 wire_feed_speed                     # [m/s] wire feed speed set-point during the weld
float64 voltage                             # [V] arc voltage set-point during the weld
string note                                 # why the speed was lowered, or ''
