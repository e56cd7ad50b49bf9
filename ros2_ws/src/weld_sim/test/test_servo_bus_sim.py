"""The software servo bus: control table, instructions, motion, faults, and the real pty."""

import struct
import time

import dynamixel_sdk as sdk
import pytest

from weld_driver import control_table as ct
from weld_sim import protocol2 as p2
from weld_sim.servo_bus_sim import BusSim


def ask(bus, dxl_id, inst, params=b'', now=None):
    pkt = p2.parse_packet(p2.build_instruction(dxl_id, inst, params))
    return [p2.parse_packet(r) for r in bus.handle(pkt, time.monotonic() if now is None else now)]


def write(bus, dxl_id, name, value):
    it = ct.item(name)
    data = struct.pack('<H', it.address) + ct.to_unsigned(value, it.size).to_bytes(it.size,
                                                                                   'little')
    return ask(bus, dxl_id, p2.WRITE, data)


def test_ping_reports_model_and_firmware():
    bus = BusSim([1, 2])
    (status,) = ask(bus, 2, p2.PING)
    assert status.dxl_id == 2 and status.error == 0
    assert struct.unpack('<HB', status.params) == (1020, 45)
    assert ask(bus, 9, p2.PING) == []                     # no such servo: silence


def test_eeprom_is_locked_while_torque_is_on():
    bus = BusSim([1])
    assert write(bus, 1, 'operating_mode', 3)[0].error == 0
    assert write(bus, 1, 'torque_enable', 1)[0].error == 0
    assert write(bus, 1, 'operating_mode', 1)[0].error == p2.ERR_ACCESS
    assert write(bus, 1, 'return_delay_time', 0)[0].error == p2.ERR_ACCESS
    assert write(bus, 1, 'torque_enable', 0)[0].error == 0
    assert write(bus, 1, 'return_delay_time', 0)[0].error == 0


def test_range_limit_and_read_only_errors():
    bus = BusSim([1])
    assert write(bus, 1, 'torque_enable', 2)[0].error == p2.ERR_DATA_RANGE
    write(bus, 1, 'max_position_limit', 3000)
    assert write(bus, 1, 'goal_position', 3500)[0].error == p2.ERR_DATA_LIMIT
    assert write(bus, 1, 'present_position', 5)[0].error == p2.ERR_ACCESS
    (status,) = ask(bus, 1, 0x77)
    assert status.error == p2.ERR_INSTRUCTION


def test_motion_follows_profile_velocity_to_the_goal():
    bus = BusSim([1], start_ticks=[1000])
    s = bus.servos[1]
    write(bus, 1, 'profile_velocity', 100)      # 22.9 rpm = 1563 ticks/s
    write(bus, 1, 'torque_enable', 1)
    write(bus, 1, 'goal_position', 3000)
    t = time.monotonic()
    for k in range(1, 101):                      # 0.5 s in 5 ms steps
        s.step(t + k * 0.005, 0.005)
    v_limit = 100 * ct.VELOCITY_UNIT_RPM / 60 * 4096
    assert abs(s.velocity - v_limit) < 1.0       # cruising at the profile velocity
    assert abs(s.position - (1000 + 0.5 * v_limit)) < 0.01 * v_limit
    for k in range(101, 400):
        s.step(t + k * 0.005, 0.005)
    assert s.get('present_position') == 3000 and abs(s.velocity) < 1e-6


def test_reg_write_then_action():
    bus = BusSim([1, 2])
    ask(bus, 1, p2.REG_WRITE, struct.pack('<HB', 65, 1))
    assert bus.servos[1].get('led') == 0 and bus.servos[1].get('registered_instruction') == 1
    assert ask(bus, p2.BROADCAST_ID, p2.ACTION) == []    # broadcast: no status
    assert bus.servos[1].get('led') == 1 and bus.servos[1].get('registered_instruction') == 0


def test_overload_sets_alert_and_needs_reboot():
    bus = BusSim([1])
    write(bus, 1, 'torque_enable', 1)
    assert bus.control({'op': 'fault', 'id': 1, 'fault': 'overload'})['ok']
    (status,) = ask(bus, 1, p2.READ, struct.pack('<HH', 70, 1))
    assert status.error & p2.ERROR_ALERT and status.params == bytes([ct.HW_OVERLOAD])
    assert bus.servos[1].get('torque_enable') == 0
    assert write(bus, 1, 'torque_enable', 1)[0].error == p2.ERROR_ALERT | p2.ERR_RESULT_FAIL
    ask(bus, 1, p2.REBOOT)
    assert bus.servos[1].get('hardware_error_status') == 0
    assert write(bus, 1, 'torque_enable', 1)[0].error == 0


def test_no_reply_and_bad_crc_faults():
    bus = BusSim([1, 2, 3])
    bus.control({'op': 'fault', 'id': 2, 'fault': 'no_reply'})
    replies = bus.handle(p2.parse_packet(p2.build_instruction(
        p2.BROADCAST_ID, p2.SYNC_READ, struct.pack('<HH', 132, 4) + bytes([1, 2, 3]))),
        time.monotonic())
    assert [r[4] for r in replies] == [1, 3]
    bus.control({'op': 'fault', 'id': 2, 'fault': 'bad_crc'})
    (raw,) = bus.handle(p2.parse_packet(p2.build_instruction(2, p2.PING)), time.monotonic())
    with pytest.raises(p2.ProtocolError, match='CRC'):
        p2.parse_packet(raw)
    assert not bus.control({'op': 'fault', 'id': 2, 'fault': 'melt'})['ok']
    assert not bus.control({'op': 'fault', 'id': 7, 'fault': 'none'})['ok']


def test_bus_watchdog_stops_a_servo_that_hears_nothing():
    bus = BusSim([1], start_ticks=[2000])
    write(bus, 1, 'torque_enable', 1)
    write(bus, 1, 'bus_watchdog', 5)                  # 100 ms
    write(bus, 1, 'goal_position', 3000)
    s, t = bus.servos[1], time.monotonic()
    s.step(t + 0.3, 0.01)
    assert s.get('bus_watchdog') == -1
    assert s.get('goal_position') == s.get('present_position')
    assert write(bus, 1, 'goal_position', 2500)[0].error == p2.ERR_DATA_RANGE


def test_bus_watchdog_trip_refuses_goals_until_zero_is_written():
    """XM430 e-manual: tripped -> Bus Watchdog reads -1, goal writes refused; write 0 clears."""
    bus = BusSim([1, 2], start_ticks=[2000, 2000])
    for i in (1, 2):
        write(bus, i, 'torque_enable', 1)
        write(bus, i, 'bus_watchdog', 5)                 # 100 ms
    s, t = bus.servos[1], time.monotonic()
    s.step(t + 0.3, 0.01)
    assert s.get('bus_watchdog') == -1
    for name in ('goal_position', 'goal_velocity', 'goal_current', 'goal_pwm'):
        assert write(bus, 1, name, 100)[0].error == p2.ERR_DATA_RANGE, name
    # a SYNC_WRITE of goals is ignored by the tripped servo only
    body = struct.pack('<HH', 116, 4) + bytes([1]) + struct.pack('<i', 2600) \
        + bytes([2]) + struct.pack('<i', 2600)
    assert ask(bus, p2.BROADCAST_ID, p2.SYNC_WRITE, body) == []
    assert s.get('goal_position') == 2000 and bus.servos[2].get('goal_position') == 2600
    assert write(bus, 1, 'bus_watchdog', 0)[0].error == 0          # the documented clear
    assert s.get('bus_watchdog') == 0
    assert write(bus, 1, 'goal_position', 2500)[0].error == 0


@pytest.mark.parametrize('level, answered', [
    (0, {p2.PING}),
    (1, {p2.PING, p2.READ, p2.SYNC_READ}),
    (2, {p2.PING, p2.READ, p2.SYNC_READ, p2.WRITE, p2.REBOOT})])
def test_status_return_level(level, answered):
    bus = BusSim([1])
    assert write(bus, 1, 'status_return_level', 3)[0].error == p2.ERR_DATA_RANGE
    bus.servos[1].set('status_return_level', level)
    requests = {p2.PING: (1, p2.PING, b''),
                p2.READ: (1, p2.READ, struct.pack('<HH', 132, 4)),
                p2.SYNC_READ: (p2.BROADCAST_ID, p2.SYNC_READ, struct.pack('<HH', 132, 4)
                               + bytes([1])),
                p2.WRITE: (1, p2.WRITE, struct.pack('<HB', 65, 1)),
                p2.REBOOT: (1, p2.REBOOT, b'')}
    got = set()
    for inst, (dxl_id, i, prm) in requests.items():
        if ask(bus, dxl_id, i, prm):
            got.add(inst)
        if inst == p2.WRITE:
            assert bus.servos[1].get('led') == 1       # the WRITE took effect, answered or not
    assert got == answered


def test_reset_restores_the_ram_defaults():
    bus = BusSim([1])
    write(bus, 1, 'status_return_level', 1)
    write(bus, 1, 'torque_enable', 1)
    write(bus, 1, 'bus_watchdog', 5)
    assert bus.control({'op': 'reset', 'id': 1})['ok']
    s = bus.servos[1]
    assert (s.get('torque_enable'), s.get('bus_watchdog'), s.get('status_return_level')) == \
        (0, 0, 2)


class PatientPort(sdk.PortHandler):
    """The SDK's port with STALL_SLACK_S more in every packet timeout (its own: 34 ms): this
    host can stop the simulator's process for 100 ms at a time, and these tests are of the
    simulator's answers, not of the SDK's timing."""

    STALL_SLACK_S = 0.25

    def setPacketTimeout(self, packet_length):
        super().setPacketTimeout(packet_length)
        self.packet_timeout += 1e3 * self.STALL_SLACK_S


def test_late_reply_through_dynamixel_sdk(bus_sim):
    """One reply held past the SDK's timeout: a timeout, then the next exchange is clean (the
    late packet is flushed by txPacket), then the servo answers on time again."""
    port = PatientPort(bus_sim.port)
    ph = sdk.PacketHandler(2.0)
    assert port.openPort() and port.setBaudRate(1000000)
    try:
        assert not bus_sim.control(op='fault', id=2, fault='late_reply', delay=9)['ok']
        assert bus_sim.control(op='fault', id=2, fault='late_reply', delay=1.0)['ok']
        t = time.monotonic()
        result, error = ph.write1ByteTxRx(port, 2, 65, 1)       # LED on: the late one
        assert result == sdk.COMM_RX_TIMEOUT and time.monotonic() - t < 1.0
        assert bus_sim.control(op='state')['servos']['2']['fault'] == 'none'
        time.sleep(1.1)                                          # the late packet arrives
        value, result, error = ph.read1ByteTxRx(port, 2, 65)
        assert (value, result, error) == (1, sdk.COMM_SUCCESS, 0)   # the write took effect
        assert ph.write1ByteTxRx(port, 2, 65, 0) == (sdk.COMM_SUCCESS, 0)
    finally:
        port.closePort()


def test_the_pty_bus_answers_dynamixel_sdk(bus_sim):
    """Through the real pseudo-terminal: PING, bulk read, bulk write, sync write, factory reset."""
    port = PatientPort(bus_sim.port)
    ph = sdk.PacketHandler(2.0)
    assert port.openPort() and port.setBaudRate(1000000)
    try:
        model, result, error = ph.ping(port, 3)
        assert (model, result, error) == (1020, sdk.COMM_SUCCESS, 0)
        bw = sdk.GroupBulkWrite(port, ph)
        assert bw.addParam(1, 65, 1, [1]) and bw.addParam(2, 112, 4, [50, 0, 0, 0])
        assert bw.txPacket() == sdk.COMM_SUCCESS
        br = sdk.GroupBulkRead(port, ph)
        assert br.addParam(1, 65, 1) and br.addParam(2, 112, 4) and br.addParam(3, 0, 2)
        assert br.txRxPacket() == sdk.COMM_SUCCESS
        assert br.getData(1, 65, 1) == 1 and br.getData(2, 112, 4) == 50
        assert br.getData(3, 0, 2) == 1020
        sw = sdk.GroupSyncWrite(port, ph, 65, 1)
        for i in (1, 2, 3):
            sw.addParam(i, [0])
        assert sw.txPacket() == sdk.COMM_SUCCESS
        led, result, _ = ph.read1ByteTxRx(port, 1, 65)
        assert (led, result) == (0, sdk.COMM_SUCCESS)
        result, error = ph.factoryReset(port, 2, 0x02)
        assert result == sdk.COMM_SUCCESS and error == 0
        assert bus_sim.control(op='state')['servos']['2']['profile_velocity'] == 0
        # a silent servo is a timeout for the SDK, a corrupted reply a corrupt packet
        bus_sim.control(op='fault', id=1, fault='no_reply')
        assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
        bus_sim.control(op='fault', id=1, fault='bad_crc')
        assert ph.ping(port, 1)[1] == sdk.COMM_RX_CORRUPT
    finally:
        port.closePort()


def test_wire_speed_is_emulated(spawn, tmp_path):
    """At 9600 baud a 3-servo sync read takes its wire time (~80 ms); at 1 Mbps far less."""
    import pathlib
    link = tmp_path / 'slow'
    proc = spawn('node:weld_sim/servo_bus_sim', '--link', link, '--baud', '9600',
                 name='slow_sim')
    deadline = time.monotonic() + 20
    while not pathlib.Path(link).exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    port = PatientPort(str(link))
    ph = sdk.PacketHandler(2.0)
    assert port.openPort() and port.setBaudRate(9600)
    try:
        ph.write1ByteTxRx(port, 1, 9, 0)
        t = time.monotonic()
        value, result, _ = ph.read4ByteTxRx(port, 1, 132)
        elapsed = time.monotonic() - t
        assert result == sdk.COMM_SUCCESS and value == 2048
        assert elapsed >= (14 + 15) * 10 / 9600 * 0.9      # instruction + status bytes
    finally:
        port.closePort()
        proc.stop()


def test_control_from_the_command_line(bus_sim):
    import json
    import subprocess
    import sys
    out = subprocess.run([sys.executable, '-m', 'weld_sim.sim_control', bus_sim.sock,
                          '{"op": "fault", "id": 2, "fault": "no_reply"}'],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and json.loads(out.stdout)['ok']
    assert bus_sim.control(op='state')['servos']['2']['fault'] == 'no_reply'
    bad = subprocess.run([sys.executable, '-m', 'weld_sim.sim_control', bus_sim.sock,
                          '{"op": "fault", "id": 9, "fault": "none"}'],
                         capture_output=True, text=True, timeout=30)
    assert bad.returncode == 1 and 'no servo with id 9' in bad.stdout


def test_at_home_starts_the_servos_at_the_arm_home(spawn, tmp_path, arm):
    from weld_driver.servo_bus import ServoBus, joint_servos
    link = tmp_path / 'home'
    proc = spawn('node:weld_sim/servo_bus_sim', '--link', link, '--at-home', name='home')
    deadline = time.monotonic() + 20
    while not link.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    bus = ServoBus(joint_servos(arm), str(link), latency_timer_ms=16.0, retries=2)
    try:
        assert bus.open().ok
        r = bus.read_state()
        assert r.ok and abs(r.positions - arm.home_position).max() < 2 * arm.rad_per_tick
    finally:
        bus.close()
        proc.stop()
