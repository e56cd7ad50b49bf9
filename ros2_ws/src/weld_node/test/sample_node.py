"""A small node for the run_node tests: a table, a parameter with choices, a cleanup hook.

    python sample_node.py [--fail-config] [--late-publish] [--late-error] [--bug]
        [--sigint-in-callback] [--slow-start] [--ros-args ...]

--late-publish: a timer callback sends its own process SIGTERM, works on for 0.3 s and publishes
then (what a callback that runs when the stop signal comes does).
--late-error: the same, then raises the RuntimeError the EventsExecutor raised, once in about
150 stops of a whole stack, while a signal shut the context down.
--bug: a timer callback raises, with no signal.
--sigint-in-callback: as --late-publish with SIGINT (where Python's default handler raises
KeyboardInterrupt), then prints "callback finished".
--slow-start: the constructor prints "starting" and then takes 30 s.
"""

import os
import signal
import sys
import time

from rclpy.node import Node
from std_msgs.msg import Empty
from weld_node.node_runner import declare_parameters, run_node
from weld_node.parameters import ParameterTable, boolean, double, integer, string, string_array

SAMPLE = ParameterTable('sample_node', [
    double('speed', 0.008, 'm/s', 0.0005, 0.2, 'travel speed'),
    double('dwell', 0.5, 's', 0.0, 10.0, 'wait'),
    integer('count', 3, '1', 1, 10, 'how many'),
    boolean('enabled', True, 'on or off'),
    string('port', '/dev/ttyUSB0', 'serial device', read_only=True),
    string('mode', 'dark', 'which kind', choices=('dark', 'bright')),
    string_array('topics', 'topics to use'),
])


class ConfigError(Exception):
    """The node cannot run as configured."""


class SampleNode(Node):
    """Declares its table and prints the values it got."""

    PARAMETERS = SAMPLE

    def __init__(self, fail: bool = False, late_publish: bool = False, late_error: bool = False,
                 bug: bool = False, sigint_in_callback: bool = False,
                 slow_start: bool = False, **kwargs):
        super().__init__('sample_node', **kwargs)
        if slow_start:
            print('starting', flush=True)
            time.sleep(30.0)
        self.values = declare_parameters(self, self.PARAMETERS)
        if fail:
            raise ConfigError('the sample is configured to fail')
        self.pub = self.create_publisher(Empty, 'sample_ticks', 10)
        if late_publish or late_error:
            self.create_timer(0.2, self._late_error if late_error else self._late_publish)
        if bug:
            self.create_timer(0.2, self._bug)
        if sigint_in_callback:
            self.create_timer(0.2, self._sigint_then_work)
        # Last: the signal tests stop the node once this is printed, and a signal inside the
        # constructor ends the process before run_node has a node to clean up.
        print(f'values {self.values}', flush=True)

    def _signalled(self, sig=signal.SIGTERM) -> None:
        """Sends this process sig, then works on (Python code) for 0.3 s."""
        os.kill(os.getpid(), sig)
        deadline = time.monotonic() + 0.3
        while time.monotonic() < deadline:
            sum(range(1000))

    def _late_publish(self) -> None:
        self._signalled()
        self.pub.publish(Empty())

    def _late_error(self) -> None:
        self._signalled()
        raise RuntimeError("Unable to convert call argument '0' to Python object")

    def _sigint_then_work(self) -> None:
        self._signalled(signal.SIGINT)
        self.pub.publish(Empty())
        print('callback finished', flush=True)

    def _bug(self) -> None:
        raise ZeroDivisionError('the sample divided by zero')


def cleanup(node: SampleNode) -> None:
    print('cleanup ran', flush=True)


if __name__ == '__main__':
    flags = {'--fail-config': 'fail', '--late-publish': 'late_publish',
             '--late-error': 'late_error', '--bug': 'bug',
             '--sigint-in-callback': 'sigint_in_callback', '--slow-start': 'slow_start'}
    argv = [a for a in sys.argv if a not in flags]
    sys.exit(run_node(SampleNode, argv, node_kwargs={v: k in sys.argv for k, v in flags.items()},
                      fatal_errors=(ConfigError,), fatal_code=1, cleanup=cleanup))
