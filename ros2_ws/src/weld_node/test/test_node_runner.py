"""declare_parameters and run_node: descriptors in a private context, a node process's exits."""

import pathlib
import signal
import subprocess
import sys
import time

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from weld_node.node_runner import ParameterSettingsError, declare_parameters

SAMPLE = pathlib.Path(__file__).resolve().parent / 'sample_node.py'
sys.path.insert(0, str(SAMPLE.parent))
from sample_node import SAMPLE as TABLE  # noqa: E402


def run(*args, timeout=60.0):
    return subprocess.run([sys.executable, str(SAMPLE), *args], capture_output=True, text=True,
                          timeout=timeout)


def make_node(ros_context, overrides=()):
    return Node('sample_node', context=ros_context.context,
                parameter_overrides=[Parameter(n, value=v) for n, v in overrides])


def test_descriptors_carry_unit_range_and_read_only(ros_context):
    node = make_node(ros_context)
    try:
        values = declare_parameters(node, TABLE)
        assert values == TABLE.defaults()
        speed = node.describe_parameter('speed')
        assert speed.type == ParameterType.PARAMETER_DOUBLE
        assert speed.description == 'travel speed [m/s]'
        assert (speed.floating_point_range[0].from_value,
                speed.floating_point_range[0].to_value) == (0.0005, 0.2)
        count = node.describe_parameter('count')
        assert (count.integer_range[0].from_value, count.integer_range[0].to_value) == (1, 10)
        assert node.describe_parameter('port').read_only
        assert node.describe_parameter('topics').type == \
            ParameterType.PARAMETER_STRING_ARRAY
        assert not node.set_parameters([Parameter('speed', value=5.0)])[0].successful
        assert not node.set_parameters([Parameter('mode', value='grey')])[0].successful
        assert node.set_parameters([Parameter('mode', value='bright')])[0].successful
    finally:
        node.destroy_node()


def test_an_int_for_a_double_is_taken_and_bad_values_refused(ros_context):
    node = make_node(ros_context, [('speed', 0), ('topics', ['/a'])])
    try:
        with pytest.raises(ParameterSettingsError, match='speed = 0 m/s: out of range'):
            declare_parameters(node, TABLE)
    finally:
        node.destroy_node()
    node = make_node(ros_context, [('dwell', 2), ('count', 2), ('topics', ['/a'])])
    try:
        values = declare_parameters(node, TABLE)
        assert values['count'] == 2 and values['topics'] == ['/a']
        assert values['dwell'] == 2.0 and isinstance(values['dwell'], float)
        assert node.get_parameter('dwell').type_ == Parameter.Type.DOUBLE
    finally:
        node.destroy_node()
    node = make_node(ros_context, [('mode', 'grey')])
    try:
        with pytest.raises(ParameterSettingsError, match="mode = 'grey'"):
            declare_parameters(node, TABLE)
    finally:
        node.destroy_node()


def test_help_prints_the_docstring_and_every_parameter():
    out = run('--help')
    assert out.returncode == 0, out.stderr
    assert 'usage: sample_node' in out.stdout and 'Declares its table' not in out.stdout
    assert 'A small node for the run_node tests' in out.stdout
    for name in TABLE:
        assert f'  {name}' in out.stdout
    assert 'speed [m/s]  double, default 0.008, range 0.0005..0.2 m/s' in out.stdout


def test_refused_settings_exit_2_naming_the_parameter():
    out = run('--ros-args', '-p', 'speed:=5.0')
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == ('sample_node: refused to start: sample_node: speed = 5.0 m/s: '
                                  'out of range 0.0005..0.2 m/s')
    out = run('--ros-args', '-p', 'enabled:=fast')
    assert out.returncode == 2 and 'enabled' in out.stderr
    out = run('--ros-args', '-p', 'mode:=grey')
    assert out.returncode == 2 and "mode = 'grey'" in out.stderr
    out = run('--fail-config')
    assert out.returncode == 1
    assert out.stderr.strip().splitlines()[-1] == 'sample_node: the sample is configured to fail'
    assert 'cleanup ran' not in out.stdout     # the node never existed: nothing to clean up


def signalled(log: pathlib.Path, args: list[str], ready: str, sig: int, wait: float) -> str:
    """Run the sample node with args, send it sig once it has printed ready, and return its
    output; it must exit 0 within wait [s]."""
    with open(log, 'w') as out:
        proc = subprocess.Popen([sys.executable, str(SAMPLE), *args], stdout=out,
                                stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 60.0
            while ready not in log.read_text() and time.monotonic() < deadline:
                assert proc.poll() is None, log.read_text()
                time.sleep(0.1)
            proc.send_signal(sig)
            assert proc.wait(wait) == 0, log.read_text()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return log.read_text()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_the_node_cleanly(sig, tmp_path):
    text = signalled(tmp_path / 'out.log', ['--ros-args', '-p', 'dwell:=2', '-p', 'speed:=0.01',
                                            '-p', 'travel_sped:=1.0'], 'values', sig, 30.0)
    assert "'speed': 0.01" in text and "'dwell': 2.0" in text and 'cleanup ran' in text
    assert "ignoring parameters this node does not have: 'travel_sped'" in text


def test_a_callback_that_publishes_after_the_stop_signal_is_not_a_failure():
    """A callback that runs when the stop signal comes finishes, and its publish goes out:
    the context is shut down only after the node's cleanup (rclpy's handlers shut it down at
    once: the publish failed, "context is invalid", logged [FATAL] by the executor; in 20 of
    30 stops of a node that publishes every 2 ms)."""
    out = run('--late-publish')
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'Traceback' not in out.stderr and 'cleanup ran' in out.stdout, out.stderr
    assert 'Exception in' not in out.stdout + out.stderr, out.stdout + out.stderr
    assert 'Failed to publish' not in out.stdout + out.stderr, out.stdout + out.stderr


def test_an_executor_error_during_a_stop_is_one_line_and_the_stop_goes_on():
    """A signal that shuts the context down while the EventsExecutor dispatches can make it
    raise errors of its own (once in about 150 whole-stack stops: "Unable to convert call
    argument '0' to Python object", exit 1 with a traceback before). The node still cleans up
    and exits 0; one line names the error."""
    out = run('--late-error')
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'Traceback' not in out.stderr and 'cleanup ran' in out.stdout, out.stderr
    assert out.stderr.strip().splitlines()[-1] == \
        "sample_node: while stopping: RuntimeError: Unable to convert call argument '0' to " \
        'Python object'


def test_a_sigint_while_a_callback_runs_lets_it_finish_and_stops_the_node():
    """Python's default SIGINT handler raised KeyboardInterrupt in whatever callback ran when
    the stop signal came: cut off halfway, logged by the executor as [FATAL] "Exception in
    'timers' callback" (130 of 1,509 stack runs here, most of them in the driver)."""
    out = run('--sigint-in-callback')
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'callback finished' in out.stdout and 'cleanup ran' in out.stdout, out.stdout
    assert 'Exception in' not in out.stdout + out.stderr, out.stdout + out.stderr
    assert 'Failed to publish' not in out.stdout + out.stderr, out.stdout + out.stderr
    assert 'KeyboardInterrupt' not in out.stderr, out.stderr


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_node_is_built_abandons_the_start_at_once(sig, tmp_path):
    # the constructor takes 30 s: the start is abandoned, not waited for
    text = signalled(tmp_path / 'out.log', ['--slow-start'], 'starting', sig, 20.0)
    assert 'values' not in text and 'cleanup ran' not in text and 'Traceback' not in text, text


def test_an_error_in_a_callback_without_a_stop_is_a_bug_with_its_traceback():
    out = run('--bug')
    assert out.returncode == 1, out.stdout + out.stderr
    assert 'Traceback' in out.stderr and 'in _bug' in out.stderr, out.stderr
    assert out.stderr.strip().splitlines()[-1] == 'ZeroDivisionError: the sample divided by zero'
    assert 'cleanup ran' in out.stdout
