"""ServoBus (dynamixel_sdk) against the software bus on a real pty, and the tick mapping."""

import time

import numpy as np
import pytest

from weld_driver import control_table as ct
from weld_driver.servo_bus import ServoBus, joint_servos


def test_unit_conversions_round_trip():
    assert ct.units_to_velocity(ct.velocity_to_units(2.0)) == pytest.approx(2.0, rel=0.02)
    assert ct.units_to_acceleration(ct.acceleration_to_units(8.0)) == pytest.approx(8.0,
                                                                                     rel=0.05)
    assert ct.to_signed(ct.to_unsigned(-5, 4), 4) == -5


@pytest.fixture
def bus(bus_sim, arm):
    b = ServoBus(joint_servos(arm), bus_sim.port, latency_timer_ms=16.0, retries=2)
    res = b.open()
    assert res.ok, res.reason
    yield b
    b.close()


def test_open_configure_torque_and_move(bus, bus_sim, arm):
    res = bus.configure(arm.max_velocities, arm.max_accelerations, return_delay_time=0,
                        bus_watchdog_s=0.5)
    assert res.ok, res.reason
    state = bus_sim.control(op='state')['servos']
    for s, j in zip(bus.servos, arm.joints):
        st = state[str(j.servo_id)]
        assert (st['operating_mode'], st['return_delay_time']) == (3, 0)
        assert (st['min_position_limit'], st['max_position_limit']) == s.tick_limits()
        assert st['profile_velocity'] == ct.velocity_to_units(j.max_velocity)
        assert st['torque_enable'] == 0                   # configure leaves torque off
    first = bus.read_state()
    assert first.ok and first.attempts == 1
    assert np.allclose(first.positions, [s.to_rad(2048) for s in bus.servos])
    assert bus.set_torque(True).ok
    assert all(s['bus_watchdog'] == 25 for s in bus_sim.control(op='state')['servos'].values())
    goal = np.array([0.2, 1.3, -1.7])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        bus.write_goals(goal)
        r = bus.read_state()
        if r.ok and np.max(np.abs(r.positions - goal)) < 2e-3:
            break
        time.sleep(0.005)
    assert np.max(np.abs(r.positions - goal)) < 2e-3
    assert np.all(np.isfinite(r.velocities)) and np.all(np.isfinite(r.currents))
    assert bus.set_torque(False).ok
    assert all(s['torque_enable'] == 0 for s in bus_sim.control(op='state')['servos'].values())


def test_goals_are_clamped_to_the_joint_limits(bus, arm):
    ticks = bus.goal_ticks(np.array([10.0, -10.0, 0.0]))
    assert ticks[0] == bus.servos[0].tick_limits()[1]
    assert ticks[1] == bus.servos[1].tick_limits()[0]


def test_wrong_model_is_refused(bus_sim, arm):
    b = ServoBus(joint_servos(arm), bus_sim.port, model='XM540-W270')
    res = b.open()
    b.close()
    assert not res.ok and 'model number 1020' in res.reason


def test_missing_port_is_an_error_value(arm, tmp_path):
    res = ServoBus(joint_servos(arm), str(tmp_path / 'nope')).open()
    assert not res.ok and 'cannot open' in res.reason


def test_silent_servo_fails_the_read_after_bounded_retries(bus, bus_sim):
    assert bus.read_state().ok
    bus_sim.control(op='fault', id=2, fault='no_reply')
    r = bus.read_state()
    assert not r.ok and 2 in r.failed_ids and r.attempts == 3 and not r.silent
    assert 'servo' in r.reason and np.all(np.isnan(r.positions))
    assert 'servo 2 (shoulder' in bus.diagnose()
    bus_sim.control(op='fault', id=2, fault='none')
    assert bus.read_state().ok                        # recovers when it answers again


def test_a_bus_that_answers_nothing_is_a_silent_reading_without_retries(bus, bus_sim):
    """Nothing back from any servo (the host holds the port's bytes up) is told apart from one
    silent servo: reported at once, for the control loop to hold and read again."""
    assert bus.read_state().ok
    assert bus_sim.control(op='stall', s=0.3)['ok']
    r = bus.read_state()
    assert not r.ok and r.silent and r.attempts == 1 and r.failed_ids == [1, 2, 3]
    assert 'no servo answered' in r.reason
    time.sleep(0.35)
    bus.read_state()                         # the held-up request may be answered first
    assert bus.read_state().ok


def test_corrupt_replies_count_as_crc_failures(bus, bus_sim):
    bus_sim.control(op='fault', id=3, fault='bad_crc')
    r = bus.read_state()
    assert not r.ok and r.failed_ids == [3] and bus.crc_failures == 3
    assert 'Incorrect status packet' in r.reason


def test_hardware_error_is_read_from_the_alert_bit(bus, bus_sim):
    bus_sim.control(op='fault', id=1, fault='overload')
    r = bus.read_state()
    assert not r.ok and r.hardware_error == {1: ct.HW_OVERLOAD}
    assert 'servo 1: hardware error overload' in r.reason
    assert np.all(np.isfinite(r.positions))           # the position is still known
    assert not bus.set_torque(True).ok


def test_naive_baseline_reads_the_same_state(bus):
    a, b = bus.read_state(), bus.read_state_naive()
    assert a.ok and b.ok and np.allclose(a.positions, b.positions)
    assert bus.write_goals_naive(a.positions).ok


def test_a_late_reply_to_a_write_is_retried(bus, bus_sim, arm):
    """One status packet held past the timeout: the WRITE is sent again, not a fault."""
    assert bus.configure(arm.max_velocities, arm.max_accelerations).ok
    before = bus.retried
    timeout_s = (2 * bus.port.latency_timer_ms + 2.0) / 1000
    assert bus_sim.control(op='fault', id=2, fault='late_reply', delay=timeout_s + 0.01)['ok']
    res = bus.set_torque(True)
    assert res.ok, res.reason
    assert bus.retried > before and bus.timeouts >= 1
    assert all(s['torque_enable'] == 1 for s in bus_sim.control(op='state')['servos'].values())
    assert bus.read_state().ok                 # the late packet did not leak into a read


def test_late_replies_on_reads_and_reboot_are_retried(bus, bus_sim):
    timeout_s = (2 * bus.port.latency_timer_ms + 2.0) / 1000
    for call in (lambda: bus.read_item(1, 'present_position')[0] is not None,
                 lambda: bus.read_state().ok,
                 lambda: bus.reboot(1).ok):
        before = bus.retried
        bus_sim.control(op='fault', id=1, fault='late_reply', delay=timeout_s + 0.01)
        assert call()
        assert bus.retried > before
    bus_sim.control(op='fault', id=3, fault='no_reply')
    res = bus.reboot(3)
    assert not res.ok and 'servo 3: reboot' in res.reason


@pytest.mark.parametrize('level', [0, 1])
def test_a_status_return_level_below_2_is_set_back_at_torque_on(bus, bus_sim, arm, level):
    assert bus.configure(arm.max_velocities, arm.max_accelerations).ok
    bus.ph.write1ByteTxOnly(bus.port, 2, ct.item('status_return_level').address, level)
    assert bus.read_item(2, 'status_return_level')[0] == (None if level == 0 else level)
    res = bus.set_torque(True)
    assert res.ok, res.reason
    assert bus.status_level_fixes == 1
    servos = bus_sim.control(op='state')['servos']
    assert all(s['status_return_level'] == 2 and s['torque_enable'] == 1
               for s in servos.values())


def test_a_tripped_bus_watchdog_is_cleared_before_the_next_plan(bus, bus_sim, arm):
    assert bus.configure(arm.max_velocities, arm.max_accelerations, bus_watchdog_s=0.1).ok
    assert bus.set_torque(True).ok
    time.sleep(0.4)                               # nothing sent: every watchdog trips
    assert all(s['bus_watchdog'] == -1 for s in bus_sim.control(op='state')['servos'].values())
    goal = bus.read_state().positions + 0.05
    bus.write_goals(goal)                          # refused while tripped
    assert np.max(np.abs(bus.read_state().positions - goal)) > 0.04
    res = bus.set_torque(True)                     # what every plan start does
    assert res.ok, res.reason
    assert sorted(bus.tripped_ids) == sorted(bus.ids) and bus.watchdog_clears == 3
    assert all(s['bus_watchdog'] == 5 for s in bus_sim.control(op='state')['servos'].values())
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        bus.write_goals(goal)
        r = bus.read_state()
        if r.ok and np.max(np.abs(r.positions - goal)) < 2e-3:
            break
    assert np.max(np.abs(r.positions - goal)) < 2e-3     # goals accepted again


def test_a_reset_servo_gets_torque_and_watchdog_back_at_the_next_plan(bus, bus_sim, arm):
    assert bus.configure(arm.max_velocities, arm.max_accelerations, bus_watchdog_s=0.5).ok
    assert bus.set_torque(True).ok
    assert bus_sim.control(op='reset', id=3)['ok']          # a brown-out on servo 3
    s3 = bus_sim.control(op='state')['servos']['3']
    assert (s3['torque_enable'], s3['bus_watchdog']) == (0, 0)
    assert bus.set_torque(True).ok
    s3 = bus_sim.control(op='state')['servos']['3']
    assert (s3['torque_enable'], s3['bus_watchdog']) == (1, 25)
