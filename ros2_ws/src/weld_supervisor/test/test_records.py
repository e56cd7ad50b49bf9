"""Records keep the seams and plans of their own run only."""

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
