# One correction of the running weld plan by the seam measured during the weld (weld_driver,
# on /weld/tracking_correction): accepted ones changed the part of the trajectory not yet
# executed; refused ones changed nothing and say why.

std_msgs/Header header               # stamp of the camera image the measurement came from
string run_id                        # the run of the stack (weld_node.run_id)
builtin_interfaces/Time plan_stamp   # header.stamp of the WeldTrajectory being corrected

bool accepted                        # true: the remaining trajectory follows it
string reason                        # why refused (or why the weld was ended), else ''
bool weld_ended                      # the correction (or a lost seam) ended the weld, arc off

float64 time_from_start              # [s] plan time from which the corrected part applies
float64 measured_offset              # [m] measured seam minus the first plan ahead of the
                                     #     torch, lateral (left of the travel direction +)
float64 applied_offset               # [m] lateral offset of the command at time_from_start
float64 latency                      # [s] camera image stamp -> corrected plan in the bus loop
geometry_msgs/Point[] tool_path      # [m] the corrected remaining tool path, base_link (coarse)
