"""The bus process (bus_process.BusClient) on the software bus and welder, without DDS.

Real processes: servo_bus_sim and welder_sim on ptys, the bus process started by 'spawn'.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from weld_driver import plan_executor as ex
from weld_driver.bus_process import NODE_TIMEOUT_S, BusClient, BusConfig


def wait(predicate, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return bool(predicate())


class Client:
    """A BusClient with its log lines and plan replies collected."""

    def __init__(self, bus_sim, welder, **executor):
        self.logs: list[tuple[str, str]] = []
        self.replies: list[tuple] = []
        params = dict(watchdog_timeout=0.5, preflow_time=0.1, auto_start=True)
        params.update(executor)
        self.config = BusConfig(
            arm_file='', port=bus_sim.port, baud_rate=1_000_000, servo_model='XM430-W350',
            latency_timer_ms=16.0, bus_retries=2, torch_backend='relay',
            torch_port=welder.port, control_rate_hz=200.0, publish_rate_hz=50.0,
            postflow_time=0.1, executor=ex.ExecutorParams(**params))
        self.bus = BusClient(self.config, log=lambda lvl, text: self.logs.append((lvl, text)),
                             on_reply=self.replies.append)
        self.welder = welder
        self.sim = bus_sim
        self.heartbeat = True

    def state(self):
        if self.heartbeat:
            self.bus.send('heartbeat')
        return self.bus.state

    def wait(self, predicate, timeout: float = 30.0) -> bool:
        return wait(lambda: (s := self.state()) is not None and predicate(s), timeout)

    def weld_until_arc(self, make_plan, duration: float = 8.0, stamp=(1, 0)):
        assert self.wait(lambda s: s.bus_ready and s.positions is not None), self.logs
        plan = make_plan(duration=duration, stamp=stamp, start=self.state().positions)
        assert self.bus.send('plan', plan)
        assert self.wait(lambda s: s.torch_state.arc_on), self.logs
        assert self.welder.control(op='state')['arc_on']

    def close(self):
        if self.bus.alive():
            self.bus.stop(torque_off=True)


@pytest.fixture
def client(bus_sim, welder):
    c = Client(bus_sim, welder)
    yield c
    c.close()


def test_the_bus_process_runs_the_plan_and_streams_its_state(client, make_plan):
    assert client.wait(lambda s: s.bus_ready)
    s = client.state()
    assert s.pid != os.getpid() and s.pid == client.bus.process.pid
    assert s.state == ex.IDLE and not s.torque_on and not s.torch_state.arc_on
    # the priority it got is said once in the log (real-time where the host allows)
    said = [text for _, text in client.logs if 'priority' in text]
    assert len(said) == 1 and s.priority in said[0]
    client.weld_until_arc(make_plan, duration=3.0)
    assert client.replies and client.replies[0][2] is True          # accepted
    assert client.wait(lambda s: s.state == ex.DONE)
    s = client.state()
    assert s.plan_stamp == (1, 0) and s.progress == 1.0 and s.loop_hz > 0
    assert not s.torch_state.arc_on
    # a start with no plan loaded is refused with the reason, over the pipe
    ok, text = client.bus.request_start()
    assert not ok and 'no plan loaded' in text


def test_a_closed_pipe_is_an_estop_arc_off_then_hold(client, make_plan):
    """The node process dies (its end of the pipe closes): arc off first, then the bus process
    ends holding position (torque stays on, goals stop changing)."""
    client.weld_until_arc(make_plan)
    t0 = time.monotonic()
    client.bus.conn.close()                          # what the kernel does when the node dies
    assert wait(lambda: not client.welder.control(op='state')['arc_on'], 10.0)
    events = client.welder.control(op='state')['events']
    off = [t for t, relay, on in events if relay == 1 and not on]
    assert off and off[-1] >= t0
    client.bus.process.join(10.0)
    assert not client.bus.alive()
    a = client.sim.control(op='state')['servos']
    time.sleep(0.2)
    b = client.sim.control(op='state')['servos']
    assert all(a[k]['torque_enable'] == 1 for k in a)                  # holding
    assert all(a[k]['goal_position'] == b[k]['goal_position'] for k in a)
    relays = client.welder.control(op='state')['relays']
    assert relays == {'1': False, '2': False}


def test_a_silent_node_aborts_the_running_plan(client, make_plan):
    client.weld_until_arc(make_plan)
    client.heartbeat = False
    t0 = time.monotonic()
    assert wait(lambda: client.bus.state.state == ex.ABORTED, NODE_TIMEOUT_S + 10.0)
    assert 'no heartbeat from the node' in client.bus.state.reason
    assert time.monotonic() - t0 >= NODE_TIMEOUT_S * 0.9
    assert not client.welder.control(op='state')['arc_on']
    client.heartbeat = True
    assert client.wait(lambda s: any('answers again' in text for _, text in client.logs), 10.0)


def test_a_late_reply_mid_weld_is_retried_not_a_fault(client, make_plan):
    client.weld_until_arc(make_plan)
    timeout_s = (2 * 16.0 + 2.0) / 1000
    retried = client.state().retried
    for k in range(3):
        assert client.sim.control(op='fault', id=2, fault='late_reply',
                                  delay=timeout_s + 0.005)['ok']
        time.sleep(0.2)
    s = client.state()
    assert s.state == ex.EXECUTING and s.torch_state.arc_on, s.reason
    assert s.retried >= retried + 3 and s.timeouts >= 3


def test_a_silent_bus_short_of_the_watchdog_is_held_and_counted(client, make_plan):
    client.weld_until_arc(make_plan)
    assert client.sim.control(op='stall', s=0.2)['ok']          # watchdog_timeout 0.5 s here
    assert client.wait(lambda s: s.longest_silence_ms > 0, 10.0), client.logs
    s = client.state()
    assert s.state == ex.EXECUTING and s.torch_state.arc_on, s.reason
    assert s.silent_periods >= 2 and 150 <= s.longest_silence_ms <= 500


def test_a_reset_servo_and_a_tripped_watchdog_are_handled_at_the_next_plan(client, make_plan):
    client.weld_until_arc(make_plan, duration=2.0)
    assert client.wait(lambda s: s.state == ex.DONE)
    client.sim.control(op='reset', id=3)             # torque off, Bus Watchdog 0, level 2
    assert client.sim.control(op='state')['servos']['3']['torque_enable'] == 0
    plan = make_plan(duration=2.0, stamp=(2, 0), start=client.state().positions)
    assert client.bus.send('plan', plan)
    assert client.wait(lambda s: s.state == ex.WAITING_START)
    ok, text = client.bus.request_start()
    assert ok, text
    assert client.wait(lambda s: s.state == ex.EXECUTING)
    servos = client.sim.control(op='state')['servos']
    assert servos['3']['torque_enable'] == 1 and servos['3']['bus_watchdog'] == 25
    assert client.wait(lambda s: s.state == ex.DONE)


def test_estop_over_the_pipe_is_arc_off_at_once(client, make_plan):
    client.weld_until_arc(make_plan)
    t0 = time.monotonic()
    assert client.bus.send('estop', True)
    assert client.wait(lambda s: s.state == ex.ESTOP)
    off = client.state().torch_state.arc_off_at
    assert off >= t0
    print(f'e-stop over the pipe -> arc off {(off - t0) * 1000:.2f} ms')
    assert not client.bus.request_start()[0]
    assert client.bus.send('estop', False)
    assert client.wait(lambda s: s.state == ex.IDLE)
    assert np.isfinite(client.state().positions).all()


def test_a_bus_gone_at_shutdown_is_said_and_the_process_still_ends_cleanly(client, make_plan):
    """The servos' adapter is gone (the simulator killed) mid-weld: the arc goes off on the
    port's error, which the fault names (before, the SDK's port stayed marked in use after the
    exception: every later transaction said "Port is in use!"); the stop's torque off cannot
    reach the servos, which is logged, and the bus process still closes its ports and says it
    stopped (before, when the torque off raised: a traceback, no 'stopped')."""
    client.weld_until_arc(make_plan)
    client.sim.proc.popen.kill()
    assert wait(lambda: not client.welder.control(op='state')['arc_on'], 10.0), client.logs
    client.bus.stop(torque_off=True)
    assert client.bus.stopped.is_set(), client.logs
    assert not client.bus.alive()
    assert any(lvl == 'error' and 'torque off at shutdown failed' in text
               for lvl, text in client.logs), client.logs
    assert client.welder.control(op='state')['relays'] == {'1': False, '2': False}
    assert not any('Port is in use' in text for _, text in client.logs), client.logs
