# Defaults of the anfis_ik node (weld_anfis). Units: [m], steps [1]. The table in
# weld_anfis/node_parameters.py is the source (`anfis_ik --help`); a test keeps this file equal.
anfis_ik:
  ros__parameters:
    model_file: ''              # '' = share/weld_anfis/models/weld_arm_3dof.anfis.json
    arm_file: ''                # '' = weld_kinematics config/arm.yaml (or $WELD_ARM_FILE)
    point_spacing: 0.001        # [m] arc length between solved seam points
    refine_steps: 2             # DLS Jacobian steps after the ANFIS; 0 = pure ANFIS (the paper)
    max_position_error: 0.0001  # [m] refuse a seam whose worst |FK(q) - target| exceeds it
    min_confidence: 0.5         # [1] refuse a found seam with a lower confidence; 0 = none
    run_id: ''                  # the run this node belongs to (set by weld_stack.py); '' = by hand
