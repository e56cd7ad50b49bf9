"""An arc that cannot outlive its guard: the whole stack as real processes, a process killed
mid-weld, and the relay board (welder_sim behind relay_guard) checked for an open trigger."""

from __future__ import annotations

import json
import os
import pathlib
import signal
import time

import pytest

from weld_supervisor.background_run import BackgroundRun
from weld_supervisor.process_tree import running, wait_until

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAG = ROOT / 'bags' / 'horizontal.mcap'
ARC_OFF_BOUND_S = 1.0     # generous: bench/faults.py measures the real number

pytestmark = pytest.mark.e2e


class Stack(BackgroundRun):
    """weld_stack.py in the background (slow weld), its processes and its welder."""

    def __init__(self, tmp_path: pathlib.Path):
        self.report = tmp_path / 'report'
        super().__init__(ROOT / 'weld_stack.py', tmp_path / 'weld_stack.log', '--bag', BAG,
                         '--report', self.report, '--travel-speed', '0.01', '--timeout', '120')

    def weld_until_the_arc_is_on(self, seconds: float = 3.0) -> None:
        # a run that ends first (a fault of its own on a busy host) fails at once, with why
        wait_until(lambda: self.popen.poll() is not None
                   or ('run folder' in self.output() and self.arc_on()), 120.0, step=0.2)
        assert self.popen.poll() is None, \
            f'the run ended before the test: {self.output()[-4000:]}'
        assert self.arc_on(), f'no arc after 120 s: {self.output()[-4000:]}'
        time.sleep(seconds)
        assert self.arc_on(), f'the arc went off by itself: {self.output()[-4000:]}'


@pytest.fixture
def stack(tmp_path):
    s = Stack(tmp_path)
    yield s
    s.close()


def trigger_opened_after(welder_state: dict, t: float) -> float | None:
    """[s] the welder's time of the first trigger opening after t (monotonic), or None."""
    offs = [e[0] for e in welder_state['events'] if e[1] == 1 and not e[2] and e[0] >= t]
    return offs[0] if offs else None


def welder_arc_seconds(welder_state: dict) -> float:
    """[s] the trigger was closed, from the welder's own event log."""
    total, since = 0.0, None
    for t, relay, on in welder_state['events']:
        if relay != 1:
            continue
        if on and since is None:
            since = t
        elif not on and since is not None:
            total, since = total + t - since, None
    return total


def test_kill_9_of_the_driver_mid_weld_opens_the_relay_and_the_report_is_truthful(stack):
    """kill -9 of the driver's whole process group: the node and its bus process (which holds
    the relay pty) at once, so nothing of the driver can open the relay: only the guard."""
    stack.weld_until_the_arc_is_on(3.0)
    driver = stack.pids()['weld_driver']
    t_kill = time.monotonic()
    os.killpg(driver, signal.SIGKILL)     # its own session: the group is the driver's
    # the welder itself must see the trigger open: not the end of the run stopping welder_sim
    assert wait_until(lambda: not stack.arc_on(), ARC_OFF_BOUND_S, step=0.005), \
        'the arc outlived the driver'
    state = stack.welder(op='state')
    assert trigger_opened_after(state, t_kill) is not None, state
    arc_s = welder_arc_seconds(state)
    code = stack.wait(60.0)
    out = stack.output()
    assert code == 1, out[-3000:]                      # a node process died
    assert 'weld_driver exited' in out, out[-3000:]
    guard_log = (stack.run_folder() / 'relay_guard.log').read_text()
    assert 'FORCED OPEN' in guard_log and 'closed the relay pty' in guard_log, guard_log
    summary = json.loads((stack.report / 'summary.json').read_text())
    assert summary['arc_on_source'] == 'relay_guard', summary
    assert summary['arc_on_s'] == pytest.approx(arc_s, abs=0.05), (summary, arc_s)
    assert summary['arc_on_s'] > 2.5                   # not "arc on 0.00 s"
    assert f"arc on               {summary['arc_on_s']:.2f} s" in out
    for name, pid in stack.pids().items():
        assert not running(pid), f'{name} (pid {pid}) still runs after the stack exited'


def test_kill_9_of_relay_guard_mid_weld_stops_the_weld_and_the_stack(stack):
    """The one death the software cannot cover: a real board keeps its relay closed (README:
    the hardware e-stop chain). The run must still end, e-stopped, with nothing left running
    (the driver's own fault on the failed relay write: test_relay_guard.py)."""
    stack.weld_until_the_arc_is_on(1.0)
    os.kill(stack.pids()['relay_guard'], signal.SIGKILL)
    code = stack.wait(60.0)
    out = stack.output()
    assert code == 1, out[-3000:]
    assert 'relay_guard exited' in out, out[-3000:]
    for name, pid in stack.pids().items():
        assert not running(pid), f'{name} (pid {pid}) still runs after the stack exited'


def test_kill_9_of_the_entry_script_leaves_no_process_and_the_relay_open(stack):
    stack.weld_until_the_arc_is_on(2.0)
    pids = stack.pids()
    run = stack.run_folder()
    t_kill = time.time_ns()
    stack.popen.kill()
    stack.popen.wait(10)
    left = wait_until(lambda: not any(running(pid) for pid in pids.values()), 20.0, step=0.1)
    still = {name: pid for name, pid in pids.items() if running(pid)}
    # the relay board's own record: the guard opened the trigger on its way out
    events = [json.loads(line) for line in
              (run / 'relay_events.jsonl').read_text().splitlines() if line.strip()]
    trigger = [e for e in events if e['relay'] == 1]
    assert trigger and not trigger[-1]['on'] and trigger[-1]['t_ns'] >= t_kill, trigger[-3:]
    assert trigger[-1]['by'] == 'guard', trigger[-1]
    assert left, f'processes left after kill -9 of the entry script: {still}'
