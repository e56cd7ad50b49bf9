"""Test harness shared by every package's tests.

- The whole run gets its own ROS_DOMAIN_ID (claimed with a lock file, so concurrent runs on one
  machine never share one) and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; every process a test
  starts inherits them (and WELD_STACK_DOMAIN_CHECK_S=0.5: no other stack can be there).
- ``ros_context``: an rclpy Context private to one test, with a node in it.
- ``spawn``: start a node or script as a separate process; stopped (SIGINT, then SIGKILL) after
  the test, its output shown when the test fails.
- ``wait_for_message``: the first message on a topic, received in a private context.
- ``bus_sim``, ``welder``, ``arm``: the software servo bus and welder (weld_sim) as processes on
  pseudo-terminals, and the arm model.
"""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parent


def pytest_configure(config):
    from weld_supervisor.ros_domain import claim_domain_id
    os.environ['ROS_DOMAIN_ID'] = str(claim_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    # The domain is this run's alone, so the entry script's watch for another stack's nodes
    # (3 s per run) is cut to 0.5 s; the test of a second stack restores it for that stack.
    os.environ['WELD_STACK_DOMAIN_CHECK_S'] = '0.5'
    # Tests publish raw 1280x1024 frames (up to 3.9 MB) from this process and its children:
    # the stack's large-frame Fast DDS profile (shared memory instead of lossy UDP fragments,
    # and a participant announced for its first 6 s), as the entry script gives its camera
    # publishers. The entry script still gives its own nodes their profiles.
    from weld_supervisor.graph import fastdds_profile_env
    os.environ.update(fastdds_profile_env(camera=True))


@pytest.fixture(autouse=True)
def test_process_keeps_normal_priority():
    """No test may leave the test process's own thread real-time (a node under test raising
    the thread that spins it): everything started afterwards would inherit it and starve the
    host."""
    yield
    policy = os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK
    if policy != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        pytest.fail(f'the test left the test process at scheduling policy {policy} '
                    '(real-time); it must not raise threads it does not own')


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")


class RosTestContext:
    """A private rclpy context with one node and an executor to spin it."""

    def __init__(self, name: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout: float, step: float = 0.05) -> bool:
        """Spin until predicate() is true or timeout [s] passes; return predicate()."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step)
        return bool(predicate())

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def ros_context(request):
    ctx = RosTestContext('test_' + request.node.name.split('[')[0][:40])
    yield ctx
    ctx.close()


class Process:
    """A child process started by a test; output goes to a log file."""

    def __init__(self, args, log_path: pathlib.Path, env=None, cwd=None):
        self.args = [str(a) for a in args]
        self.log_path = log_path
        self._log = open(log_path, 'wb')
        self.popen = subprocess.Popen(self.args, stdout=self._log, stderr=subprocess.STDOUT,
                                      env=env, cwd=cwd or ROOT, start_new_session=True)

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, sig=signal.SIGINT, timeout: float = 10.0) -> int:
        """Send sig, wait up to timeout [s], then SIGKILL the process group; return the code."""
        if self.popen.poll() is None:
            try:
                self.popen.send_signal(sig)
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(5)
        self._log.close()
        return self.popen.returncode


@pytest.fixture
def spawn(request, tmp_path):
    """spawn(args..., env=None) starts a process; a leading 'ros2_ws:pkg/exe' runs a node."""
    procs: list[Process] = []

    def start(*args, env=None, cwd=None, name=None):
        args = list(args)
        if isinstance(args[0], str) and args[0].startswith('node:'):
            pkg, exe = args[0][len('node:'):].split('/')
            args[0] = ROOT / 'ros2_ws' / 'install' / pkg / 'lib' / pkg / exe
            if not args[0].exists():
                raise FileNotFoundError(f'no executable {exe} in package {pkg}: {args[0]}')
            args.insert(0, sys.executable)
        full_env = dict(os.environ, **(env or {}))
        label = name or pathlib.Path(str(args[1] if args[0] == sys.executable else args[0])).stem
        proc = Process(args, tmp_path / f'{label}-{len(procs)}.log', env=full_env, cwd=cwd)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        proc.stop()
    if getattr(request.node, 'rep_call_failed', False):
        for proc in procs:
            sys.stderr.write(f'\n--- output of {proc.args}:\n{proc.output()[-4000:]}\n')


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.when == 'call':
        item.rep_call_failed = report.failed


@pytest.fixture
def wait_for_message(ros_context):
    """wait_for_message(topic, msg_type, qos, timeout=10.0) -> the first message, or None."""
    from weld_msgs.qos import qos_for

    def wait(topic, msg_type, qos=None, timeout: float = 10.0, predicate=None):
        got = []

        def on_msg(msg):
            if predicate is None or predicate(msg):
                got.append(msg)
        sub = ros_context.node.create_subscription(msg_type, topic, on_msg,
                                                   qos or qos_for(topic))
        try:
            ros_context.spin_until(lambda: bool(got), timeout)
        finally:
            ros_context.node.destroy_subscription(sub)
        return got[0] if got else None

    return wait


# The simulated cell (weld_sim) as real processes: used by weld_driver's and weld_sim's tests.

class SimProcess:
    """A running simulator: its pty link, control socket and process."""

    def __init__(self, proc, link: pathlib.Path, sock: pathlib.Path):
        self.proc, self.port, self.sock = proc, str(link), str(sock)

    def control(self, **request) -> dict:
        from weld_sim.sim_control import request as send
        return send(self.sock, **request)


def _wait_for(paths, proc, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.exists() for p in paths):
            return
        if not proc.alive():
            break
        time.sleep(0.05)
    raise RuntimeError(f'simulator did not come up: {proc.output()[-2000:]}')


@pytest.fixture
def bus_sim(spawn, tmp_path):
    """servo_bus_sim with servos 1,2,3 on tmp_path/ttyWELD0, control tmp_path/bus.sock."""
    link, sock = tmp_path / 'ttyWELD0', tmp_path / 'bus.sock'
    proc = spawn('node:weld_sim/servo_bus_sim', '--link', link, '--control', sock,
                 name='servo_bus_sim')
    _wait_for([link, sock], proc)
    return SimProcess(proc, link, sock)


@pytest.fixture
def welder(spawn, tmp_path):
    """welder_sim on tmp_path/ttyTORCH0, control tmp_path/welder.sock."""
    link, sock = tmp_path / 'ttyTORCH0', tmp_path / 'welder.sock'
    proc = spawn('node:weld_sim/welder_sim', '--link', link, '--control', sock,
                 name='welder_sim')
    _wait_for([link, sock], proc)
    return SimProcess(proc, link, sock)


@pytest.fixture
def arm():
    from weld_geometry.arm_model import load_arm
    return load_arm()


def _check_travel_speed(summary: dict) -> None:
    """A whole-stack weld's summary: the torch travelled at the planned speed, or slower only
    by time its plan clock stood still. A host that takes a CPU away (this shared VM: 100 ms
    at a time, 0.5-1 times a second when busy) holds the plan for that long (the clock stops,
    nothing skips ahead), so the average speed drops and the arc time grows by the same time
    (measured: 18.0 of 20 mm/s, arc 10.6 s of 9.6 planned). Never faster, never a shorter arc;
    and a wrong unit (2x, 0.5x) still fails."""
    planned, achieved = summary['planned_travel_speed_mm_s'], summary['achieved_travel_speed_mm_s']
    assert 0.75 * planned < achieved < 1.03 * planned, summary
    assert summary['arc_on_s'] > 0.97 * summary['planned_arc_on_s'], summary


@pytest.fixture
def check_travel_speed():
    """The rule of _check_travel_speed, for the end-to-end tests (a fixture: the suite imports
    test files in importlib mode, so a helper module beside them would not be importable)."""
    return _check_travel_speed
