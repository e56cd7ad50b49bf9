"""What the monitor node heard during a run: the records the status line, the exit code and the
weld report are made from (no rclpy; the message classes only)."""

from __future__ import annotations

import collections
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import Image
from weld_msgs.msg import ExecutionState, SeamPath, TorchState, TrackingCorrection, WeldTrajectory

EXEC_NAMES = {v: k[len('STATE_'):] for k, v in vars(ExecutionState).items()
              if k.startswith('STATE_') and isinstance(v, int)}
TORCH_NAMES = {v: k[len('STATE_'):] for k, v in vars(TorchState).items()
               if k.startswith('STATE_') and isinstance(v, int)}
MAX_TRAJECTORIES = 200     # plans kept by stamp, so the report finds the one executed
MAX_GROUND_TRUTHS = 20000  # moving ground truth kept (30 fps for 11 minutes)
#: The nodes that turn a seam into a plan: their /diagnostics say why no plan came.
PLANNING_NODES = ('anfis_ik', 'trajectory_planner')


def stamp_ns(stamp) -> int:
    """A builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Records:
    """Everything the monitor heard that the status line and the report need.

    Written by the monitor's executor threads and read by the supervisor: hold `lock`.
    Tuples: execution (stamp_ns, state, time_from_start [s], progress, plan_stamp_ns, reason),
    joint_states (stamp_ns, positions [rad]), torch (stamp_ns, state, arc_on),
    relay_switches (wall clock ns, relay, on): what relay_guard wrote to the board.
    With plates that move (the live simulated camera), ground_truths holds every ground truth
    (stamp_ns, points (N, 3) [m]); tracked (stamp_ns, found, reason) every seam measured
    during the weld; corrections every TrackingCorrection of our run.
    """

    def __init__(self, run_id: str = ''):
        self.lock = threading.Lock()
        self.run_id = run_id                        # seams and plans of other runs are not ours
        self.other_run = 0                          # ... and counted here
        self.seam: SeamPath | None = None           # latest found seam
        self.seam_msgs = 0
        self.ground_truth: SeamPath | None = None
        self.ground_truths: list[tuple[int, list[tuple[float, float, float]]]] = []
        self.tracked: list[tuple[int, bool, str]] = []
        self.corrections: list[TrackingCorrection] = []
        self.seam_image: Image | None = None
        self.trajectories: collections.OrderedDict[int, WeldTrajectory] = \
            collections.OrderedDict()
        self.latest_plan: WeldTrajectory | None = None
        self.execution: list[tuple[int, int, float, float, int, str]] = []
        self.joint_states: list[tuple[int, list[float]]] = []
        self.torch: list[tuple[int, int, bool]] = []
        self.relay_switches: list[tuple[int, int, bool]] = []
        self.plan_problems: dict[str, str] = {}     # node -> its last WARN/ERROR ('' when OK)

    def _ours(self, msg) -> bool:
        if msg.run_id == self.run_id:
            return True
        self.other_run += 1
        return False

    def add_seam(self, msg: SeamPath):
        with self.lock:
            if not self._ours(msg):
                return
            self.seam_msgs += 1
            if msg.found:
                self.seam = msg

    def add_plan(self, msg: WeldTrajectory):
        with self.lock:
            if not self._ours(msg):
                return
            self.latest_plan = msg
            self.trajectories[stamp_ns(msg.header.stamp)] = msg
            while len(self.trajectories) > MAX_TRAJECTORIES:
                self.trajectories.popitem(last=False)

    def add_ground_truth(self, msg: SeamPath):
        with self.lock:
            self.ground_truth = msg
            if msg.found and len(msg.points) >= 2:
                self.ground_truths.append((stamp_ns(msg.header.stamp),
                                           [(p.x, p.y, p.z) for p in msg.points]))
                del self.ground_truths[:-MAX_GROUND_TRUTHS]

    def add_tracked(self, msg: SeamPath):
        with self.lock:
            if self._ours(msg):
                self.tracked.append((stamp_ns(msg.header.stamp), msg.found, msg.reason))

    def add_correction(self, msg: TrackingCorrection):
        with self.lock:
            if self._ours(msg):
                self.corrections.append(msg)

    def add_execution(self, msg: ExecutionState):
        with self.lock:
            self.execution.append((stamp_ns(msg.header.stamp), msg.state, msg.time_from_start,
                                   msg.progress, stamp_ns(msg.plan_stamp), msg.reason))

    def add_diagnostics(self, msg: DiagnosticArray):
        """Keep what the planning nodes of this run last said was wrong ('' once OK)."""
        with self.lock:
            for status in msg.status:
                node = status.name.split(':')[0]
                run = [kv.value for kv in status.values if kv.key == 'run_id']
                if node not in PLANNING_NODES or run != [self.run_id]:
                    continue
                bad = status.level in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR)
                self.plan_problems[node] = status.message if bad else ''

    def plan_problem(self) -> str:
        """Why the seam gave no plan, from the first planning node that said ('' if none);
        hold `lock`."""
        for node in PLANNING_NODES:
            if self.plan_problems.get(node):
                return f'{node}: {self.plan_problems[node]}'
        return ''

    def add_torch(self, msg: TorchState):
        with self.lock:
            self.torch.append((stamp_ns(msg.header.stamp), msg.state, msg.arc_on))

    def add_joints(self, stamp, positions) -> None:
        with self.lock:
            self.joint_states.append((stamp_ns(stamp), list(positions)))

    def load_relay_events(self, path) -> int:
        """Read relay_guard's --events file (JSON lines: t_ns, relay, on, by, reason): the
        relay switches as the board saw them, also those the driver could not report (it
        died). Returns how many; 0 when there is no such file."""
        import json
        import pathlib
        path = pathlib.Path(path)
        if not path.is_file():
            return 0
        switches = []
        for line in path.read_text().splitlines():
            try:
                event = json.loads(line)
                switches.append((int(event['t_ns']), int(event['relay']), bool(event['on'])))
            except (ValueError, KeyError, TypeError):
                continue          # a line cut by a kill: the lines before it still count
        with self.lock:
            self.relay_switches = switches
        return len(switches)
