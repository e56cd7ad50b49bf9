"""The run of the stack: start the node processes, wait until they are up, watch the graph
through the monitor node, start the weld, decide the exit code, and shut everything down in a
safe order (arc off first: e-stop, then the driver, then the other nodes)."""

from __future__ import annotations

import os
import pathlib
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from weld_msgs.msg import ExecutionState, SeamPath
from weld_node.node_runner import new_executor

from weld_supervisor.graph import fastdds_profile_env
from weld_supervisor.monitor import START_RETRY_S, Monitor
from weld_supervisor.options import StackOptions
from weld_supervisor.preflight import discovery_wait, nodes_already_running
from weld_supervisor.processes import NodeProcess, NodeSpec
from weld_supervisor.records import EXEC_NAMES, TORCH_NAMES, Records

# The exit codes of weld_stack.py (documented in its --help and the README).
EXIT_OK = 0              # the weld is done (or a run without the driver stopped cleanly)
EXIT_CHILD_DIED = 1      # a node process died or did not come up
EXIT_REFUSED = 2         # refused to start: a bad option or file, before any process runs
EXIT_ABORTED = 3         # the weld aborted (fault or e-stop), or its start was refused
EXIT_TIMEOUT = 4         # no finished weld in --timeout
EXIT_INTERRUPTED = 130   # Ctrl-C / SIGTERM

SETTLE_S = 0.5           # [s] a seam must stay stable this long before an automatic start
START_ATTEMPTS = 3       # a refused /weld/start is asked this often in all, START_RETRY_S apart
STOP_TIMEOUT_S = 8.0     # [s] a child gets this long to end after SIGINT
LINK_TIMEOUT_S = 10.0    # [s] a simulator gets this long to make its device link
SPINNER_JOIN_S = 5.0     # [s] the monitor's spinner ends within a spin period; this is a bound


def driver_waits_with(execution: list[tuple], trajectories) -> bool:
    """Whether the driver's latest state (Records.execution) is WAITING_START with one of
    trajectories (Records.trajectories: this run's plans by stamp [ns]) loaded.

    Not necessarily the newest: a seam that jitters is replanned faster than the driver's
    state says which plan it took, and the driver replaces its plan by each newer one anyway.
    """
    if not execution:
        return False
    last = execution[-1]
    return last[1] == ExecutionState.STATE_WAITING_START and last[4] in trajectories


class Supervisor:
    """Starts the children, runs the status loop, decides the exit code, stops everything."""

    def __init__(self, options: StackOptions, commands: list[tuple[NodeSpec, list[str]]],
                 run_dir: pathlib.Path, cwd: pathlib.Path | None = None):
        self.options = options
        self.commands = commands
        self.run_dir = run_dir
        self.cwd = cwd
        self.children: list[NodeProcess] = []
        # Without the driver in this process group (--only), there is no weld to start or wait
        # for here: the script watches and reports until it is stopped.
        self.driver_here = any(spec.name == 'weld_driver' for spec, _ in commands)
        self.records = Records(options.run_id)
        self.interrupted = False
        self.started_at: int | None = None     # [ns] wall clock of the start request
        self.start_requested = False
        self.weld_seam: SeamPath | None = None
        self._stable_since: float | None = None
        self._start_refusals = 0
        self._refused_at: float | None = None  # [s] monotonic, of the refusal not yet handled
        self._executing_seen = False
        self._up_at = 0                        # [ns] wall clock when every node was up
        self._last_status = ''
        self._last_print = 0.0

    # --- processes --------------------------------------------------------------------------
    def _start_children(self) -> int | None:
        for spec, cmd in self.commands:
            child = NodeProcess(spec, cmd, self.run_dir, cwd=self.cwd)
            self.children.append(child)
            nice = f' at nice {spec.nice}' if spec.nice else ''
            print(f'weld_stack: started {spec.name} (pid {child.pid}){nice}', flush=True)
            # A node that opens a device made by a simulator needs the device to exist first.
            if not child.wait_for_link(LINK_TIMEOUT_S):
                return self._child_failed(child, f'{spec.link()} did not appear')
        return None

    def _refuse_a_second_owner(self, monitor: Monitor) -> int | None:
        """One weld, one owner: exit 2 when nodes this run would start already run in the
        ROS domain (another stack; its planner could feed our driver, ours its)."""
        names = {spec.ros_node for spec, _ in self.commands if spec.ros_node}
        running = nodes_already_running(monitor, names, wait=discovery_wait())
        if not running:
            return None
        domain = os.environ.get('ROS_DOMAIN_ID', '0')
        print(f'weld_stack: refused to start: weld nodes already run in ROS_DOMAIN_ID {domain}: '
              f'{", ".join(running)} (another stack?); stop them, or give this run another '
              'ROS_DOMAIN_ID', file=sys.stderr, flush=True)
        return EXIT_REFUSED

    def _child_failed(self, child: NodeProcess, why: str) -> int:
        print(f'weld_stack: {child.spec.name} {why}; its last output:\n{child.tail()}',
              file=sys.stderr, flush=True)
        return EXIT_CHILD_DIED

    def _dead_child(self) -> NodeProcess | None:
        return next((c for c in self.children if not c.alive()), None)

    def _wait_until_up(self, monitor: Monitor) -> int | None:
        wanted = {spec.ros_node for spec, _ in self.commands if spec.ros_node}
        deadline = time.monotonic() + self.options.up_timeout
        while True:
            names = {name for name, _ in monitor.get_node_names_and_namespaces()}
            missing = wanted - names
            if not missing:
                print(f'weld_stack: all {len(wanted)} nodes are up', flush=True)
                return None
            dead = self._dead_child()
            if dead is not None:
                return self._child_failed(dead, f'exited with code {dead.popen.returncode}')
            if self.interrupted:
                return EXIT_INTERRUPTED
            if time.monotonic() > deadline:
                print(f'weld_stack: nodes not up after {self.options.up_timeout:.0f} s: '
                      f'{", ".join(sorted(missing))}', file=sys.stderr, flush=True)
                for child in self.children:
                    if child.spec.ros_node in missing:
                        print(f'  {child.spec.name}:\n{child.tail()}', file=sys.stderr)
                return EXIT_CHILD_DIED
            time.sleep(0.1)

    def _stop_children(self, monitor: Monitor | None):
        """Arc off first: e-stop, then the driver, then the other ROS nodes at once (each
        takes a fraction of a second to shut down), then the relay guard and the simulated
        devices in reverse order of their start."""
        # Only a run that started its nodes stops them with an e-stop: a run refused because
        # another stack owns the domain must not e-stop that stack's weld.
        if monitor is not None and self.children:
            try:
                monitor.estop(True)
                time.sleep(0.1)
            except Exception:  # the context may already be gone; the driver stops safely anyway
                pass
        drivers = [c for c in self.children if c.spec.name == 'weld_driver']
        nodes = [c for c in reversed(self.children)
                 if c.spec.ros_node and c.spec.name != 'weld_driver']
        devices = [c for c in reversed(self.children) if not c.spec.ros_node]
        for child in drivers:
            child.stop(timeout=STOP_TIMEOUT_S)
        for child in nodes:
            child.interrupt()
        for child in drivers + nodes + devices:
            code = child.stop(timeout=STOP_TIMEOUT_S)
            if code not in (0, None, -signal.SIGINT, 130):
                print(f'weld_stack: {child.spec.name} ended with code {code}', flush=True)

    # --- the status loop --------------------------------------------------------------------
    def _status(self) -> tuple[str, str, int | None]:
        """The status line, the execution state name, and the exit code if the run is over."""
        r = self.records
        with r.lock:
            seam, plan = r.seam, r.latest_plan
            exec_state = r.execution[-1] if r.execution else None
            torch = r.torch[-1] if r.torch else None
            seam_msgs = r.seam_msgs
            problem = r.plan_problem()
        if seam is not None:
            from weld_geometry.polyline import arc_length
            import numpy as np
            pts = np.array([[p.x, p.y, p.z] for p in seam.points])
            seam_txt = (f'seam {arc_length(pts) * 1e3:.1f} mm '
                        f'(conf {seam.confidence:.2f}, {seam.frames_used} frames)')
        else:
            seam_txt = f'seam not found ({seam_msgs} frames)' if seam_msgs else 'seam: waiting'
        plan_txt = (f'plan {plan.trajectory.points[-1].time_from_start.sec} s '
                    f'@ {plan.travel_speed * 1e3:.1f} mm/s' if plan and plan.trajectory.points
                    else f'no plan ({problem})' if problem else 'no plan')
        state = EXEC_NAMES.get(exec_state[1], '?') if exec_state else 'no driver state'
        progress = f' {exec_state[3] * 100:.0f}%' if exec_state else ''
        arc = TORCH_NAMES.get(torch[1], '?') if torch else '?'
        line = f'{seam_txt} | {plan_txt} | weld {state}{progress} | torch {arc}'
        code = None
        if exec_state and self.start_requested and exec_state[0] > self.started_at:
            if exec_state[1] == ExecutionState.STATE_DONE:
                code = EXIT_OK
            elif exec_state[1] in (ExecutionState.STATE_ABORTED, ExecutionState.STATE_ESTOP):
                print(f'\nweld_stack: weld {state}: {exec_state[5]}', flush=True)
                code = EXIT_ABORTED
        return line, state, code

    def _no_plan_reason(self) -> str:
        """'; no plan: <why>' when the run has no plan and a planning node said why."""
        with self.records.lock:
            problem = '' if self.records.latest_plan else self.records.plan_problem()
        return f'; no plan: {problem}' if problem else ''

    def _print_status(self, line: str):
        now = time.monotonic()
        if sys.stdout.isatty():
            sys.stdout.write('\r' + line[:160].ljust(160))
            sys.stdout.flush()
        elif line != self._last_status and now - self._last_print >= self.options.status_period:
            print(line, flush=True)
            self._last_status, self._last_print = line, now

    def _maybe_start(self, monitor: Monitor):
        """In auto mode, ask the driver to weld once the seam is stable and planned.

        The planner does not replan a seam that has not moved, so the plan in hand may carry
        the stamp of an earlier frame; it is the plan of the current seam once the seam has
        stayed stable for SETTLE_S (time for a replan of the last change to arrive).
        """
        if self.options.start != 'auto' or self.start_requested:
            return
        r = self.records
        with r.lock:
            seam, plan = r.seam, r.latest_plan
            waits = driver_waits_with(r.execution, r.trajectories)
        if seam is None or seam.frames_used < self.options.stable_frames:
            self._stable_since = None
            return
        now = time.monotonic()
        if self._stable_since is None:
            self._stable_since = now
        # The driver answers a start before it has taken the plan with "no plan loaded": the
        # plan reaches it (and its bus process) after it reached this monitor.
        if plan is None or not waits or now - self._stable_since < SETTLE_S:
            return
        monitor.request_start()
        self._weld_begins(seam, time.time_ns() - 1)
        print(f'\nweld_stack: seam stable over {seam.frames_used} frames; starting the weld',
              flush=True)

    def _weld_begins(self, seam, started_at: int) -> None:
        """The weld of this run starts (requested at, or seen executing at, started_at [ns]):
        the run now ends with it. The report's plotting (matplotlib, ~1 s of CPU) is imported
        in the background while it runs, so the report is written that much sooner after."""
        self.start_requested = True
        self.started_at = started_at
        self.weld_seam = seam
        from weld_supervisor import report
        threading.Thread(target=report.load_plotting, name='report-imports',
                         daemon=True).start()

    def _follow_start(self, monitor: Monitor) -> int | None:
        """A refused automatic start: EXIT_ABORTED once it is final, else None.

        A refusal may be transient (the driver's bus process busy beyond the service's wait),
        or an earlier request may have gone through after all ("already executing"). So the
        decision waits START_RETRY_S: an EXECUTING state since the request ends the matter;
        if the driver still waits with our plan, the start is asked again, up to
        START_ATTEMPTS in all; otherwise the run ends with the driver's reason.
        """
        if not self.start_requested or self._executing_seen or self.options.start != 'auto':
            return None
        r = self.records
        with r.lock:
            self._executing_seen = any(e[0] > self.started_at
                                       and e[1] == ExecutionState.STATE_EXECUTING
                                       for e in reversed(r.execution))
            waits = driver_waits_with(r.execution, r.trajectories)
        response = monitor.start_response
        if self._executing_seen or response is None or response.success:
            return None
        now = time.monotonic()
        if self._refused_at is None:
            self._refused_at = now
            self._start_refusals += 1
            print(f'\nweld_stack: the driver refused /weld/start ({self._start_refusals} of '
                  f'{START_ATTEMPTS}): {response.message}', flush=True)
        if now - self._refused_at < START_RETRY_S:
            return None
        self._refused_at = None
        if waits and self._start_refusals < START_ATTEMPTS:
            monitor.retry_start()
            return None
        print(f'\nweld_stack: the weld did not start: {response.message}', file=sys.stderr,
              flush=True)
        return EXIT_ABORTED

    def _notice_operator_start(self, monitor: Monitor) -> bool:
        """In operator mode (--hardware, --start operator), take the driver's first EXECUTING
        state after the nodes came up as the weld's start, so the run then ends like an auto
        run: exit code, report, --timeout. True once, when the start is noticed."""
        if self.options.start == 'auto' or self.start_requested:
            return False
        r = self.records
        with r.lock:
            executing = next((e for e in r.execution if e[0] > self._up_at
                              and e[1] == ExecutionState.STATE_EXECUTING), None)
            seam = r.seam
        if executing is None:
            return False
        monitor.image_wanted = True        # the report's picture
        self._weld_begins(seam, executing[0] - 1)
        print('\nweld_stack: the weld was started (/weld/start); the run ends with it',
              flush=True)
        return True

    # --- run --------------------------------------------------------------------------------
    def _on_signal(self, signum, frame):
        self.interrupted = True

    def run(self) -> int:
        """Run the graph to its end; the exit code (EXIT_*)."""
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)
        # The entry script's own participant (its monitor) announces itself as its nodes do.
        os.environ.update(fastdds_profile_env())
        rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        monitor = Monitor(self.records, tracking=self.options.tracking)
        executor = new_executor()
        executor.add_node(monitor)
        stopping = threading.Event()
        spinner = threading.Thread(target=self._spin, args=(executor, stopping), daemon=True)
        spinner.start()
        code = None
        try:
            code = self._refuse_a_second_owner(monitor)
            if code is None:
                print(f'weld_stack: run folder {self.run_dir} (node logs, device links); run id '
                      f'{self.options.run_id}', flush=True)
                code = self._start_children()
            if code is None:
                code = self._wait_until_up(monitor)
            self._up_at = time.time_ns()
            deadline = time.monotonic() + self.options.timeout
            while code is None:
                time.sleep(0.05)
                if self.interrupted:
                    code = EXIT_INTERRUPTED
                    break
                dead = self._dead_child()
                if dead is not None:
                    code = self._child_failed(dead, f'exited with code {dead.popen.returncode}')
                    break
                if self.driver_here:
                    self._maybe_start(monitor)
                    code = self._follow_start(monitor)
                    if code is not None:
                        break
                    if self._notice_operator_start(monitor):
                        deadline = time.monotonic() + self.options.timeout
                line, _, code = self._status()
                self._print_status(line)
                # Auto start: the weld must be done --timeout after the nodes came up. Operator
                # start: --timeout after the operator's /weld/start (waiting for the operator
                # is not a timeout: nothing moves until then).
                timed = self.options.start == 'auto' or self.start_requested
                if (code is None and self.driver_here and timed
                        and time.monotonic() > deadline):
                    print(f'\nweld_stack: no finished weld after {self.options.timeout:.0f} s'
                          f'{self._no_plan_reason()}', file=sys.stderr)
                    code = EXIT_TIMEOUT
        finally:
            if sys.stdout.isatty():
                print()
            self._stop_children(monitor)
            # The spinner ends before the context does. A thread still inside the executor when
            # the context is shut down and the interpreter exits ended this script with
            # "terminate called without an active exception" (exit 134).
            stopping.set()
            spinner.join(timeout=SPINNER_JOIN_S)
            executor.shutdown()
            monitor.destroy_node()
            rclpy.try_shutdown()
        if self.start_requested:
            self._report()
        print(f'weld_stack: exit {code}; node logs in {self.run_dir}', flush=True)
        return code

    @staticmethod
    def _spin(executor, stopping: threading.Event):
        """Spin the monitor until stopping is set; a callback error (a message that does not
        deserialise, say) is printed once and the monitor keeps listening."""
        reported = set()
        while not stopping.is_set() and executor.context.ok():
            try:
                executor.spin_once(timeout_sec=0.1)
            except ExternalShutdownException:
                return
            except Exception as exc:  # the monitor must outlive one bad message
                if not executor.context.ok():
                    return
                if type(exc) not in reported:
                    reported.add(type(exc))
                    print(f'weld_stack: monitor: {type(exc).__name__}: {exc}', file=sys.stderr,
                          flush=True)

    def _report(self):
        from weld_supervisor import report
        if self.weld_seam is None:
            print('weld_stack: no report: no seam of this run was heard', file=sys.stderr)
            return
        from weld_supervisor.graph import RELAY_EVENTS
        self.records.load_relay_events(self.run_dir / RELAY_EVENTS)
        try:
            summary = report.write_report(self.records, self.weld_seam, self.options.report,
                                          self.started_at)
        except report.ReportError as exc:
            print(f'weld_stack: no report: {exc}', file=sys.stderr)
            return
        print(report.format_summary(summary), flush=True)
        print(f'weld_stack: report in {self.options.report}/ (summary.json, report.png)',
              flush=True)
