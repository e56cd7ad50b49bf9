"""RunFilter: a node takes the plan messages of its own run only."""

from weld_node.run_id import RUN_ID, RunFilter


def test_messages_of_another_run_are_ignored_warned_once_per_run_and_counted():
    warnings = []
    runs = RunFilter('run-a', 'SeamPath', warnings.append)
    assert runs.accept('run-a')
    assert not runs.accept('run-b')
    assert not runs.accept('run-b')
    assert not runs.accept('')
    assert runs.ignored == 3
    assert len(warnings) == 2
    assert "'run-b'" in warnings[0] and "'run-a'" in warnings[0]


def test_a_standalone_node_takes_only_messages_without_a_run():
    runs = RunFilter('', 'JointPath', lambda text: None)
    assert runs.accept('')
    assert not runs.accept('run-a')
    assert RUN_ID.default == '' and RUN_ID.read_only
