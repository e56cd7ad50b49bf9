"""The run loop of weld_stack.py: start the node processes, wait until they are up, watch the
graph through a monitor node, start the weld, and shut everything down in a safe order.

The monitor node lives in this process, in the user's ROS domain, so what it sees is what
`ros2 topic echo` sees.
"""

from __future__ import annotations

import collections
import pathlib
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from weld_msgs import qos
from weld_msgs.msg import ExecutionState, SeamPath, TorchState, WeldTrajectory

# Exit codes of a run (weld_stack.py adds 2: refused to start, before any process runs).
EXIT_OK, EXIT_CHILD_DIED, EXIT_ABORTED, EXIT_TIMEOUT = 0, 1, 3, 4
EXIT_INTERRUPTED = 130
SETTLE_S = 0.5   # [s] a seam must stay stable this long before an automatic start

EXEC_NAMES = {v: k[len('STATE_'):] for k, v in vars(ExecutionState).items()
              if k.startswith('STATE_') and isinstance(v, int)}
TORCH_NAMES = {v: k[len('STATE_'):] for k, v in vars(TorchState).items()
               if k.startswith('STATE_') and isinstance(v, int)}


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _history(profile: QoSProfile, depth: int) -> QoSProfile:
    """The same reliability and durability as the publisher's profile, with a deeper queue, so
    no state transition is lost between two looks."""
    return QoSProfile(depth=depth, reliability=profile.reliability,
                      durability=profile.durability)


class Records:
    """Everything the monitor heard that the status line and the report need."""

    def __init__(self):
        self.lock = threading.Lock()
        self.seam: SeamPath | None = None           # latest found seam
        self.seam_msgs = 0
        self.ground_truth: SeamPath | None = None
        self.seam_image: Image | None = None
        self.trajectories: collections.OrderedDict[int, WeldTrajectory] = \
            collections.OrderedDict()
        self.latest_plan: WeldTrajectory | None = None
        self.execution: list[tuple[int, int, float, float, int, str]] = []
        self.joint_states: list[tuple[int, list[float]]] = []
        self.torch: list[tuple[int, int, bool]] = []


class Monitor(Node):
    """Subscribes to the stack's topics and records them; offers e-stop and start."""

    def __init__(self, records: Records):
        super().__init__('weld_stack_monitor')
        self.records = records
        deep = _history(qos.LATCHED, 100)
        self.create_subscription(SeamPath, qos.SEAM_PATH, self._on_seam, deep)
        self.create_subscription(SeamPath, qos.GROUND_TRUTH_SEAM, self._on_ground_truth, deep)
        # The detector draws /weld/seam_image only while someone listens; the report needs one
        # picture, so the monitor listens from the weld start until it has one.
        self._image_sub = None
        self.image_wanted = False
        self.create_subscription(WeldTrajectory, qos.TRAJECTORY, self._on_plan, deep)
        self.create_subscription(ExecutionState, qos.EXECUTION_STATE, self._on_exec, deep)
        self.create_subscription(TorchState, qos.TORCH_STATE, self._on_torch, deep)
        self.create_subscription(JointState, qos.JOINT_STATES, self._on_joints,
                                 _history(qos.FEEDBACK, 500))
        self.estop_pub = self.create_publisher(Bool, qos.ESTOP, qos.qos_for(qos.ESTOP))
        # The client is made when the first start is wanted, after the driver is up, and the
        # call is made from this node's executor thread. A client that exists before its server
        # was seen to have its first request answered only a minute later (Fast DDS, jazzy).
        self.start_client = None
        self._start_wanted = False
        self._start_future = None
        self._start_sent_at = 0.0
        self.start_response: Trigger.Response | None = None
        self.create_timer(0.05, self._start_tick)

    def _on_seam(self, msg: SeamPath):
        with self.records.lock:
            self.records.seam_msgs += 1
            if msg.found:
                self.records.seam = msg

    def _on_ground_truth(self, msg: SeamPath):
        with self.records.lock:
            self.records.ground_truth = msg

    def _on_seam_image(self, msg: Image):
        with self.records.lock:
            self.records.seam_image = msg

    def _on_plan(self, msg: WeldTrajectory):
        with self.records.lock:
            self.records.latest_plan = msg
            self.records.trajectories[stamp_ns(msg.header.stamp)] = msg
            while len(self.records.trajectories) > 200:
                self.records.trajectories.popitem(last=False)

    def _on_exec(self, msg: ExecutionState):
        with self.records.lock:
            self.records.execution.append((stamp_ns(msg.header.stamp), msg.state,
                                           msg.time_from_start, msg.progress,
                                           stamp_ns(msg.plan_stamp), msg.reason))

    def _on_torch(self, msg: TorchState):
        with self.records.lock:
            self.records.torch.append((stamp_ns(msg.header.stamp), msg.state, msg.arc_on))

    def _on_joints(self, msg: JointState):
        with self.records.lock:
            self.records.joint_states.append((stamp_ns(msg.header.stamp),
                                              list(msg.position)))

    def request_start(self):
        """Ask the driver to execute its plan; retried until the driver answers."""
        self._start_wanted = True
        self.image_wanted = True

    def _image_tick(self):
        have = self.records.seam_image is not None
        if self.image_wanted and not have and self._image_sub is None:
            self._image_sub = self.create_subscription(Image, qos.SEAM_IMAGE, self._on_seam_image,
                                                       qos.qos_for(qos.SEAM_IMAGE))
        elif have and self._image_sub is not None:
            self.destroy_subscription(self._image_sub)
            self._image_sub = None

    def _start_tick(self):
        self._image_tick()
        if not self._start_wanted or self.start_response is not None:
            return
        if self._start_future is not None and self._start_future.done():
            self.start_response = self._start_future.result()
            return
        if self.start_client is None:
            self.start_client = self.create_client(Trigger, qos.START_SERVICE)
        if self._start_future is None or time.monotonic() - self._start_sent_at > 3.0:
            if self.start_client.service_is_ready():
                self._start_future = self.start_client.call_async(Trigger.Request())
                self._start_sent_at = time.monotonic()

    def estop(self, on: bool):
        self.estop_pub.publish(Bool(data=on))


class Supervisor:
    """Starts the children, runs the status loop, decides the exit code, stops everything."""

    def __init__(self, args, commands, run_dir: pathlib.Path, child_cls):
        self.args = args
        self.commands = commands
        self.run_dir = run_dir
        self.child_cls = child_cls
        self.children = []
        # Without the driver in this process group (--only), there is no weld to start or wait
        # for here: the script watches and reports until it is stopped.
        self.driver_here = any(spec.name == 'weld_driver' for spec, _ in commands)
        self.records = Records()
        self.interrupted = False
        self.started_at = None
        self.start_requested = False
        self.weld_seam: SeamPath | None = None
        self._stable_since: float | None = None
        self._last_status = ''
        self._last_print = 0.0

    # --- processes --------------------------------------------------------------------------
    def _start_children(self) -> int | None:
        for spec, cmd in self.commands:
            child = self.child_cls(spec, cmd, self.run_dir)
            self.children.append(child)
            print(f'weld_stack: started {spec.name} (pid {child.popen.pid})', flush=True)
            # A node that opens a device made by a simulator needs the device to exist first.
            link = self._link_of(spec)
            if link is not None:
                deadline = time.monotonic() + 10.0
                while not link.exists() and child.alive() and time.monotonic() < deadline:
                    time.sleep(0.02)
                if not link.exists():
                    return self._child_failed(child, f'{link} did not appear')
        return None

    @staticmethod
    def _link_of(spec) -> pathlib.Path | None:
        if '--link' in spec.args:
            return pathlib.Path(spec.args[spec.args.index('--link') + 1])
        return None

    def _child_failed(self, child, why: str) -> int:
        print(f'weld_stack: {child.spec.name} {why}; its last output:\n{child.tail()}',
              file=sys.stderr, flush=True)
        return EXIT_CHILD_DIED

    def _dead_child(self):
        return next((c for c in self.children if not c.alive()), None)

    def _wait_until_up(self, monitor: Monitor) -> int | None:
        wanted = {spec.ros_node for spec, _ in self.commands if spec.ros_node}
        deadline = time.monotonic() + self.args.up_timeout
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
                print(f'weld_stack: nodes not up after {self.args.up_timeout:.0f} s: '
                      f'{", ".join(sorted(missing))}', file=sys.stderr, flush=True)
                for child in self.children:
                    if child.spec.ros_node in missing:
                        print(f'  {child.spec.name}:\n{child.tail()}', file=sys.stderr)
                return EXIT_CHILD_DIED
            time.sleep(0.1)

    def _stop_children(self, monitor: Monitor | None):
        """Arc off first: e-stop, then the driver, then everything else in reverse order."""
        if monitor is not None:
            try:
                monitor.estop(True)
                time.sleep(0.1)
            except Exception:  # the context may already be gone; the driver stops safely anyway
                pass
        drivers = [c for c in self.children if c.spec.name == 'weld_driver']
        rest = [c for c in reversed(self.children) if c.spec.name != 'weld_driver']
        for child in drivers + rest:
            code = child.stop(timeout=8.0)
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
        if seam is not None:
            from weld_kinematics.path_metrics import path_length
            import numpy as np
            pts = np.array([[p.x, p.y, p.z] for p in seam.points])
            seam_txt = (f'seam {path_length(pts) * 1e3:.1f} mm '
                        f'(conf {seam.confidence:.2f}, {seam.frames_used} frames)')
        else:
            seam_txt = f'seam not found ({seam_msgs} frames)' if seam_msgs else 'seam: waiting'
        plan_txt = (f'plan {plan.trajectory.points[-1].time_from_start.sec} s '
                    f'@ {plan.travel_speed * 1e3:.1f} mm/s' if plan and plan.trajectory.points
                    else 'no plan')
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

    def _print_status(self, line: str):
        now = time.monotonic()
        if sys.stdout.isatty():
            sys.stdout.write('\r' + line[:160].ljust(160))
            sys.stdout.flush()
        elif line != self._last_status and now - self._last_print >= self.args.status_period:
            print(line, flush=True)
            self._last_status, self._last_print = line, now

    def _maybe_start(self, monitor: Monitor):
        """In auto mode, ask the driver to weld once the seam is stable and planned.

        The planner does not replan a seam that has not moved, so the plan in hand may carry
        the stamp of an earlier frame; it is the plan of the current seam once the seam has
        stayed stable for SETTLE_S (time for a replan of the last change to arrive).
        """
        if self.args.start != 'auto' or self.start_requested:
            return
        r = self.records
        with r.lock:
            seam, plan = r.seam, r.latest_plan
        if seam is None or seam.frames_used < self.args.stable_frames:
            self._stable_since = None
            return
        now = time.monotonic()
        if self._stable_since is None:
            self._stable_since = now
        if plan is None or now - self._stable_since < SETTLE_S:
            return
        monitor.request_start()
        self.start_requested = True
        self.started_at = time.time_ns() - 1
        self.weld_seam = seam
        print(f'\nweld_stack: seam stable over {seam.frames_used} frames; starting the weld',
              flush=True)

    # --- run --------------------------------------------------------------------------------
    def _on_signal(self, signum, frame):
        self.interrupted = True

    def run(self) -> int:
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)
        rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        monitor = Monitor(self.records)
        executor = MultiThreadedExecutor(num_threads=2)
        executor.add_node(monitor)
        spinner = threading.Thread(target=self._spin, args=(executor,), daemon=True)
        spinner.start()
        code = None
        print(f'weld_stack: run folder {self.run_dir} (node logs, device links)', flush=True)
        try:
            code = self._start_children()
            if code is None:
                code = self._wait_until_up(monitor)
            deadline = time.monotonic() + self.args.timeout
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
                line, _, code = self._status()
                self._print_status(line)
                if (code is None and self.driver_here and self.args.start == 'auto'
                        and time.monotonic() > deadline):
                    print(f'\nweld_stack: no finished weld after {self.args.timeout:.0f} s',
                          file=sys.stderr)
                    code = EXIT_TIMEOUT
        finally:
            if sys.stdout.isatty():
                print()
            self._stop_children(monitor)
            executor.shutdown()
            monitor.destroy_node()
            rclpy.try_shutdown()
        if self.start_requested:
            self._report()
        print(f'weld_stack: exit {code}; node logs in {self.run_dir}', flush=True)
        return code

    @staticmethod
    def _spin(executor):
        try:
            executor.spin()
        except (ExternalShutdownException, Exception):
            pass

    def _report(self):
        import weld_report
        try:
            summary = weld_report.write_report(self.records, self.weld_seam, self.args.report,
                                               self.started_at)
        except weld_report.ReportError as exc:
            print(f'weld_stack: no report: {exc}', file=sys.stderr)
            return
        print(weld_report.format_summary(summary), flush=True)
        print(f'weld_stack: report in {self.args.report}/ (summary.json, report.png)', flush=True)
