"""Records keep the seams and plans of their own run only."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from weld_msgs.msg import SeamPath, WeldTrajectory

from weld_supervisor.records import Records


def test_seams_and_plans_of_another_run_are_counted_not_kept():
    records = Records('run-a')
    records.add_seam(SeamPath(run_id='run-b', found=True))
    records.add_plan(WeldTrajectory(run_id='run-b'))
    assert records.seam is None and records.latest_plan is None and records.seam_msgs == 0
    assert records.other_run == 2
    records.add_seam(SeamPath(run_id='run-a', found=True))
    records.add_plan(WeldTrajectory(run_id='run-a'))
    assert records.seam is not None and records.latest_plan.run_id == 'run-a'


def diagnostics(name, level, message, run_id):
    return DiagnosticArray(status=[DiagnosticStatus(
        name=name, level=level, message=message, values=[KeyValue(key='run_id', value=run_id)])])


def test_why_no_plan_came_is_what_a_planning_node_of_this_run_said_last():
    records = Records('run-a')
    refused = 'seam refused, nothing published: confidence 0.35 < min_confidence 0.50'
    records.add_diagnostics(diagnostics('anfis_ik: inverse kinematics', DiagnosticStatus.WARN,
                                        refused, 'run-b'))
    records.add_diagnostics(diagnostics('seam_detector: seam', DiagnosticStatus.WARN, 'dim',
                                        'run-a'))
    assert records.plan_problem() == ''
    records.add_diagnostics(diagnostics('anfis_ik: inverse kinematics', DiagnosticStatus.WARN,
                                        refused, 'run-a'))
    assert records.plan_problem() == f'anfis_ik: {refused}'
    records.add_diagnostics(diagnostics('anfis_ik: inverse kinematics', DiagnosticStatus.OK,
                                        'solved 171 points', 'run-a'))
    records.add_diagnostics(diagnostics('trajectory_planner: plan', DiagnosticStatus.ERROR,
                                        'last joint path refused: q2 beyond its limit', 'run-a'))
    assert records.plan_problem() == \
        'trajectory_planner: last joint path refused: q2 beyond its limit'
