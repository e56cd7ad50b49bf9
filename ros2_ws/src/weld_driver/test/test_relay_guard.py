"""relay_guard: its decisions on a fake clock, the relay backend's refresh, and the guard as a
real process between a relay client and welder_sim (kill -9, stall, SIGTERM, parent death)."""

from __future__ import annotations

import json
import os
import select
import signal
import sys
import time

import pytest

from weld_driver import relay_guard as rg
from weld_driver import torch
from weld_driver.torch import GAS_RELAY, TRIGGER_RELAY
from weld_supervisor.process_tree import wait_until

T0 = 1000.0   # [s] the fake clock's start


# --- GuardCore: pure, fake clock ------------------------------------------------------------

def test_only_changes_reach_the_board_but_every_command_is_a_refresh():
    core = rg.GuardCore(0.2)
    assert core.on_commands([(GAS_RELAY, True)], T0) == [(GAS_RELAY, True)]
    assert core.on_commands([(GAS_RELAY, True)], T0 + 0.02) == []     # a refresh
    assert core.last_command == T0 + 0.02
    assert core.on_commands([(TRIGGER_RELAY, True), (TRIGGER_RELAY, True)], T0 + 0.03) == \
        [(TRIGGER_RELAY, True)]
    assert core.on_commands([], T0 + 0.05) == [] and core.last_command == T0 + 0.03


def test_a_closed_relay_without_refresh_is_forced_open_after_the_timeout():
    core = rg.GuardCore(0.2)
    core.on_commands([(GAS_RELAY, True), (TRIGGER_RELAY, True)], T0)
    assert core.deadline() == pytest.approx(T0 + 0.2)
    assert core.expired(T0 + 0.199) == ''
    core.on_commands([(TRIGGER_RELAY, True)], T0 + 0.05)                  # refreshed in time
    assert core.expired(T0 + 0.249) == ''
    reason = core.expired(T0 + 0.26)
    assert 'no command from the driver for 210 ms' in reason and 'timeout 200 ms' in reason
    assert 'relay(s) 1,2 closed' in reason
    commands = core.force_open(reason, T0 + 0.26)
    assert commands == [(TRIGGER_RELAY, False), (GAS_RELAY, False)]      # trigger first
    assert not core.any_closed() and core.deadline() is None
    assert core.forced[-1].closed == [TRIGGER_RELAY, GAS_RELAY]
    assert core.expired(T0 + 100.0) == ''                                 # nothing to open


def test_no_timeout_while_every_relay_is_open():
    core = rg.GuardCore(0.2)
    core.on_commands([(TRIGGER_RELAY, False), (GAS_RELAY, False)], T0)
    assert core.deadline() is None and core.expired(T0 + 3600.0) == ''
    core.on_commands([(GAS_RELAY, True)], T0 + 10.0)
    core.on_commands([(GAS_RELAY, False)], T0 + 10.05)
    assert core.expired(T0 + 20.0) == ''


def test_forcing_opens_relays_the_guard_believed_open_too():
    core = rg.GuardCore(0.2)
    assert core.force_open('start-up', T0) == [(TRIGGER_RELAY, False), (GAS_RELAY, False)]
    assert core.forced[-1].closed == []


def test_a_driver_that_closes_again_after_a_forced_opening_is_counted():
    core = rg.GuardCore(0.2)
    core.on_commands([(GAS_RELAY, True), (TRIGGER_RELAY, True)], T0)
    core.force_open(core.expired(T0 + 0.21), T0 + 0.21)
    assert core.on_commands([(GAS_RELAY, True)], T0 + 0.3) == [(GAS_RELAY, True)]
    assert core.reclosed_after_force == 1
    core.on_commands([(TRIGGER_RELAY, False)], T0 + 0.31)                 # the driver's own open
    core.on_commands([(TRIGGER_RELAY, True)], T0 + 0.4)
    assert core.reclosed_after_force == 1


@pytest.mark.parametrize('timeout', [0.0, 0.02, 5.0, float('nan')])
def test_a_timeout_out_of_range_is_refused_by_value(timeout):
    with pytest.raises(ValueError, match=f'timeout {timeout} s'):
        rg.GuardCore(timeout)


def test_the_option_is_checked_and_has_its_unit(capsys):
    with pytest.raises(SystemExit):
        rg.parse_args(['--board', '/dev/null', '--timeout', '0.01'])
    assert '--timeout 0.01: expected' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        rg.parse_args(['--help'])
    assert '[s]' in capsys.readouterr().out


# --- Guard over a real pty, a fake board and a fake clock -----------------------------------

class FakeBoard:
    def __init__(self):
        self.written: list[tuple[int, bool]] = []

    def write(self, commands):
        self.written.extend(commands)

    def close(self):
        pass


class FakeClock:
    def __init__(self):
        self.t = T0

    def __call__(self) -> float:
        return self.t


def make_guard(tmp_path):
    board, clock, lines = FakeBoard(), FakeClock(), []
    client = rg.ClientPty(str(tmp_path / 'ttyTORCH0'))
    events = open(tmp_path / 'events.jsonl', 'w')
    guard = rg.Guard(board, client, rg.GuardCore(0.2), log=lines.append, events=events,
                     clock=clock)
    return guard, board, clock, lines, events


def test_the_guard_forwards_and_opens_everything_when_the_client_closes_its_pty(tmp_path):
    guard, board, clock, lines, events = make_guard(tmp_path)
    try:
        fd = os.open(tmp_path / 'ttyTORCH0', os.O_RDWR | os.O_NOCTTY)
        os.write(fd, torch.relay_command(GAS_RELAY, True) + torch.relay_command(1, True))
        guard.step(max_wait=1.0)
        assert board.written == [(GAS_RELAY, True), (TRIGGER_RELAY, True)]
        assert guard.client.connected
        os.close(fd)                                            # the driver is gone
        guard.step(max_wait=1.0)
        assert board.written[2:] == [(TRIGGER_RELAY, False), (GAS_RELAY, False)]
        assert 'FORCED OPEN' in lines[-1] and 'closed the relay pty' in lines[-1]
        assert not guard.client.connected                       # ready for the next driver
        fd = os.open(tmp_path / 'ttyTORCH0', os.O_RDWR | os.O_NOCTTY)
        os.write(fd, torch.relay_command(GAS_RELAY, True))
        guard.step(max_wait=1.0)
        assert board.written[-1] == (GAS_RELAY, True)
        os.close(fd)
    finally:
        guard.client.close()
        events.close()
    logged = [json.loads(line) for line in (tmp_path / 'events.jsonl').read_text().splitlines()]
    assert [(e['relay'], e['on'], e['by']) for e in logged[:4]] == [
        (2, True, 'client'), (1, True, 'client'), (1, False, 'guard'), (2, False, 'guard')]
    assert 'closed the relay pty' in logged[2]['reason'] and logged[2]['t_ns'] > 0


def test_the_guard_opens_on_a_missing_refresh_by_its_clock(tmp_path):
    guard, board, clock, lines, events = make_guard(tmp_path)
    fd = os.open(tmp_path / 'ttyTORCH0', os.O_RDWR | os.O_NOCTTY)
    try:
        os.write(fd, torch.relay_command(TRIGGER_RELAY, True))
        guard.step(max_wait=1.0)
        clock.t += 0.05
        guard.step(max_wait=0.0)
        assert board.written == [(TRIGGER_RELAY, True)]
        os.write(fd, torch.relay_command(TRIGGER_RELAY, True))    # refresh at +50 ms
        guard.step(max_wait=1.0)
        clock.t += 0.199
        guard.step(max_wait=0.0)
        assert board.written == [(TRIGGER_RELAY, True)]
        clock.t += 0.002
        guard.step(max_wait=0.0)
        assert board.written[1:] == [(TRIGGER_RELAY, False), (GAS_RELAY, False)]
        assert 'no command from the driver for 201 ms' in lines[-1]
    finally:
        os.close(fd)
        guard.client.close()
        events.close()


def test_a_refresh_waiting_in_the_pty_is_read_before_the_timeout_is_judged(tmp_path):
    guard, board, clock, lines, events = make_guard(tmp_path)
    fd = os.open(tmp_path / 'ttyTORCH0', os.O_RDWR | os.O_NOCTTY)
    try:
        os.write(fd, torch.relay_command(TRIGGER_RELAY, True))
        guard.step(max_wait=1.0)
        os.write(fd, torch.relay_command(TRIGGER_RELAY, True))
        # (the pty hands bytes over through a kernel work queue: wait until they are there)
        assert select.select([guard.client.master], [], [], 5.0)[0]
        clock.t += 0.5            # the guard itself was kept off the CPU meanwhile
        guard.step(max_wait=0.0)
        assert board.written == [(TRIGGER_RELAY, True)] and not lines
    finally:
        os.close(fd)
        guard.client.close()
        events.close()


def test_the_guard_stops_when_its_parent_is_not_the_one_it_started_with(tmp_path):
    guard, board, clock, lines, events = make_guard(tmp_path)
    guard.parent_pid = os.getppid() + 1
    try:
        guard.run(stop := [])
    finally:
        guard.client.close()
        events.close()
    assert 'parent' in stop[0] and board.written == [(TRIGGER_RELAY, False), (GAS_RELAY, False)]
    assert 'relay_guard stopping: parent' in lines[-1]


class SignalledBoard(FakeBoard):
    """A board whose write is hit by a signal, as the parent-death SIGTERM hit the real one's
    tcdrain after the guard had seen its parent gone: a handler that ran during the write
    makes it fail as tcdrain does then (EINTR, which Python does not retry)."""

    def __init__(self):
        super().__init__()
        self.handled = 0

    def write(self, commands):
        before = self.handled
        signal.raise_signal(signal.SIGTERM)
        if self.handled != before:
            raise InterruptedError(4, 'Interrupted system call')
        super().write(commands)


def test_a_second_signal_does_not_keep_the_relays_from_opening_on_the_way_out(tmp_path):
    guard, _, clock, lines, events = make_guard(tmp_path)
    board = guard.board = SignalledBoard()
    guard.parent_pid = os.getppid() + 1              # the guard sees its parent gone first

    def handler(signum, frame):                      # main()'s: already stopping, so it returns
        board.handled += 1
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        guard.run([])
    finally:
        signal.signal(signal.SIGTERM, previous)
        guard.client.close()
        events.close()
    assert board.written == [(TRIGGER_RELAY, False), (GAS_RELAY, False)], lines
    assert board.handled == 1                        # delivered once the opening was done
    assert not any('could not open' in line for line in lines), lines
    logged = [json.loads(line) for line in (tmp_path / 'events.jsonl').read_text().splitlines()]
    assert [(e['relay'], e['on'], e['by']) for e in logged] == [(1, False, 'guard'),
                                                                (2, False, 'guard')]


# --- the relay backend's refresh --------------------------------------------------------------

@pytest.fixture
def board_pty():
    """A pty standing in for the board: (slave name, read() -> decoded commands)."""
    import tty
    master, slave = os.openpty()
    tty.setraw(slave)
    decoder = torch.RelayDecoder()

    def read(timeout: float = 0.0):
        """Commands until the line has been quiet for 0.1 s after the first (or timeout [s]
        passed without any): the pty hands bytes over in chunks, through a work queue."""
        out = []
        while select.select([master], [], [], timeout)[0]:
            out += decoder.feed(os.read(master, 4096))
            timeout = 0.1
        return out
    yield os.ttyname(slave), read
    os.close(master)
    os.close(slave)


def test_the_backend_refreshes_closed_relays_in_turn_and_only_those(board_pty):
    port, read = board_pty
    backend = torch.RelayBackend(port, refresh_period=30.0, refresh_timeout=60.0)  # manual
    try:
        now = time.monotonic()
        backend.refresh(now)
        assert read() == []                                     # nothing closed: silence
        backend.set(GAS_RELAY, True)
        backend.set(TRIGGER_RELAY, True)
        assert read(1.0) == [(GAS_RELAY, True), (TRIGGER_RELAY, True)]
        for k in range(4):
            backend.refresh(time.monotonic())
        assert sorted(read(1.0)) == [(TRIGGER_RELAY, True)] * 2 + [(GAS_RELAY, True)] * 2
        backend.set(TRIGGER_RELAY, False)
        backend.refresh(time.monotonic())
        assert read(1.0) == [(TRIGGER_RELAY, False), (GAS_RELAY, True)]
        assert backend.fault() == ''
    finally:
        backend.close()


def test_a_late_refresh_never_recloses_the_trigger_and_faults_the_torch(board_pty):
    port, read = board_pty
    backend = torch.RelayBackend(port, refresh_period=30.0, refresh_timeout=60.0)
    machine = torch.Torch(backend, 0.0, 0.5)
    try:
        t = time.monotonic()
        machine.update(t, True, True)
        machine.update(t, True, True)
        assert machine.snapshot().arc_on
        read(1.0)
        backend.refresh(time.monotonic() + 61.0)                # as if this thread had slept
        assert read(1.0) == [(GAS_RELAY, True)]                 # gas (postflow) but no trigger
        assert machine.update(time.monotonic(), True, True) == torch.FAULT
        snap = machine.snapshot()
        assert not snap.arc_on and 'relay refresh late' in snap.fault
        assert (TRIGGER_RELAY, False) in read(1.0)
        assert backend.fault() == ''                            # reported once
    finally:
        machine.close()


def test_the_refresh_period_must_be_shorter_than_the_timeout(board_pty):
    port, _ = board_pty
    with pytest.raises(torch.TorchError, match='refresh_period 0.1 s'):
        torch.RelayBackend(port, refresh_period=0.1, refresh_timeout=0.06)


# --- relay_guard as a process between a relay client and welder_sim -------------------------

CLIENT = '''
import sys, time
from weld_driver.torch import Torch, make_backend
machine = Torch(make_backend('relay', sys.argv[1]), 0.0, 0.0)
machine.update(time.monotonic(), True, True)
machine.update(time.monotonic(), True, True)
print('arc on', flush=True)
last = ''
while True:
    time.sleep(0.005)
    state = machine.update(time.monotonic(), True, True)
    if state != last:
        print(f'torch {state} {machine.snapshot().fault}', flush=True)
        last = state
'''


def start_guard(spawn, welder, tmp_path, *extra):
    link = tmp_path / 'ttyGUARD0'
    proc = spawn('node:weld_driver/relay_guard', '--board', welder.port, '--link', link,
                 '--events', tmp_path / 'guard_events.jsonl', *extra, name='relay_guard')
    assert wait_until(link.exists, 20.0), proc.output()
    return proc, link


def light_the_arc(spawn, welder, link):
    client = spawn(sys.executable, '-c', CLIENT, link, name='relay_client')
    assert wait_until(lambda: welder.control(op='state')['arc_on'], 20.0), client.output()
    return client


def arc_off_after(welder, t_kill: float, timeout: float = 1.0) -> float:
    """[s] from t_kill until the welder saw the trigger open (generous bound: timeout)."""
    assert wait_until(lambda: not welder.control(op='state')['arc_on'], timeout), \
        'the arc is still on'
    off = [e[0] for e in welder.control(op='state')['events'] if e[1] == 1 and not e[2]]
    return off[-1] - t_kill


def test_kill_9_of_the_client_opens_the_relays_at_once(spawn, welder, tmp_path):
    guard, link = start_guard(spawn, welder, tmp_path)
    client = light_the_arc(spawn, welder, link)
    t_kill = time.monotonic()
    os.kill(client.popen.pid, signal.SIGKILL)
    arc_off_after(welder, t_kill)
    assert welder.control(op='state')['relays'] == {'1': False, '2': False}
    assert wait_until(lambda: 'closed the relay pty' in guard.output(), 5.0), guard.output()
    assert guard.alive()
    client2 = light_the_arc(spawn, welder, link)            # the next driver is served
    client2.stop(signal.SIGKILL)


def test_a_stalled_client_loses_the_arc_after_the_timeout(spawn, welder, tmp_path):
    guard, link = start_guard(spawn, welder, tmp_path, '--timeout', '0.15')
    client = light_the_arc(spawn, welder, link)
    os.kill(client.popen.pid, signal.SIGSTOP)
    try:
        t_stop = time.monotonic()
        arc_off_after(welder, t_stop)
        assert wait_until(lambda: 'no command from the driver' in guard.output(), 5.0)
    finally:
        os.kill(client.popen.pid, signal.SIGCONT)
    # awake again, the client's backend knows it was late: it does not strike again
    time.sleep(0.3)
    state = welder.control(op='state')
    assert not state['arc_on'], state


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_opens_the_relays_before_the_guard_exits(spawn, welder, tmp_path, sig):
    guard, link = start_guard(spawn, welder, tmp_path)
    light_the_arc(spawn, welder, link)
    assert guard.stop(sig) == 0
    assert welder.control(op='state')['relays'] == {'1': False, '2': False}
    assert f'relay_guard stopping: {sig.name}' in guard.output()


PARENT = '''
import subprocess, sys, time
child = subprocess.Popen(sys.argv[1:])
print(child.pid, flush=True)
time.sleep(3600)
'''


def test_the_guard_opens_the_relays_and_exits_when_its_parent_dies(spawn, welder, tmp_path):
    from weld_driver import relay_guard
    link = tmp_path / 'ttyGUARD0'
    parent = spawn(sys.executable, '-c', PARENT, sys.executable, relay_guard.__file__,
                   '--board', welder.port, '--link', link, name='guard_parent')
    assert wait_until(link.exists, 20.0), parent.output()
    guard_pid = int(parent.output().split()[0])
    light_the_arc(spawn, welder, link)
    os.kill(parent.popen.pid, signal.SIGKILL)
    parent.popen.wait(5)
    assert wait_until(lambda: not welder.control(op='state')['arc_on'], 1.0)
    assert wait_until(lambda: not os.path.exists(f'/proc/{guard_pid}'), 5.0) or \
        'zombie' in open(f'/proc/{guard_pid}/status').read().lower()
    assert 'relay_guard stopping: SIGTERM' in parent.output()


def test_kill_9_of_the_guard_is_a_torch_fault_in_the_client(spawn, welder, tmp_path):
    """The board keeps its state when the guard dies (that needs the hardware e-stop chain),
    but the driver must know at once: its next refresh fails and the torch goes to FAULT."""
    guard, link = start_guard(spawn, welder, tmp_path)
    client = light_the_arc(spawn, welder, link)
    guard.stop(signal.SIGKILL)
    assert wait_until(lambda: 'torch FAULT' in client.output(), 10.0), client.output()
    assert 'write failed' in client.output().split('torch FAULT', 1)[1]
    assert welder.control(op='state')['arc_on']        # what a real board would do too
