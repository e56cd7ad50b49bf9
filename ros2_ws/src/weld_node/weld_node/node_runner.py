"""A node's parameters from its table, and run_node(): the main() of every node.

declare_parameters(node, table) declares each parameter of the table with a
ParameterDescriptor (the description with the unit in brackets, FloatingPointRange or
IntegerRange, read_only), checks choices, and returns the values. run_node(NodeClass, argv)
answers ``--help`` from the node module's docstring and the table, then does what every
rclpy main() does: init, build the node, spin until Ctrl-C, SIGTERM or the node says it is
finished, destroy the node, shut down; it returns the exit code (0 done, 2 refused settings,
1 anything else that stopped the node).
"""

from __future__ import annotations

import gc
import signal
import sys
import threading
import time
import traceback
from typing import Any, Callable, Iterable

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from weld_node import parent_watch
from weld_node.parameters import ParameterSpec, ParameterTable, is_builtin

#: Exit codes of run_node.
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_REFUSED = 2

_ROS_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
              bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING,
              list: ParameterType.PARAMETER_STRING_ARRAY}


class ParameterSettingsError(ValueError):
    """A parameter value the table refuses (a string not among its choices, ...)."""


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of a table entry: type, description [unit], range, read_only."""
    desc = ParameterDescriptor(name=spec.name, type=_ROS_TYPES[spec.type],
                               description=spec.full_description, read_only=spec.read_only)
    if spec.low is not None and spec.type is float:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    elif spec.low is not None and spec.type is int:
        desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                           step=1)]
    if spec.choices:
        desc.additional_constraints = 'one of ' + ', '.join(spec.choices)
    return desc


def declare_parameters(node: Node, table: ParameterTable) -> dict[str, Any]:
    """Declare every parameter of table on node; name -> value (overrides applied).

    An integer given for a double (``-p travel_speed:=1``, or ``travel_speed: 1`` in a file) is
    taken as that double: rclpy would refuse it as the wrong type, although the number is
    right, and the entry script's check accepts it. Names the node was given that are not in
    its table are logged once with the closest name (a wildcard ``/**`` file section gives
    every node the others' parameters too, so this warns and does not refuse).

    :raises InvalidParameterValueException: a value outside its range (rclpy's check)
    :raises InvalidParameterTypeException: a value of the wrong type
    :raises ParameterSettingsError: a string not among its choices
    """
    # rclpy keeps the overrides (command line and --params-file) in this dict and reads them
    # in declare_parameter; there is no public way to adjust one before it is declared.
    overrides: dict[str, Parameter] = getattr(node, '_parameter_overrides', {})
    for name, spec in table.items():
        given = overrides.get(name)
        if given is None:
            continue
        # Checked here first so the refusal reads like the entry script's (name, value, unit,
        # range) rather than rclpy's.
        problem = spec.problem(given.value)
        if problem:
            raise ParameterSettingsError(f'{table.node_name}: {problem}')
        if spec.type is float and given.type_ == Parameter.Type.INTEGER:
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
    values = {}
    for name, spec in table.items():
        default = Parameter.Type.STRING_ARRAY if spec.type is list else spec.default
        value = node.declare_parameter(name, default, descriptor(spec)).value
        if spec.type is list:
            value = list(value or [])
        problem = spec.problem(value)
        if problem:
            raise ParameterSettingsError(f'{table.node_name}: {problem}')
        values[name] = value
    unknown = [name for name in overrides if name not in table and not is_builtin(name)]
    if unknown:
        node.get_logger().warning(
            'ignoring parameters this node does not have: '
            + ', '.join(f'{n!r}{table.suggestion(n)}' for n in sorted(unknown)))
    choices = {name: spec for name, spec in table.items() if spec.choices}
    if choices:
        def check_choices(params) -> SetParametersResult:
            for param in params:
                spec = choices.get(param.name)
                problem = spec.problem(param.value) if spec is not None else ''
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
            return SetParametersResult(successful=True)
        node.add_on_set_parameters_callback(check_choices)
    return values


def user_args(argv: list[str]) -> list[str]:
    """The arguments before --ros-args (argv without the program name)."""
    args = list(argv[1:])
    return args[:args.index('--ros-args')] if '--ros-args' in args else args


def help_text(node_class: type, table: ParameterTable, usage_args: str = '') -> str:
    """--help: usage, the node module's docstring, and every parameter of the table."""
    module = sys.modules.get(node_class.__module__)
    doc = (module.__doc__ or '').strip() if module is not None else ''
    usage = (f'usage: {table.node_name} {usage_args + " " if usage_args else ""}'
             '[--ros-args [--params-file FILE] [-p name:=value ...]]')
    return '\n\n'.join(part for part in (usage, doc, table.help_text()) if part)


_SPINNING_THREAD: int | None = None     # native id of run_node's executor thread
_STOP_SIGNAL = threading.Event()         # a SIGINT or SIGTERM came (``_on_stop_signal``)
_STARTING = threading.Event()            # the node is being built: nothing to clean up yet


def _on_stop_signal(signum, frame) -> None:
    """run_node's handler of SIGINT and SIGTERM: it notes the signal, and the spin loop ends
    between two callbacks; the node's cleanup runs, and the context is shut down after it.

    rclpy's own handlers shut the context down the moment the signal came, in the middle of
    whatever callback ran: its next publish failed ("publisher's context is invalid"), and
    Python's SIGINT handler, which rclpy's calls, raised KeyboardInterrupt in it. Either way
    the callback was cut off halfway and the executor logged [FATAL] "Exception in 'timers'
    callback" (in 130 of 1,509 stack runs here, most of them the driver's), and the cleanup
    ran with a dead context: what it logged failed to reach /rosout.

    While the node is being built (a model loading, a port opening), the signal abandons the
    start at once (KeyboardInterrupt, as Python's default): there is nothing to clean up yet,
    and the constructor may take long."""
    _STOP_SIGNAL.set()
    if _STARTING.is_set():
        raise KeyboardInterrupt


def new_executor():
    """The executor of every node process and of the entry script's monitor: rclpy's
    EventsExecutor (C++, in rclpy since jazzy, still under ``experimental``).

    rclpy's SingleThreadedExecutor rebuilds its wait set in Python for every callback: 11 % of
    a core to take 200 messages a second (JointState, 9 subscriptions, a timer), the
    MultiThreadedExecutor 100 % for 340 a second; the EventsExecutor 1.5 % for the same 200.
    Its callbacks run in the thread that spins, as before. Spin it with ``spin_once`` in a loop
    (run_node does): its ``spin()`` (rclpy 7.1) does not return after a SIGINT shut the context
    down, it loops at 95 % of a core.
    """
    return EventsExecutor()


SHUTDOWN_GRACE_S = 0.5   # [s] how long an error is given to turn out to be a stop's


def _failure_code(name: str, exc: Exception, context, grace: float = SHUTDOWN_GRACE_S) -> int:
    """The exit code for an error raised out of the spin, printed: EXIT_FAILED with its
    traceback (a bug), unless a stop signal came (``_on_stop_signal``) or the context was shut
    down (waited for up to grace [s]: rclpy's handlers, where they run, shut it down beside the
    executor, which may raise first). Then it is the end of a stop, EXIT_OK: silent when a
    callback published into a gone context, one line for other errors (the EventsExecutor's
    own, once in about 150 stops of a whole stack with rclpy's handlers: "Unable to convert
    call argument '0' to Python object")."""
    deadline = time.monotonic() + grace
    while context.ok() and not _STOP_SIGNAL.is_set():
        if time.monotonic() >= deadline:
            traceback.print_exception(exc)
            return EXIT_FAILED
        time.sleep(0.01)
    if not _after_shutdown(exc):
        print(f'{name}: while stopping: {type(exc).__name__}: {exc}', file=sys.stderr)
    return EXIT_OK


def _after_shutdown(exc: Exception) -> bool:
    """The error of a publish (or log) made after the context was shut down."""
    return 'context is invalid' in str(exc)


def spinning_thread() -> int | None:
    """The native id of the thread in which run_node spins this process's node, None when the
    node is not run by run_node (a test's executor, someone else's: never to be changed)."""
    return _SPINNING_THREAD


def run_node(node_class: Callable[..., Node], argv: list[str] | None = None, *,
             table: ParameterTable | None = None, node_kwargs: dict | None = None,
             fatal_errors: Iterable[type[BaseException]] = (), fatal_code: int = EXIT_FAILED,
             cleanup: Callable[[Node], None] | None = None,
             finished: Callable[[Node], bool] | None = None, check_help: bool = True,
             parent_gone: Callable[[Node], None] | None = None) -> int:
    """The main() of a node: --help, init, spin, clean shutdown; returns the exit code.

    :param node_class: builds the node (called with node_kwargs);
        its table is ``table`` or the class attribute ``PARAMETERS``
    :param argv: the full command line (program name first); None = sys.argv. Everything
        from --ros-args on goes to rclpy.
    :param table: the node's parameter table (for --help)
    :param node_kwargs: more arguments for node_class (e.g. parameter_overrides)
    :param fatal_errors: exceptions that mean the node cannot run as configured (a missing
        arm file, a bag that is not MCAP): printed as one line, exit fatal_code. Refused
        parameter values always exit EXIT_REFUSED (2).
    :param cleanup: called with the node before it is destroyed (arc off, file closed)
    :param finished: called between spins; True ends the node (a player at the bag's end)
    :param check_help: answer -h/--help here (False when an argparse parser already did)
    :param parent_gone: called with the node when the entry script that started it is gone
        (weld_node.parent_watch), before the node is shut down (the driver: an e-stop)
    :return: 0 after Ctrl-C, SIGTERM or finished; 2 refused settings; fatal_code or 1
    """
    argv = list(sys.argv if argv is None else argv)
    table = table if table is not None else getattr(node_class, 'PARAMETERS', None)
    name = table.node_name if table is not None else getattr(node_class, '__name__', 'node')
    if check_help and any(a in ('-h', '--help') for a in user_args(argv)):
        print(help_text(node_class, table) if table is not None else
              (sys.modules[node_class.__module__].__doc__ or '').strip())
        return EXIT_OK
    fatal = tuple(fatal_errors)
    # SIGINT and SIGTERM end the loop below between two callbacks (_on_stop_signal), not
    # rclpy's handlers, which would shut the context down in the middle of one; the finally
    # below cleans up, destroys the node and then shuts the context down. (Off the main thread
    # Python takes no signal handler: rclpy's then.)
    options = None
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, _on_stop_signal)
        options = SignalHandlerOptions.NO
    rclpy.init(args=argv, signal_handler_options=options)
    context = rclpy.get_default_context()
    node = None
    executor = None
    failure: Exception | None = None
    code = EXIT_OK
    try:
        _STARTING.set()
        try:
            node = node_class(**(node_kwargs or {}))
        finally:
            _STARTING.clear()
        executor = new_executor()
        executor.add_node(node)
        # Everything made so far (modules, tables, the node) lives as long as the process:
        # out of the cyclic collector's way, a full collection no longer walks it while holding
        # the interpreter lock (it took 10 % of camera_sim's main thread and stalled its frames)
        gc.freeze()
        global _SPINNING_THREAD
        _SPINNING_THREAD = threading.get_native_id()
        # Started by weld_stack.py: end when it is gone, should its SIGTERM not have come.
        parent = parent_watch.expected_parent()
        while context.ok() and not _STOP_SIGNAL.is_set() and \
                not (finished is not None and finished(node)):
            if parent is not None and parent_watch.parent_gone(parent):
                node.get_logger().error(f'the entry script (pid {parent}) is gone: '
                                        'shutting down')
                if parent_gone is not None:
                    parent_gone(node)
                break
            executor.spin_once(timeout_sec=parent_watch.WATCH_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidParameterValueException, InvalidParameterTypeException,
            ParameterSettingsError) as exc:
        print(f'{name}: refused to start: {exc}', file=sys.stderr)
        code = EXIT_REFUSED
    except fatal as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        code = fatal_code
    except Exception as exc:
        failure = exc               # judged after the cleanup: the arc goes off first
    finally:
        if node is not None:
            try:
                if cleanup is not None:
                    cleanup(node)
            finally:
                if executor is not None:
                    executor.shutdown(timeout_sec=1.0)
                node.destroy_node()
        if failure is not None:
            code = _failure_code(name, failure, context)
        rclpy.try_shutdown()
    return code
