"""The driver node's side of seam tracking (issue 14): /weld/seam_tracked in, corrections of the
running plan to the bus process, /weld/tracking_correction out, tracking counts for
/diagnostics. The correction itself is plan_correction's (pure); this module converts the
messages and runs it in a worker thread of its own, never in a callback.
"""

from __future__ import annotations

import collections
import threading
import time

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from weld_msgs.msg import SeamPath, TrackingCorrection
from weld_msgs.qos import SEAM_TRACKED, TRACKING_CORRECTION, qos_for
from weld_msgs.tracking import END_OF_SEAM_PREFIX  # the seam is not lost on its last stretch
from weld_node.node_runner import spinning_thread
from weld_node.realtime import quick_thread_switches, set_tracking_priority
from weld_node.run_id import RunFilter

from weld_driver import plan_correction as pc
from weld_driver import plan_executor as ex
from weld_driver.bus_process import BusState

#: weld_driver parameter -> plan_correction.TrackingLimits field.
TRACKING_LIMITS = {'tracking_max_lateral_offset': 'max_lateral_offset',
                   'tracking_max_correction_rate': 'max_correction_rate',
                   'tracking_max_correction_accel': 'max_correction_accel',
                   'tracking_max_lost_distance': 'max_lost_distance'}
#: Plans kept for tracking (by stamp): the executing one is among the last few received.
PLANS_KEPT = 4


def _percentiles_ms(values) -> tuple[str, str]:
    if not values:
        return '', ''
    p50, p99 = np.percentile(np.asarray(values, dtype=float) * 1000.0, [50, 99])
    return f'{p50:.2f}', f'{p99:.2f}'


class Tracking:
    """The node's side of seam tracking: /weld/seam_tracked in, corrections to the bus process,
    /weld/tracking_correction out. The work (plan_correction.SeamTracker) runs in a thread of
    its own: the callback only keeps the newest message, so the executor is never blocked and
    the control loop (in the bus process) never waits for it.
    """

    def __init__(self, node):   # the weld_driver DriverNode
        self.node = node
        self.log = node.get_logger()
        self.limits = pc.TrackingLimits(**{
            field: node.param(name) for name, field in TRACKING_LIMITS.items()})
        self.runs = RunFilter(node.param('run_id'), f'SeamPath on {SEAM_TRACKED}',
                              self.log.warning)
        self.pub = node.create_publisher(TrackingCorrection, TRACKING_CORRECTION,
                                         qos_for(TRACKING_CORRECTION))
        node.create_subscription(SeamPath, SEAM_TRACKED, self._on_seam, qos_for(SEAM_TRACKED))
        self._plans: collections.OrderedDict = collections.OrderedDict()
        self._lock = threading.Lock()
        # (points or None, image stamp [s], the stamp as (sec, nanosec): kept exact, whether
        # the detector said the seam ends at the torch, time.time() of its reception [s])
        self._newest: tuple | None = None
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.tracker: pc.SeamTracker | None = None
        self._untrackable: dict[tuple[int, int], str] = {}
        self._missing_warned: set = set()
        self.received = self.not_found = 0
        self.accepted = self.refused = self.ended = 0
        self.latency: collections.deque = collections.deque(maxlen=2000)   # [s]
        self.compute: collections.deque = collections.deque(maxlen=2000)   # [s]
        # [s] this driver's share of the latency: reception of the seam -> bus process took it
        self.in_driver: collections.deque = collections.deque(maxlen=2000)
        quick_thread_switches()   # a seam's worker gets the lock from the executor at once
        # the node's executor takes /weld/seam_tracked: at the tracking priority while a plan
        # executes, when it is run_node's (a test's executor is left alone)
        self._executor_raised = False
        self._thread = threading.Thread(target=self._run, name='weld_driver_tracking',
                                        daemon=True)
        self._thread.start()

    # --- from the node's callbacks ------------------------------------------------------------
    def keep_plan(self, plan: ex.Plan) -> None:
        with self._lock:
            self._plans[plan.stamp] = plan
            while len(self._plans) > PLANS_KEPT:
                self._plans.popitem(last=False)

    def set_limits(self, limits: pc.TrackingLimits) -> None:
        self.limits = limits
        tracker = self.tracker
        if tracker is not None:
            tracker.limits = limits

    def _on_seam(self, msg: SeamPath) -> None:
        if not self.runs.accept(msg.run_id):
            return
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        points = None
        if msg.found and len(msg.points) > 0:
            points = np.array([(p.x, p.y, p.z) for p in msg.points], dtype=float)
        end_of_seam = not msg.found and msg.reason.startswith(END_OF_SEAM_PREFIX)
        with self._lock:
            self.received += 1
            if points is None:
                self.not_found += 1
            self._newest = (points, stamp, (msg.header.stamp.sec, msg.header.stamp.nanosec),
                            end_of_seam, time.time())
        self._wake.set()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(2.0)

    # --- the worker ---------------------------------------------------------------------------
    def _run(self) -> None:
        # real-time LEVEL_TRACKING (below the bus loop): a correction never waits behind the
        # host's other work; it sleeps unless a seam arrives, and a step takes ~2 ms
        why = set_tracking_priority(True, [threading.get_native_id()])
        if why:
            self.log.warning(f'tracking at normal priority: {why}; corrections may come late '
                             'on a busy host')
        while not self._stop.is_set():
            self._wake.wait(0.02)       # also without messages: the lost-seam distance grows
            self._wake.clear()
            try:
                self._step()
            except Exception as exc:    # tracking must never take the driver down
                self.log.error(f'tracking: {exc!r}')

    def _tracker_for(self, state: BusState) -> pc.SeamTracker | None:
        stamp = tuple(state.plan_stamp)
        if self.tracker is not None and tuple(self.tracker.plan.stamp) == stamp:
            return self.tracker
        self.tracker = None
        if stamp in self._untrackable:
            return None
        with self._lock:
            plan = self._plans.get(stamp)
        if plan is None:
            if stamp not in self._missing_warned:
                self._missing_warned.add(stamp)
                self.log.warning(f'tracking: the executing plan stamped {stamp} is not known '
                                 'here; it runs uncorrected')
            return None
        try:
            self.tracker = pc.SeamTracker(plan, self.node.arm, self.limits)
        except pc.TrackingError as exc:
            self._untrackable[stamp] = str(exc)
            self.log.error(f'tracking: the plan stamped {stamp} cannot be tracked ({exc}); it '
                           'runs uncorrected')
            return None
        self.log.info(f'tracking the plan stamped {stamp}: weld of '
                      f'{self.tracker.geometry.length * 1000:.1f} mm')
        return self.tracker

    def _step(self) -> None:
        with self._lock:
            item, self._newest = self._newest, None
        state = self.node.bus.state
        executing = state is not None and state.executing
        executor = spinning_thread()
        if executor and executing != self._executor_raised:
            self._executor_raised = executing
            set_tracking_priority(executing, [executor])
        if state is None or not state.executing or not self.node.bus.alive():
            if state is not None and not state.executing:
                self.tracker = None
            return
        tracker = self._tracker_for(state)
        if tracker is None:
            return
        # the plan time now: the bus process's last report, aged (one monotonic clock)
        t_now = state.time_from_start + max(0.0, time.monotonic() - state.stamp)
        started = time.perf_counter()
        if item is not None:
            points, stamp, exact, end_of_seam, t_received = item
            age = max(0.0, time.time() - stamp)
            decision = tracker.on_end_of_seam(t_now - age) if end_of_seam else \
                tracker.on_seam(points, t_now, t_now - age)
        else:
            stamp = exact = t_received = None
            decision = tracker.check_lost(t_now)
        if decision is None or decision.kind == pc.SKIP:
            return
        if decision.kind == pc.CORRECT:
            self.compute.append(time.perf_counter() - started)
            ok, text, t_wall = self.node.bus.correct(decision.profile)
            if ok:
                tracker.accepted(decision)
                self.accepted += 1
                self.latency.append(t_wall - stamp)
                self.in_driver.append(t_wall - t_received)
            else:
                self.refused += 1
                self.log.warning(f'tracking: correction {decision.profile.seq} {text}')
            self._publish(decision, stamp, exact, ok, '' if ok else text, False, t_wall)
        elif decision.kind == pc.END_WELD:
            ok, text, t_wall = self.node.bus.end_weld(tracker.plan.stamp, decision.reason)
            self.ended += int(ok)
            self.log.error(f'{decision.reason}: {text}')
            self._publish(decision, stamp, exact, False, decision.reason if ok else
                          f'{decision.reason} ({text})', ok, t_wall)
        else:                                           # REFUSE: nothing changes
            self.refused += 1
            self._publish(decision, stamp, exact, False, decision.reason, False, time.time())

    def _publish(self, decision: pc.Decision, stamp: float | None, exact: tuple | None,
                 accepted: bool, reason: str, ended: bool, t_wall: float) -> None:
        """One TrackingCorrection: header.stamp the image's (exact), latency t_wall - stamp."""
        msg = TrackingCorrection()
        if exact is None:                               # no image: a seam lost for too long
            msg.header.stamp = self.node.get_clock().now().to_msg()
        else:
            msg.header.stamp = TimeMsg(sec=int(exact[0]), nanosec=int(exact[1]))
        msg.header.frame_id = 'base_link'
        msg.run_id = self.runs.run_id
        plan_stamp = self.tracker.plan.stamp if self.tracker is not None else (0, 0)
        msg.plan_stamp = TimeMsg(sec=int(plan_stamp[0]), nanosec=int(plan_stamp[1]))
        msg.accepted, msg.reason, msg.weld_ended = bool(accepted), reason, bool(ended)
        msg.time_from_start = float(decision.handover_time)
        msg.measured_offset = float(decision.measured_offset)
        msg.applied_offset = float(decision.applied_offset)
        msg.latency = float(t_wall - stamp) if (stamp is not None and t_wall > 0) else 0.0
        msg.tool_path = [Point(x=float(x), y=float(y), z=float(z))
                         for x, y, z in decision.tool_path]
        self.pub.publish(msg)

    def diagnostics(self) -> DiagnosticStatus:
        tracker = self.tracker
        lat50, lat99 = _percentiles_ms(list(self.latency))
        cmp50, cmp99 = _percentiles_ms(list(self.compute))
        drv50, drv99 = _percentiles_ms(list(self.in_driver))
        lost = ''
        state = self.node.bus.state
        if tracker is not None and state is not None and state.executing:
            lost = f'{tracker.lost_distance(state.time_from_start) * 1000:.1f}'
        status = DiagnosticStatus(
            name='weld_driver: tracking',
            level=DiagnosticStatus.WARN if self.ended else DiagnosticStatus.OK,
            message=(tracker.ended if tracker is not None and tracker.ended else
                     f'tracking the plan stamped {tracker.plan.stamp}' if tracker is not None
                     else 'waiting for an executing plan'))
        status.values = [KeyValue(key=k, value=v) for k, v in (
            ('seams_received', str(self.received)), ('seams_not_found', str(self.not_found)),
            ('corrections', str(self.accepted)), ('refused', str(self.refused)),
            ('welds_ended', str(self.ended)),
            ('latency_p50_ms', lat50), ('latency_p99_ms', lat99),
            ('compute_p50_ms', cmp50), ('compute_p99_ms', cmp99),
            ('in_driver_p50_ms', drv50), ('in_driver_p99_ms', drv99),
            ('lost_distance_mm', lost), ('other_run_ignored', str(self.runs.ignored)))]
        return status
