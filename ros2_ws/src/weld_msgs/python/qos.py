"""The topics of the weld stack and the QoS each one is published and subscribed with.

Said once, here, so every node of every package uses the same names and compatible profiles.
Installed beside the generated message modules as ``weld_msgs.qos``.

- Camera images and camera info: sensor data (best effort, depth 5). A camera never waits for a
  slow subscriber; a reliable subscriber on these topics would receive nothing.
- Plans (seam path, joint path, trajectory, tool path) and the torch and execution state:
  reliable and transient-local with depth 1, so a node or `ros2 topic echo` that starts late
  still gets the latest one.
- Operator e-stop: reliable, transient-local, depth 1 (latched semantics).
- High-rate feedback (joint states, TCP pose, tracking corrections): reliable, volatile,
  depth 10.
- The seam tracked during the weld: sensor data (the newest measurement is the one that
  counts; a late one is worth nothing).
"""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

SENSOR = qos_profile_sensor_data
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
FEEDBACK = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

# topic name: (type name, QoS profile)
IMAGE_RAW = '/camera/image_raw'
IMAGE_COMPRESSED = '/camera/image_raw/compressed'
CAMERA_INFO = '/camera/camera_info'
SEAM_PATH = '/weld/seam_path'
SEAM_IMAGE = '/weld/seam_image'
SEAM_TRACKED = '/weld/seam_tracked'
TRACKING_CORRECTION = '/weld/tracking_correction'
GROUND_TRUTH_SEAM = '/ground_truth/seam'
JOINT_PATH = '/weld/joint_path'
TRAJECTORY = '/weld/trajectory'
TOOL_PATH = '/weld/planned_tool_path'
JOINT_STATES = '/joint_states'
TCP_POSE = '/weld/tcp_pose'
TORCH_STATE = '/weld/torch_state'
EXECUTION_STATE = '/weld/execution_state'
ESTOP = '/weld/estop'
START_SERVICE = '/weld/start'
DIAGNOSTICS = '/diagnostics'

TOPICS = {
    IMAGE_RAW: ('sensor_msgs/msg/Image', SENSOR),
    IMAGE_COMPRESSED: ('sensor_msgs/msg/CompressedImage', SENSOR),
    CAMERA_INFO: ('sensor_msgs/msg/CameraInfo', SENSOR),
    SEAM_PATH: ('weld_msgs/msg/SeamPath', LATCHED),
    SEAM_IMAGE: ('sensor_msgs/msg/Image', SENSOR),
    SEAM_TRACKED: ('weld_msgs/msg/SeamPath', SENSOR),
    TRACKING_CORRECTION: ('weld_msgs/msg/TrackingCorrection', FEEDBACK),
    GROUND_TRUTH_SEAM: ('weld_msgs/msg/SeamPath', LATCHED),
    JOINT_PATH: ('weld_msgs/msg/JointPath', LATCHED),
    TRAJECTORY: ('weld_msgs/msg/WeldTrajectory', LATCHED),
    TOOL_PATH: ('nav_msgs/msg/Path', LATCHED),
    JOINT_STATES: ('sensor_msgs/msg/JointState', FEEDBACK),
    TCP_POSE: ('geometry_msgs/msg/PoseStamped', FEEDBACK),
    TORCH_STATE: ('weld_msgs/msg/TorchState', LATCHED),
    EXECUTION_STATE: ('weld_msgs/msg/ExecutionState', LATCHED),
    ESTOP: ('std_msgs/msg/Bool', LATCHED),
    DIAGNOSTICS: ('diagnostic_msgs/msg/DiagnosticArray', FEEDBACK),
}


def qos_for(topic: str) -> QoSProfile:
    """Return the QoS profile of one of the stack's topics.

    :param topic: a topic name from TOPICS, e.g. '/weld/seam_path'
    :return: the profile both publishers and subscribers of that topic use
    :raises KeyError: naming the topic when it is not one of the stack's
    """
    try:
        return TOPICS[topic][1]
    except KeyError:
        raise KeyError(f'{topic!r} is not a weld stack topic; known: {sorted(TOPICS)}') from None
