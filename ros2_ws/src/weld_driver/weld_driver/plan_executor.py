"""Executing a weld trajectory, and the interlocks that keep the arc safe. Pure (no rclpy).

- ``Plan``: a WeldTrajectory as numpy arrays (arm joint order), checked by ``validate_plan``.
- ``Trajectory``: the plan, preceded when needed by a slow, smooth move (arc off) from the
  measured position to its first point; ``sample(t)`` interpolates at any time (cubic Hermite
  when the plan has velocities, linear otherwise).
- ``Executor``: the state machine the control loop steps once per period. It decides the goal
  position, torque, and whether gas and arc are allowed. The arc is allowed ONLY while
  EXECUTING a validated plan, inside [arc_on_time, arc_off_time), with the measured following
  error within its limit, no e-stop, and a control loop that keeps its period (watchdog).
  Every fault (e-stop, following error, watchdog, bus failure, hardware error) returns a command
  with the arc off, then hold (hold_on_fault) or torque off.
- Seam tracking (plan_correction): while EXECUTING, ``offer_correction`` takes a joint offset
  profile that is continuous with the one running (else refuses it, saying why); the set
  point at plan time t is then plan(t) + dq(t) (interpolation only), and the following error
  is measured against that corrected set point.

Times are seconds of time.monotonic() (any monotonic clock: tests pass their own).
"""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
from weld_msgs.set_points import set_point_problem

from weld_driver.errors import PlanError
from weld_driver.plan_correction import CorrectionProfile, continuity_problem

IDLE, WAITING_START, EXECUTING, DONE, ABORTED, ESTOP = (
    'IDLE', 'WAITING_START', 'EXECUTING', 'DONE', 'ABORTED', 'ESTOP')


@dataclasses.dataclass
class Plan:
    """A weld trajectory in the arm's joint order.

    times: (N,) [s] from the trajectory start, increasing; positions: (N, 3) [rad];
    velocities: (N, 3) [rad/s] or None; arc and weld times [s] from the start;
    wire_feed_speed [m/s]; voltage [V]; stamp: the WeldTrajectory header stamp (sec, nanosec).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None
    arc_on_time: float
    weld_start_time: float
    weld_end_time: float
    arc_off_time: float
    wire_feed_speed: float
    voltage: float
    stamp: tuple[int, int] = (0, 0)

    @property
    def duration(self) -> float:
        return float(self.times[-1])


def plan_from_arrays(joint_names: list[str], arm_joint_names: list[str], times, positions,
                     velocities, arc_on_time: float, weld_start_time: float,
                     weld_end_time: float, arc_off_time: float, wire_feed_speed: float,
                     voltage: float, stamp: tuple[int, int] = (0, 0)) -> Plan:
    """Build a Plan, reordering columns from joint_names to the arm's joint order.

    :raises PlanError: naming the missing joint or the ragged array
    """
    if sorted(joint_names) != sorted(arm_joint_names) or len(joint_names) != len(
            arm_joint_names):
        raise PlanError(f'trajectory joints {list(joint_names)} do not match the arm joints '
                        f'{list(arm_joint_names)}')
    order = [list(joint_names).index(n) for n in arm_joint_names]
    try:
        pos = np.asarray(positions, dtype=float)
        vel = None if velocities is None else np.asarray(velocities, dtype=float)
        t = np.asarray(times, dtype=float)
    except ValueError as exc:
        raise PlanError(f'trajectory points are ragged: {exc}') from None
    if pos.ndim != 2 or pos.shape[1] != len(joint_names) or len(t) != len(pos):
        raise PlanError(f'positions have shape {pos.shape}, times {t.shape}: expected (N, '
                        f'{len(joint_names)}) and (N,)')
    if vel is not None and vel.shape != pos.shape:
        raise PlanError(f'velocities have shape {vel.shape}, positions {pos.shape}')
    return Plan(t, pos[:, order], None if vel is None else vel[:, order], float(arc_on_time),
                float(weld_start_time), float(weld_end_time), float(arc_off_time),
                float(wire_feed_speed), float(voltage), stamp)


def validate_plan(plan: Plan, arm, velocity_tolerance: float = 0.05) -> str:
    """'' when the plan is safe to execute, else the first reason it is not.

    Checks: at least 2 points, finite values, times increasing from >= 0, positions inside the
    arm's joint limits, velocities (given and between points) within max_velocity
    (1 + velocity_tolerance), 0 <= arc_on <= weld_start < weld_end <= arc_off <= duration,
    wire feed speed and voltage in the ranges of weld_msgs.set_points.
    """
    n = len(plan.times)
    if n < 2:
        return f'trajectory has {n} point(s): needs at least 2'
    for name, arr in (('times', plan.times), ('positions', plan.positions),
                      ('velocities', plan.velocities)):
        if arr is not None and not np.all(np.isfinite(arr)):
            idx = int(np.argwhere(~np.isfinite(np.atleast_2d(arr.T).T))[0][0])
            return f'{name}[{idx}] is not finite: {arr[idx]}'
    if plan.times[0] < 0:
        return f'times[0] = {plan.times[0]} s: must be >= 0'
    dt = np.diff(plan.times)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        return f'times must increase: times[{i}] = {plan.times[i]} s, ' \
               f'times[{i + 1}] = {plan.times[i + 1]} s'
    lo, hi = arm.lower_limits - 1e-6, arm.upper_limits + 1e-6
    bad = (plan.positions < lo) | (plan.positions > hi)
    if np.any(bad):
        i, j = map(int, np.argwhere(bad)[0])
        return (f'point {i}: {arm.joint_names[j]} = {plan.positions[i, j]:.4f} rad outside the '
                f'joint limits [{arm.lower_limits[j]}, {arm.upper_limits[j]}]')
    vmax = arm.max_velocities * (1.0 + velocity_tolerance)
    if plan.velocities is not None:
        over = np.abs(plan.velocities) > vmax
        if np.any(over):
            i, j = map(int, np.argwhere(over)[0])
            return (f'point {i}: {arm.joint_names[j]} velocity {plan.velocities[i, j]:.3f} '
                    f'rad/s exceeds max_velocity {arm.max_velocities[j]}')
    seg = np.abs(np.diff(plan.positions, axis=0)) / dt[:, None]
    over = seg > vmax
    if np.any(over):
        i, j = map(int, np.argwhere(over)[0])
        return (f'points {i}..{i + 1}: {arm.joint_names[j]} moves at {seg[i, j]:.3f} rad/s, '
                f'above max_velocity {arm.max_velocities[j]}')
    times = [plan.arc_on_time, plan.weld_start_time, plan.weld_end_time, plan.arc_off_time]
    if not all(math.isfinite(v) for v in times):
        return f'arc/weld times {times} are not all finite'
    if not (0.0 <= plan.arc_on_time <= plan.weld_start_time < plan.weld_end_time
            <= plan.arc_off_time <= plan.duration + 1e-9):
        return (f'arc_on_time {plan.arc_on_time}, weld_start_time {plan.weld_start_time}, '
                f'weld_end_time {plan.weld_end_time}, arc_off_time {plan.arc_off_time}: need '
                f'0 <= arc_on <= weld_start < weld_end <= arc_off <= duration {plan.duration}')
    return set_point_problem(plan.wire_feed_speed, plan.voltage)   # the planner's rule too


def _quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and ds/dtau on [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return (tau ** 3 * (10 - 15 * tau + 6 * tau ** 2),
            30 * tau ** 2 * (1 - tau) ** 2)


class Trajectory:
    """The plan as executed: an optional approach move, then the plan shifted by its duration.

    :param plan: a validated Plan
    :param start_q: measured joint angles [rad] when execution starts
    :param arm: the ArmModel (limits for the approach move)
    :param start_tolerance: [rad] larger distance to the first point adds an approach move
    :param approach_fraction: the approach uses this fraction of max velocity/acceleration
    """

    def __init__(self, plan: Plan, start_q: np.ndarray, arm, start_tolerance: float = 0.02,
                 approach_fraction: float = 0.5):
        self.plan = plan
        self.start_q = np.asarray(start_q, dtype=float)
        delta = plan.positions[0] - self.start_q
        if np.max(np.abs(delta)) > start_tolerance:
            d = np.abs(delta)
            v = arm.max_velocities * approach_fraction
            a = arm.max_accelerations * approach_fraction
            # quintic peaks: velocity 1.875 D/T, acceleration 5.774 D/T^2
            self.approach = float(max(0.5, np.max(1.875 * d / v),
                                      np.max(np.sqrt(5.774 * d / a))))
        else:
            self.approach = 0.0
        self.duration = self.approach + plan.duration

    def plan_time(self, t: float) -> float:
        """[s] time in the plan for execution time t (negative during the approach)."""
        return t - self.approach

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q [rad], qd [rad/s]) at execution time t [s], clamped to the ends."""
        plan = self.plan
        if t < self.approach:
            s, ds = _quintic(np.array(t / self.approach))
            delta = plan.positions[0] - self.start_q
            return self.start_q + s * delta, ds / self.approach * delta
        tp = min(max(t - self.approach, plan.times[0]), plan.times[-1])
        if tp <= plan.times[0]:
            return plan.positions[0].copy(), np.zeros(3)
        i = int(np.clip(np.searchsorted(plan.times, tp) - 1, 0, len(plan.times) - 2))
        t0, t1 = plan.times[i], plan.times[i + 1]
        h = t1 - t0
        u = (tp - t0) / h
        p0, p1 = plan.positions[i], plan.positions[i + 1]
        if plan.velocities is None:
            return p0 + u * (p1 - p0), (p1 - p0) / h
        m0, m1 = plan.velocities[i] * h, plan.velocities[i + 1] * h
        h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
        h01, h11 = -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
        q = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
        dq = ((6 * u ** 2 - 6 * u) * p0 + (3 * u ** 2 - 4 * u + 1) * m0
              + (-6 * u ** 2 + 6 * u) * p1 + (3 * u ** 2 - 2 * u) * m1) / h
        return q, dq

    def arc_window(self, t: float) -> bool:
        """Whether execution time t lies in [arc_on_time, arc_off_time) of the plan."""
        tp = self.plan_time(t)
        return self.plan.arc_on_time <= tp < self.plan.arc_off_time

    def gas_window(self, t: float, preflow_time: float) -> bool:
        """Whether shielding gas is wanted at t: from arc_on - preflow to arc_off."""
        tp = self.plan_time(t)
        return self.plan.arc_on_time - preflow_time <= tp < self.plan.arc_off_time


@dataclasses.dataclass
class Command:
    """What the control loop does this period, arc first.

    goal: joint angles [rad] to sync-write, or None (write nothing); torque: True/False to
    switch torque, None to leave it; want_gas/want_arc: the torch requests; fault: a reason the
    torch must go to FAULT now ('' when none).
    """

    goal: np.ndarray | None
    torque: bool | None
    want_gas: bool
    want_arc: bool
    fault: str
    state: str
    reason: str
    progress: float
    time_from_start: float
    following_error: float


@dataclasses.dataclass
class ExecutorParams:
    """following_error_limit [rad]; watchdog_timeout [s]; max_plan_step [s]; preflow_time [s];
    start_tolerance [rad]; auto_start: execute the first valid plan without /weld/start;
    hold_on_fault: hold position after a fault (False: torque off)."""

    following_error_limit: float = 0.1
    # [s] above the 100 ms a shared VM takes a busy vCPU away for (see torch.RELAY_REFRESH_TIMEOUT)
    watchdog_timeout: float = 0.2
    # [s] the most the plan time advances in one control period. A period that comes late (a
    # busy host) resumes the plan where it was instead of skipping ahead: the set point never
    # jumps by more than this much of the plan (the arm slows for the stall; nothing else
    # changes), so a stall short of the watchdog cannot turn into a following-error fault.
    max_plan_step: float = 0.015
    preflow_time: float = 0.3
    start_tolerance: float = 0.02
    auto_start: bool = False
    hold_on_fault: bool = True


class Executor:
    """The execution state machine. Thread-safe: plans, start and e-stop come from callbacks.

    :param arm: the weld_geometry ArmModel
    :param params: ExecutorParams
    :param torch_ready: callable returning '' when the torch may weld, else the reason
    """

    def __init__(self, arm, params: ExecutorParams, torch_ready=None):
        self.arm = arm
        self.params = params
        # torch_ready() -> '' when the torch can weld, else why not (e.g. still in FAULT)
        self.torch_ready = torch_ready or (lambda: '')
        self._lock = threading.RLock()
        self.state = IDLE
        self.reason = ''
        self.plan: Plan | None = None
        self.trajectory: Trajectory | None = None
        self._start_requested = False
        self._auto_start_used = False
        self._t_prev = 0.0     # [s] time of the last executing period
        self._t_exec = 0.0     # [s] the plan's clock: at most max_plan_step per period
        self._last_step: float | None = None
        self._last_goal: np.ndarray | None = None
        self._hold: np.ndarray | None = None
        self._estop = False
        self._done_stamps: set[tuple[int, int]] = set()
        self._following_error = 0.0
        self._pending_fault = ''
        self.correction: CorrectionProfile | None = None   # joint offsets added to the plan
        self.corrections_taken = 0

    # --- inputs from the node -----------------------------------------------------------------
    def offer_plan(self, plan: Plan) -> tuple[bool, str]:
        """A new trajectory arrived. Returns (accepted, message)."""
        with self._lock:
            if self.state == EXECUTING:
                return False, 'ignored: a plan is executing (plans never switch mid-weld)'
            if self._estop:
                return False, 'ignored: e-stop is active'
            if plan.stamp in self._done_stamps:
                return False, f'ignored: the plan stamped {plan.stamp} was already executed'
            why = validate_plan(plan, self.arm)
            if why:
                return False, f'rejected: {why}'
            self.plan = plan
            self.trajectory = None
            self.state, self.reason = WAITING_START, ''
            if self.params.auto_start and not self._auto_start_used:
                self._auto_start_used = True
                self._start_requested = True
                return True, 'accepted; auto_start: executing it now'
            return True, 'accepted; waiting for /weld/start'

    def request_start(self) -> tuple[bool, str]:
        """/weld/start: execute the loaded plan once."""
        with self._lock:
            if self._estop:
                return False, 'e-stop is active: clear /weld/estop first'
            if self.state == EXECUTING or self._start_requested:
                return False, 'already executing'
            if self.state != WAITING_START or self.plan is None:
                return False, f'no plan loaded (state {self.state})'
            self._start_requested = True
            return True, 'starting'

    def set_estop(self, active: bool) -> bool:
        """Latch (True) or clear (False) the e-stop; return whether it changed."""
        with self._lock:
            if active == self._estop:
                return False
            self._estop = active
            if active:
                self._consume_plan()
                self._start_requested = False
                self.state, self.reason = ESTOP, 'e-stop: /weld/estop is true'
            else:
                self.state, self.reason = IDLE, 'e-stop cleared'
            return True

    def offer_correction(self, profile: CorrectionProfile) -> tuple[bool, str, float]:
        """A correction of the running plan (seam tracking): (accepted, message, plan time [s]).

        Taken only while EXECUTING the plan it names, when its arrays are sound, the corrected
        set points stay inside the joint limits, and it is continuous with the profile running
        now at the plan time of the last period (plan_correction.continuity_problem).
        """
        with self._lock:
            traj = self.trajectory
            if self.state != EXECUTING or traj is None or self.plan is None:
                return False, f'refused: no plan is executing (state {self.state})', 0.0
            t = traj.plan_time(self._t_exec)
            if tuple(profile.plan_stamp) != tuple(self.plan.stamp):
                return (False, f'refused: the correction is for the plan stamped '
                        f'{tuple(profile.plan_stamp)}, the plan stamped {self.plan.stamp} is '
                        'executing', t)
            why = profile.problem()
            if why:
                return False, f'refused: {why}', t
            plan = self.plan
            tp = np.clip(profile.times, plan.times[0], plan.times[-1])
            q = np.stack([np.interp(tp, plan.times, plan.positions[:, j]) for j in range(3)],
                         axis=1) + profile.offsets
            lo, hi = self.arm.lower_limits, self.arm.upper_limits
            out = (q < lo - 1e-6) | (q > hi + 1e-6)
            if np.any(out):
                i, j = map(int, np.argwhere(out)[0])
                return (False, f'refused: at plan time {profile.times[i]:.3f} s the corrected '
                        f'{self.arm.joint_names[j]} = {q[i, j]:.4f} rad leaves its joint limits '
                        f'[{lo[j]}, {hi[j]}]', t)
            why = continuity_problem(self.correction, profile, t, self.arm.rad_per_tick)
            if why:
                return False, f'refused: {why}', t
            self.correction = profile
            self.corrections_taken += 1
            return True, f'accepted at plan time {t:.3f} s', t

    def _corrected(self, traj: Trajectory, t_exec: float) -> np.ndarray:
        """The set point at execution time t_exec: the plan's, plus the correction's offset."""
        goal, _ = traj.sample(t_exec)
        corr = self.correction
        if corr is not None:
            goal = goal + corr.at(traj.plan_time(t_exec))
        return goal

    @property
    def estop_active(self) -> bool:
        return self._estop

    @property
    def busy(self) -> bool:
        """Whether a plan is executing or about to start: what a fault would have to stop."""
        with self._lock:
            return self.state == EXECUTING or self._start_requested

    def abort(self, reason: str) -> None:
        """A fault found outside step() (bus, watchdog thread): abort at the next step.

        Only a plan that is executing (or about to start) is aborted. Idle (IDLE,
        WAITING_START, DONE, ABORTED) nothing moves under a plan and the arc is off, so a late
        period or a failed read there has nothing to stop; latching ABORTED (and the torch in
        FAULT) after a finished weld would only hide that it was DONE.
        """
        with self._lock:
            if self.state == EXECUTING or self._start_requested:
                self._pending_fault = reason

    def _consume_plan(self) -> None:
        if self.plan is not None:
            self._done_stamps.add(self.plan.stamp)
        self.plan, self.trajectory = None, None
        self.correction = None

    # --- the control loop ---------------------------------------------------------------------
    def _command(self, goal, torque, fault: str = '', gas=False, arc=False) -> Command:
        traj = self.trajectory
        tfs = max(0.0, traj.plan_time(self._t_exec)) if traj and self.state == EXECUTING else 0.0
        progress = min(1.0, self._t_exec / traj.duration) if traj and traj.duration > 0 else (
            1.0 if self.state == DONE else 0.0)
        return Command(goal, torque, gas, arc, fault, self.state, self.reason, progress, tfs,
                       self._following_error)

    def _fault(self, reason: str, measured: np.ndarray | None) -> Command:
        """Arc off, plan consumed, ABORTED; hold the measured position or torque off."""
        self._consume_plan()
        self._start_requested = False
        self.state, self.reason = ABORTED, reason
        if self.params.hold_on_fault:
            if measured is not None and np.all(np.isfinite(measured)):
                self._hold = np.array(measured, dtype=float)
            elif self._hold is None:
                self._hold = self._last_goal
            return self._command(self._hold, None, fault=reason)
        self._hold = None
        return self._command(None, False, fault=reason)

    def step(self, now: float, measured: np.ndarray | None, bus_fault: str = '') -> Command:
        """One control period at time now [s].

        :param measured: joint angles [rad] read this period, or None when the read failed
        :param bus_fault: why the bus read failed or reported a hardware error ('' when fine)
        """
        with self._lock:
            last = self._last_step
            self._last_step = now
            if self._pending_fault and not bus_fault:
                bus_fault, self._pending_fault = self._pending_fault, ''
            self._pending_fault = ''
            if self._estop:
                if self._hold is None and measured is not None and np.all(np.isfinite(measured)):
                    self._hold = np.array(measured, dtype=float)
                self._following_error = 0.0
                return self._command(self._hold, None, fault=self.reason)
            if bus_fault:
                if self.state == ABORTED and not self._start_requested:
                    # still failing: keep the first reason, keep holding
                    return self._command(self._hold, None, fault=bus_fault)
                if self.state != EXECUTING and not self._start_requested:
                    # idle: nothing to abort (see abort()); the read failure is the bus's
                    # diagnostics, and a start refuses until the servos answer again
                    self._following_error = 0.0
                    return self._command(self._hold, None)
                return self._fault(bus_fault, measured)
            if self.state == EXECUTING:
                gap = now - last if last is not None else 0.0
                if gap > self.params.watchdog_timeout:
                    return self._fault(f'watchdog: no control period for {gap * 1000:.0f} ms '
                                       f'(limit {self.params.watchdog_timeout * 1000:.0f} ms)',
                                       measured)
                return self._execute(now, measured)
            if self._start_requested and self.plan is not None and measured is not None:
                return self._begin(now, measured)
            self._following_error = 0.0
            return self._command(self._hold, None)

    def hold(self, now: float) -> Command | None:
        """A period without a reading because no servo answered at all (ControlLoop tolerates
        a silent bus for up to watchdog_timeout). Nothing is written, so the servos keep their
        last goal; the plan's clock does not advance (the weld resumes where it was, as after
        any late period); the torch keeps its requests. None when an e-stop or a pending fault
        is to be handled by step() instead."""
        with self._lock:
            if self._estop or self._pending_fault:
                return None
            self._last_step = now
            traj = self.trajectory
            if self.state != EXECUTING or traj is None:
                return self._command(None, None)
            self._t_prev = now
            return self._command(None, None, gas=traj.gas_window(self._t_exec,
                                                                 self.params.preflow_time),
                                 arc=traj.arc_window(self._t_exec))

    def _begin(self, now: float, measured: np.ndarray) -> Command:
        self._start_requested = False
        why = self.torch_ready()
        if why:
            return self._fault(f'cannot start: torch not ready: {why}', measured)
        lo, hi = self.arm.lower_limits - 0.01, self.arm.upper_limits + 0.01
        if np.any(measured < lo) or np.any(measured > hi):
            j = int(np.argmax((measured < lo) | (measured > hi)))
            return self._fault(f'cannot start: measured {self.arm.joint_names[j]} = '
                               f'{measured[j]:.3f} rad is outside its joint limits', measured)
        self.trajectory = Trajectory(self.plan, measured, self.arm, self.params.start_tolerance)
        self.correction = None
        self.corrections_taken = 0
        self._t_prev = now
        self._t_exec = 0.0
        self._hold = None
        self.state, self.reason = EXECUTING, ''
        goal, _ = self.trajectory.sample(0.0)
        self._last_goal = goal
        self._following_error = float(np.max(np.abs(goal - measured)))
        return self._command(goal, True)

    def _execute(self, now: float, measured: np.ndarray) -> Command:
        traj = self.trajectory
        self._t_exec += min(max(now - self._t_prev, 0.0), self.params.max_plan_step)
        self._t_prev = now
        if measured is None or not np.all(np.isfinite(measured)):
            return self._fault('no measured position while executing', None)
        err = np.abs(self._last_goal - measured)
        self._following_error = float(np.max(err))
        if self._following_error > self.params.following_error_limit:
            j = int(np.argmax(err))
            return self._fault(f'following error {err[j]:.4f} rad on {self.arm.joint_names[j]} '
                               f'exceeds following_error_limit '
                               f'{self.params.following_error_limit} rad', measured)
        if self._t_exec >= traj.duration:
            goal = self._corrected(traj, traj.duration)     # held where the weld ended
            self._consume_plan()
            self.state, self.reason = DONE, ''
            self._hold = goal
            self._last_goal = goal
            return self._command(goal, None)
        goal = self._corrected(traj, self._t_exec)
        self._last_goal = goal
        arc = traj.arc_window(self._t_exec)
        gas = traj.gas_window(self._t_exec, self.params.preflow_time)
        return self._command(goal, None, gas=gas, arc=arc)
