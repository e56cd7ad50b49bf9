"""The torch state machine, the relay protocol, and the relay backend through welder_sim."""

import time

import pytest

from weld_driver import torch
from weld_driver.errors import TorchError


def make(preflow=0.3, postflow=0.5):
    backend = torch.SimRelayBackend()
    return torch.Torch(backend, preflow, postflow), backend


def test_relay_command_bytes():
    assert torch.relay_command(1, True) == bytes.fromhex('a0 01 01 a2')
    assert torch.relay_command(1, False) == bytes.fromhex('a0 01 00 a1')
    assert torch.relay_command(2, True) == bytes.fromhex('a0 02 01 a3')
    with pytest.raises(TorchError, match='relay 9'):
        torch.relay_command(9, True)
    dec = torch.RelayDecoder()
    assert dec.feed(b'\x00\xa0\x01\x01\xa2\xa0\x02\x00\xff\xa0\x02') == [(1, True)]
    assert dec.feed(b'\x00\xa2') == [(2, False)]
    assert dec.bad > 0


def test_starts_with_both_relays_open():
    machine, backend = make()
    assert [(r, on) for _, r, on in backend.events] == [(1, False), (2, False)]
    assert machine.snapshot().state == torch.IDLE


def test_full_cycle_preflow_arc_postflow():
    machine, backend = make(0.3, 0.5)
    machine.set_points(0.1, 20.0)
    t = 100.0
    assert machine.update(t, want_gas=True, want_arc=False) == torch.PREFLOW
    assert backend.relays == {1: False, 2: True}
    # the arc is wanted but the preflow is not over: no strike yet
    assert machine.update(t + 0.29, True, True) == torch.PREFLOW
    assert not machine.snapshot().arc_on
    assert machine.update(t + 0.31, True, True) == torch.ARC_ON
    snap = machine.snapshot()
    assert snap.arc_on and snap.gas_on and snap.wire_feed_speed == 0.1 and snap.voltage == 20.0
    assert machine.update(t + 2.0, True, False) == torch.POSTFLOW
    assert backend.relays == {1: False, 2: True}
    assert machine.snapshot().wire_feed_speed == 0.0
    assert machine.update(t + 2.4, False, False) == torch.POSTFLOW
    assert machine.update(t + 2.6, False, False) == torch.IDLE
    assert backend.relays == {1: False, 2: False}
    order = [(r, on) for _, r, on in backend.events[2:]]
    assert order == [(2, True), (1, True), (1, False), (2, False)]


def test_preflow_abandoned_closes_gas():
    machine, backend = make()
    machine.update(0.0, True, False)
    assert machine.update(0.1, False, False) == torch.IDLE
    assert backend.relays[2] is False


def test_fault_opens_trigger_first_then_gas_after_postflow_and_needs_reset():
    machine, backend = make(0.0, 0.5)
    machine.update(0.0, True, True)
    assert machine.snapshot().arc_on
    n = len(backend.events)
    machine.fault('test fault', now=1.0)
    assert backend.events[n][1:] == (1, False)               # the trigger, first
    snap = machine.snapshot()
    assert snap.state == torch.FAULT and not snap.arc_on and snap.gas_on and snap.fault
    assert machine.update(1.2, True, True) == torch.FAULT         # no arc while in FAULT
    assert not machine.snapshot().arc_on
    assert not machine.reset(1.2)                              # gas still in postflow
    machine.update(1.6, False, False)
    assert not machine.snapshot().gas_on
    assert machine.reset(1.6) and machine.snapshot().state == torch.IDLE
    assert snap.arc_off_at > 0


def test_repeated_faults_do_not_flood_the_relay_line():
    machine, backend = make()
    machine.fault('a')
    n = len(backend.events)
    for _ in range(10):
        machine.fault('b')
    assert len(backend.events) == n and machine.snapshot().fault == 'a'


def test_off_opens_both_at_once():
    machine, backend = make()
    machine.update(0.0, True, True)
    machine.update(1.0, True, True)
    machine.off()
    assert backend.relays == {1: False, 2: False}
    assert [(r, on) for _, r, on in backend.events[-2:]] == [(1, False), (2, False)]


def test_set_points_and_times_are_checked():
    machine, _ = make()
    with pytest.raises(TorchError, match='wire_feed_speed 2.0'):
        machine.set_points(2.0, 20.0)
    with pytest.raises(TorchError, match='voltage -1'):
        machine.set_points(0.1, -1)
    with pytest.raises(TorchError, match=r'wire_feed_speed 0\.0 m/s is outside'):
        torch.check_set_points(0.0, 18.0)      # the planner refuses it too (weld_msgs.set_points)
    with pytest.raises(TorchError, match='preflow_time'):
        torch.Torch(torch.SimRelayBackend(), -1.0, 0.5)
    with pytest.raises(TorchError, match="expected 'relay' or 'sim'"):
        torch.make_backend('plasma')
    with pytest.raises(TorchError, match='needs torch_port'):
        torch.make_backend('relay', '')


class FailingBackend(torch.SimRelayBackend):
    def set(self, relay, on):
        if on:
            raise TorchError('relay board unplugged')
        super().set(relay, on)


def test_a_failing_relay_board_is_a_fault():
    machine = torch.Torch(FailingBackend(), 0.0, 0.0)
    machine.update(0.0, True, True)
    snap = machine.snapshot()
    assert snap.state == torch.FAULT and 'unplugged' in snap.fault and not snap.arc_on
    assert not machine.reset()


def test_relay_backend_through_the_welder_pty(welder):
    machine = torch.Torch(torch.make_backend('relay', welder.port), 0.05, 0.05)
    try:
        t = time.monotonic()
        machine.update(t, True, True)
        machine.update(t + 0.06, True, True)
        deadline = time.monotonic() + 5
        while not welder.control(op='state')['arc_on'] and time.monotonic() < deadline:
            time.sleep(0.01)
        state = welder.control(op='state')
        assert state['arc_on'] and state['relays'] == {'1': True, '2': True}
        assert state['arc_without_gas'] == 0
        machine.fault('test')
        deadline = time.monotonic() + 5
        while welder.control(op='state')['arc_on'] and time.monotonic() < deadline:
            time.sleep(0.01)
        events = welder.control(op='state')['events']
        assert [e[1:] for e in events[-3:]] == [[2, True], [1, True], [1, False]]
        # the board sees the command when its 4th byte has crossed the 9600-baud line; the
        # board's reader (another process, another CPU) may stamp its read before the torch
        # stamps its write: 1 ms of slack (0.1 ms failed once in CI by 2.6 us)
        assert events[-1][0] >= machine.snapshot().arc_off_at + 4 * 10 / 9600 - 1e-3
    finally:
        machine.close()
    assert welder.control(op='state')['relays'] == {'1': False, '2': False}
