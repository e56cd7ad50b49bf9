"""The parameter table of the trajectory_planner node (pure: no rclpy, nothing at import time).

The planner settings are trajectory_planner.PARAMETERS (PlannerConfig's fields); the node adds
what only the node uses. config/trajectory_planner.yaml is tested to hold these defaults.
"""

from weld_node.parameters import ParameterTable, boolean, double, string
from weld_node.run_id import RUN_ID

from weld_kinematics.trajectory_planner import PARAMETERS as PLANNER_SETTINGS

TRAJECTORY_PLANNER = ParameterTable('trajectory_planner', [
    *PLANNER_SETTINGS.values(),
    double('republish_tolerance', 1e-4, 'rad', 0.0, 0.1,
           'a joint path within this of the last planned one (every angle) with the same '
           'settings is not planned or published again'),
    double('tool_path_spacing', 0.002, 'm', 0.0001, 0.1,
           'tool travel between the poses of /weld/planned_tool_path'),
    boolean('publish_unchanged', False,
            'plan and publish every JointPath, also one equal to the last (e.g. to measure '
            'latency per camera frame)'),
    string('arm_file', '', "arm description YAML; '' = $WELD_ARM_FILE or the installed "
           'weld_kinematics config/arm.yaml', read_only=True),
    RUN_ID,
], config_file='weld_kinematics/config/trajectory_planner.yaml')
