# A weld seam found in one camera image (or its ground truth), on the plate surface.
#
# header.stamp is the stamp of the source image; header.frame_id is base_link.
# When found is false, points and image_points are empty and reason says why.
# points and image_points are parallel: image_points[i] is where points[i] was seen.
# run_id: the plan messages (SeamPath, JointPath, WeldTrajectory) carry the run that made them;
# anfis_ik, the planner and the driver take only their own run's (ground truth: '').

std_msgs/Header header
string run_id                      # the run of the stack this plan belongs to (weld_stack.py's run id); '' outside a run

uint8 ORIENTATION_UNKNOWN=0
uint8 ORIENTATION_HORIZONTAL=1     # along the image u axis (within 10 deg)
uint8 ORIENTATION_VERTICAL=2       # along the image v axis (within 10 deg)
uint8 ORIENTATION_OBLIQUE=3        # straight, at any other angle
uint8 ORIENTATION_CURVED=4         # not one straight line: a polyline along the joint

uint8 JOINT_UNKNOWN=0
uint8 JOINT_BUTT=1                 # two plates edge to edge, a gap between them
uint8 JOINT_T=2                    # one plate's edge meets another plate's face or side

bool found                         # true when a seam was found in this image
string reason                      # why nothing was found, or a note on a found seam; '' when none
geometry_msgs/Point[] points       # [m] seam centreline in header.frame_id, ordered weld start to weld end
geometry_msgs/Point32[] image_points  # [px] the same centreline in the image: x = u, y = v, z = 0
float64 gap_width                  # [m] mean width of the gap between the plates
float64 gap_width_px               # [px] mean width of the gap in the image
float32 confidence                 # [0..1] detector confidence; 1 for ground truth
uint8 orientation                  # one of ORIENTATION_*
uint8 joint_type                   # one of JOINT_*
float32 stability                  # [m] RMS frame-to-frame motion of the filtered seam; 0 for one frame
uint32 frames_used                 # [1] frames that the temporal filter combined into this seam
