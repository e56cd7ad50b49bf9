"""The parameter table of the anfis_ik node (pure: no rclpy, nothing at import time).

config/anfis_ik.yaml is tested to hold these defaults.
"""

from weld_node.parameters import ParameterTable, double, integer, string
from weld_node.run_id import RUN_ID

ANFIS_IK = ParameterTable('anfis_ik', [
    string('model_file', '', "ANFIS model file (JSON from weld-anfis-train); '' = the "
           'installed default share/weld_anfis/models/weld_arm_3dof.anfis.json',
           read_only=True),
    string('arm_file', '', "arm description YAML; '' = the installed arm.yaml (or "
           '$WELD_ARM_FILE)', read_only=True),
    double('point_spacing', 0.001, 'm', 1e-4, 0.1,
           'arc length between solved seam points (the points between detections)'),
    integer('refine_steps', 2, '1', 0, 20,
            "damped-least-squares Jacobian steps after the ANFIS; 0 = the paper's pure ANFIS"),
    double('max_position_error', 1e-4, 'm', 1e-12, 0.01,
           'refuse a seam when any point has |FK(q) - target| above this'),
    double('min_confidence', 0.5, '1', 0.0, 1.0,
           "refuse a found seam whose confidence (the detector's P(right), which "
           'bench/perception.py checks) is below this: nothing is planned, so nothing moves '
           'and no arc strikes; 0 = solve every found seam'),
    RUN_ID,
], config_file='weld_anfis/config/anfis_ik.yaml')
