"""The automatic start of a weld: asked only once the driver holds the plan, a refusal asked
again while the driver still waits with it, and a final refusal ends the run with its reason."""

from __future__ import annotations

import pathlib
import time

from std_srvs.srv import Trigger
from weld_msgs.msg import ExecutionState, SeamPath, WeldTrajectory

from weld_supervisor import supervisor as sv
from weld_supervisor.options import StackOptions

WAITING, EXECUTING, IDLE = (ExecutionState.STATE_WAITING_START, ExecutionState.STATE_EXECUTING,
                            ExecutionState.STATE_IDLE)


class FakeMonitor:
    """What the supervisor uses of the monitor node: its start request and the answer."""

    def __init__(self):
        self.requests = 0
        self.start_response = None

    def request_start(self):
        self.requests += 1

    def retry_start(self):
        self.requests += 1
        self.start_response = None

    def answer(self, success: bool, message: str):
        self.start_response = Trigger.Response(success=success, message=message)


def plan_stamped(sec: int) -> WeldTrajectory:
    plan = WeldTrajectory()
    plan.header.stamp.sec = sec
    return plan


def supervisor_with(plan: WeldTrajectory, state: int, plan_sec: int) -> sv.Supervisor:
    s = sv.Supervisor(StackOptions(stable_frames=1), [], pathlib.Path('.'))
    seam = SeamPath(found=True, frames_used=5)
    s.records.add_plan(plan)
    s.records.seam = seam
    s.records.execution.append((time.time_ns(), state, 0.0, 0.0, plan_sec * 10**9, ''))
    s._stable_since = time.monotonic() - 2 * sv.SETTLE_S
    return s


def started(monkeypatch):
    """A supervisor whose start was asked, the driver waiting with plan 7, on a clock [s] the
    test moves: (clock, monitor, supervisor)."""
    clock = [100.0]
    monkeypatch.setattr(sv.time, 'monotonic', lambda: clock[0])
    monitor = FakeMonitor()
    s = supervisor_with(plan_stamped(7), WAITING, 7)
    s._maybe_start(monitor)
    return clock, monitor, s


def test_the_driver_waits_with_a_plan_only_when_its_state_names_one_of_this_run():
    ours = {7 * 10**9: plan_stamped(7), 8 * 10**9: plan_stamped(8)}
    assert sv.driver_waits_with([(0, WAITING, 0.0, 0.0, 7 * 10**9, '')], ours)
    assert not sv.driver_waits_with([(0, WAITING, 0.0, 0.0, 6 * 10**9, '')], ours)
    assert not sv.driver_waits_with([(0, IDLE, 0.0, 0.0, 0, '')], ours)
    assert not sv.driver_waits_with([], ours)


def test_no_start_is_asked_before_the_driver_holds_the_plan():
    """The race CI hit: the plan reached the monitor, not yet the driver, whose answer to the
    start was "no plan loaded"; the run then waited for a weld that was never started."""
    monitor = FakeMonitor()
    s = supervisor_with(plan_stamped(7), IDLE, 0)
    s._maybe_start(monitor)
    assert monitor.requests == 0 and not s.start_requested
    s.records.execution.append((time.time_ns(), WAITING, 0.0, 0.0, 6 * 10**9, ''))  # not ours
    s._maybe_start(monitor)
    assert monitor.requests == 0
    s.records.execution.append((time.time_ns(), WAITING, 0.0, 0.0, 7 * 10**9, ''))
    s._maybe_start(monitor)
    assert monitor.requests == 1 and s.start_requested


def test_a_refused_start_is_asked_again_and_a_final_refusal_ends_the_run(monkeypatch, capsys):
    clock, monitor, s = started(monkeypatch)
    assert monitor.requests == 1
    for attempt in range(1, sv.START_ATTEMPTS):
        monitor.answer(False, 'no answer from the bus process in 2.0 s')
        assert s._follow_start(monitor) is None            # decided START_RETRY_S later
        clock[0] += sv.START_RETRY_S + 0.1
        assert s._follow_start(monitor) is None
        assert monitor.requests == attempt + 1             # asked again
    monitor.answer(False, 'no answer from the bus process in 2.0 s')
    s._follow_start(monitor)
    clock[0] += sv.START_RETRY_S + 0.1
    assert s._follow_start(monitor) == sv.EXIT_ABORTED
    err = capsys.readouterr()
    assert f'refused /weld/start ({sv.START_ATTEMPTS} of {sv.START_ATTEMPTS})' in err.out
    assert 'the weld did not start: no answer from the bus process' in err.err


def test_a_refusal_is_final_when_the_driver_no_longer_waits_with_the_plan(monkeypatch):
    clock, monitor, s = started(monkeypatch)
    monitor.answer(False, 'e-stop is active: clear /weld/estop first')
    s.records.execution.append((time.time_ns(), ExecutionState.STATE_ESTOP, 0.0, 0.0, 0, ''))
    assert s._follow_start(monitor) is None
    clock[0] += sv.START_RETRY_S + 0.1
    assert s._follow_start(monitor) == sv.EXIT_ABORTED
    assert monitor.requests == 1


def test_a_refusal_after_the_weld_began_changes_nothing(monkeypatch):
    """'already executing': an earlier request went through; the weld runs on."""
    clock, monitor, s = started(monkeypatch)
    monitor.answer(False, 'already executing')
    s.records.execution.append((time.time_ns(), EXECUTING, 0.1, 0.01, 7 * 10**9, ''))
    for _ in range(2 * sv.START_ATTEMPTS):
        assert s._follow_start(monitor) is None
        clock[0] += sv.START_RETRY_S + 0.1
    assert monitor.requests == 1
