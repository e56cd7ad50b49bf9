# Joint angles for each point of a seam, produced by an inverse-kinematics solver.
#
# header.stamp is the stamp of the SeamPath it was solved for; header.frame_id is the frame of
# targets (base_link). points, targets and position_error are parallel arrays: element i of each
# belongs to the same seam point, ordered weld start to weld end.

std_msgs/Header header
string run_id                                    # the run of the SeamPath it was solved for; '' outside a run

string[] joint_names                             # joint names, in the order of positions
trajectory_msgs/JointTrajectoryPoint[] points    # positions [rad] only; time_from_start is 0
geometry_msgs/Point[] targets                    # [m] tool0 target of each point, in header.frame_id
float64[] position_error                         # [m] |FK(q) - target| of each point
string solver                                    # which IK produced it, e.g. 'anfis+dls(3)'
float64 travel_speed                             # [m/s] requested torch travel speed; 0 = planner default
