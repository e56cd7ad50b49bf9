"""The parameter table of the camera_sim node (pure: no rclpy, no work at import).

config/camera_sim.yaml is tested to hold these defaults (test_camera_sim_parameters).
"""

from weld_node.parameters import ParameterTable, double, integer, string

CAMERA_SIM = ParameterTable('camera_sim', [
    string('scenario', '', "live scenario file (weld_sim.cell_scenario); '' = the package's "
           'config/scenarios/still.yaml', read_only=True),
    double('fps', 30.0, 'Hz', 0.5, 240.0,
           'frame rate: frames are rendered and published on this wall-clock grid; a frame '
           'whose slot has passed is skipped (counted), never queued', read_only=True),
    string('encoding', 'raw', "'raw': sensor_msgs/Image on /camera/image_raw; 'jpeg': "
           'sensor_msgs/CompressedImage on /camera/image_raw/compressed', read_only=True,
           choices=('raw', 'jpeg')),
    string('pixel_format', 'mono8', "raw image encoding: 'mono8', or 'bgr8' (the same grey "
           'in three channels)', read_only=True, choices=('mono8', 'bgr8')),
    integer('jpeg_quality', 90, '1', 1, 100, 'JPEG quality with encoding jpeg'),
    string('frame_id', 'camera_optical_frame', 'frame_id of the images and camera info',
           read_only=True),
    double('ground_truth_period', 1.0, 's', 0.05, 60.0,
           '/ground_truth/seam goes out with every frame while the plates move, and at '
           'least this often when they are still'),
    double('diagnostics_period', 1.0, 's', 0.1, 60.0, 'period of /diagnostics'),
], config_file='weld_sim/config/camera_sim.yaml')
