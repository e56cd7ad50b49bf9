"""A software Dynamixel bus: a process that answers Protocol 2.0 on a pseudo-terminal.

The driver opens the pty slave (``--link`` gives it a stable name) exactly as it would open
/dev/ttyUSB0: through dynamixel_sdk's PortHandler. Every byte is real Protocol 2.0 (CRC-16, byte
stuffing, status packets with error bits). Each simulated servo has an X-series control table
(XM430-W350), EEPROM locked while torque is on, motion toward the goal at the profile
velocity/acceleration, a return delay time, and an emulated wire speed: a reply is written when
its last byte would have arrived at the baud rate (10 bits a byte).

As the XM430 e-manual describes them:

- Bus Watchdog (98): with torque on and a value of 1..127 [20 ms], a servo that receives no
  instruction for that long stops where it is and the value reads -1; while tripped, writes of
  Goal PWM / Current / Velocity / Position are refused (data range error in the status packet)
  and ignored in SYNC_WRITE / BULK_WRITE; writing 0 to Bus Watchdog clears it.
- Status Return Level (68): 0 answers PING only, 1 PING and READ (READ, SYNC_READ, BULK_READ),
  2 every instruction (the default); 0..2, else a data range error.
- REBOOT (and the ``reset`` request below, a power cycle): RAM back to its defaults (torque
  off, Bus Watchdog 0, Status Return Level 2), EEPROM kept.

Instructions: PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT, SYNC_READ,
SYNC_WRITE, BULK_READ, BULK_WRITE (FAST_SYNC_READ is answered with an instruction error).

Faults on demand through ``--control SOCKET`` (a Unix socket; one JSON object per line, one
JSON reply per line), or with ``control()`` below::

    {"op": "fault", "id": 2, "fault": "no_reply"}   servo 2 stops answering
    {"op": "fault", "id": 2, "fault": "bad_crc"}    servo 2's replies carry a wrong CRC
    {"op": "fault", "id": 2, "fault": "overload"}   overload bit in Hardware Error Status,
                                                     torque off, alert bit in every status
    {"op": "fault", "id": 2, "fault": "jam"}        servo 2 is blocked: answers, does not move
    {"op": "fault", "id": 2, "fault": "late_reply", "delay": 0.03}
                                                     servo 2's next status packet is sent
                                                     0.03 s late (past the driver's timeout),
                                                     while the bus goes on; then it answers
                                                     on time again
    {"op": "fault", "id": 2, "fault": "none"}       clear no_reply / bad_crc / jam
    {"op": "reset", "id": 2}                         servo 2 loses power for a moment: RAM
                                                     defaults (torque off), as after REBOOT
    {"op": "state"}                                  every servo's table values and counters
    {"op": "place", "id": 1, "ticks": 2048}         put a servo at a position (torque off only)
    {"op": "stall", "s": 0.06}                       the whole bus hears nothing for 0.06 s:
                                                     bytes wait in the pty and are answered
                                                     after it (what a busy host does when the
                                                     kernel worker that carries a serial
                                                     port's bytes waits for a CPU)

Each reply has "ok", and "t": the sender's time.monotonic() when the request took effect (the
same clock as every process on the machine), so a test can time fault -> reaction.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import struct
import sys
import time

from weld_driver import control_table as ct
from weld_node import realtime
from weld_sim import protocol2 as p2
from weld_sim import sim_control

FAULTS = ('none', 'no_reply', 'bad_crc', 'overload', 'jam', 'late_reply')
GOAL_ITEMS = ('goal_pwm', 'goal_current', 'goal_velocity', 'goal_position')


class SimServo:
    """One X-series servo: control table, motion model and injected faults."""

    def __init__(self, dxl_id: int, model_number: int = 1020, start_ticks: int = 2048):
        self.table = bytearray(ct.TABLE_SIZE)
        for it in ct.ITEMS.values():
            self._put(it, it.default)
        self._put(ct.item('model_number'), model_number)
        self._put(ct.item('id'), dxl_id)
        self.position = float(start_ticks)     # [ticks]
        self.velocity = 0.0                    # [ticks/s]
        self._sync_goal()
        self.fault = 'none'
        self.late_delay = 0.0                  # [s] how late the next reply is (late_reply)
        self.registered: tuple[int, bytes] | None = None
        self.last_packet_time = time.monotonic()
        self.start_time = time.monotonic()

    # --- table access -------------------------------------------------------------------------
    def _put(self, it: ct.Item, value: int) -> None:
        self.table[it.address:it.address + it.size] = ct.to_unsigned(int(value), it.size) \
            .to_bytes(it.size, 'little')

    def get(self, name: str) -> int:
        it = ct.item(name)
        raw = int.from_bytes(self.table[it.address:it.address + it.size], 'little')
        return ct.to_signed(raw, it.size) if it.signed else raw

    def set(self, name: str, value: int) -> None:
        self._put(ct.item(name), value)

    @property
    def dxl_id(self) -> int:
        return self.get('id')

    @property
    def torque_on(self) -> bool:
        return self.get('torque_enable') == 1

    def _sync_goal(self) -> None:
        self.set('goal_position', int(round(self.position)))
        self.set('present_position', int(round(self.position)))

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """(error, data) for a READ of length bytes at address."""
        if address + length > ct.TABLE_SIZE or length == 0:
            return p2.ERR_DATA_LENGTH, b''
        return 0, bytes(self.table[address:address + length])

    def write(self, address: int, data: bytes) -> int:
        """Write data at address as the firmware does; return the status error number."""
        end = address + len(data)
        if end > ct.TABLE_SIZE or not data:
            return p2.ERR_DATA_LENGTH
        if address < ct.EEPROM_END and self.torque_on:
            return p2.ERR_ACCESS      # EEPROM is locked while torque is on
        writes = []
        a = address
        while a < end:
            it = ct.item_at(a)
            if it is None or not it.writable or a + it.size > end:
                return p2.ERR_ACCESS
            raw = int.from_bytes(data[a - address:a - address + it.size], 'little')
            writes.append((it, ct.to_signed(raw, it.size) if it.signed else raw))
            a += it.size
        for it, value in writes:
            err = self._check(it, value)
            if err:
                return err
        for it, value in writes:
            self._put(it, value)
            if it.name == 'torque_enable' and value == 0:
                self.velocity = 0.0
            if it.name == 'torque_enable' and value == 1:
                self.set('goal_position', int(round(self.position)))
        return 0

    def _check(self, it: ct.Item, value: int) -> int:
        if it.name == 'torque_enable':
            if value not in (0, 1):
                return p2.ERR_DATA_RANGE
            if value == 1 and self.get('hardware_error_status'):
                return p2.ERR_RESULT_FAIL   # needs a reboot first
        if it.name == 'operating_mode' and value not in (0, 1, 3, 4, 5, 16):
            return p2.ERR_DATA_RANGE
        if it.name == 'return_delay_time' and not 0 <= value <= 254:
            return p2.ERR_DATA_RANGE
        if it.name in GOAL_ITEMS and self.get('bus_watchdog') == ct.BUS_WATCHDOG_TRIPPED:
            return p2.ERR_DATA_RANGE          # tripped: goals refused until 0 is written
        if it.name == 'goal_position':
            if not self.get('min_position_limit') <= value <= self.get('max_position_limit'):
                return p2.ERR_DATA_LIMIT
        if it.name == 'bus_watchdog' and not 0 <= value <= 127:
            return p2.ERR_DATA_RANGE
        if it.name == 'status_return_level' and not 0 <= value <= 2:
            return p2.ERR_DATA_RANGE
        return 0

    def error_byte(self, number: int = 0) -> int:
        alert = p2.ERROR_ALERT if self.get('hardware_error_status') else 0
        return alert | number

    # --- motion -------------------------------------------------------------------------------
    def step(self, now: float, dt: float) -> None:
        """Advance the motion model by dt [s] at time now [s]."""
        wd = self.get('bus_watchdog')
        if wd > 0 and self.torque_on and now - self.last_packet_time > wd * ct.BUS_WATCHDOG_UNIT_S:
            self.set('bus_watchdog', ct.BUS_WATCHDOG_TRIPPED)   # stop where it is
            self.set('goal_position', int(round(self.position)))
        if not self.torque_on or dt <= 0 or self.fault == 'jam':
            self.velocity = 0.0
        else:
            tick_per_rev = 4096.0
            pv = self.get('profile_velocity') or self.get('velocity_limit')
            vmax = pv * ct.VELOCITY_UNIT_RPM / 60.0 * tick_per_rev
            pa = self.get('profile_acceleration')
            amax = pa * ct.ACCELERATION_UNIT_RPM2 / 3600.0 * tick_per_rev if pa else 1e7
            err = self.get('goal_position') - self.position
            v_des = min(vmax, (2.0 * amax * abs(err)) ** 0.5, abs(err) / dt)
            v_des = v_des if err >= 0 else -v_des
            dv = max(-amax * dt, min(amax * dt, v_des - self.velocity))
            self.velocity += dv
            self.position += self.velocity * dt
        pos = int(round(self.position))
        self.set('present_position', pos)
        self.set('present_velocity', int(round(self.velocity / 4096.0 * 60.0
                                               / ct.VELOCITY_UNIT_RPM)))
        self.set('present_current', int(round(12 + abs(self.velocity) * 0.05)) if self.torque_on
                 else 0)
        self.set('moving', 1 if abs(self.velocity) > 1.0 else 0)
        self.set('realtime_tick', int((now - self.start_time) * 1000) % 32768)

    def reboot(self) -> None:
        keep = bytes(self.table[:ct.EEPROM_END])
        for it in ct.ITEMS.values():
            if not it.eeprom:
                self._put(it, it.default)
        self.table[:ct.EEPROM_END] = keep
        self.velocity = 0.0
        self._sync_goal()

    def factory_reset(self, keep_id: bool) -> None:
        dxl_id, model = self.get('id'), self.get('model_number')
        for it in ct.ITEMS.values():
            self._put(it, it.default)
        self.set('model_number', model)
        self.set('id', dxl_id if keep_id else 1)
        self.velocity = 0.0
        self._sync_goal()


class BusSim:
    """The servos on one bus and the Protocol 2.0 instruction handling (no I/O)."""

    def __init__(self, ids: list[int], model_number: int = 1020,
                 start_ticks: list[int] | None = None):
        start_ticks = start_ticks or [2048] * len(ids)
        self.servos = {i: SimServo(i, model_number, t) for i, t in zip(ids, start_ticks)}
        self.parser = p2.PacketParser()
        self.packets = 0
        self.last_step = time.monotonic()
        self.stall_until = 0.0      # [s] time.monotonic() until which the pty is not read

    def step(self, now: float) -> None:
        dt = now - self.last_step
        self.last_step = now
        for s in self.servos.values():
            s.step(now, dt)

    def _status(self, servo: SimServo, number: int, params: bytes = b'') -> list[bytes]:
        """The status packet of servo, or none when it is silent; corrupted on bad_crc."""
        if servo.fault == 'no_reply':
            return []
        pkt = p2.build_status(servo.dxl_id, servo.error_byte(number), params)
        if servo.fault == 'bad_crc':
            pkt = pkt[:-2] + bytes([pkt[-2] ^ 0x5A, pkt[-1]])
        return [pkt]

    def _replies_for_level(self, servo: SimServo, inst: int) -> bool:
        level = servo.get('status_return_level')
        return inst == p2.PING or level >= ct.STATUS_RETURN_ALL or (
            level == ct.STATUS_RETURN_READ and inst in (p2.READ, p2.SYNC_READ, p2.BULK_READ))

    def handle(self, pkt: p2.Packet, now: float) -> list[bytes]:
        """Status packets answering one instruction packet, in bus order."""
        self.packets += 1
        self.step(now)
        targets = [pkt.dxl_id] if pkt.dxl_id != p2.BROADCAST_ID else list(self.servos)
        for t in targets:
            if t in self.servos:
                self.servos[t].last_packet_time = now
        inst, prm = pkt.instruction, pkt.params
        if inst in (p2.SYNC_READ, p2.SYNC_WRITE, p2.BULK_READ, p2.BULK_WRITE):
            return self._group(inst, prm, now)
        if pkt.dxl_id == p2.BROADCAST_ID:
            out = []
            for s in self.servos.values():
                out += self._unicast(s, inst, prm, broadcast=True)
            return out
        servo = self.servos.get(pkt.dxl_id)
        if servo is None:
            return []
        return self._unicast(servo, inst, prm, broadcast=False)

    def _unicast(self, s: SimServo, inst: int, prm: bytes, broadcast: bool) -> list[bytes]:
        if inst == p2.PING:
            return self._status(s, 0, struct.pack('<HB', s.get('model_number'),
                                                  s.get('firmware_version')))
        reply = not broadcast and self._replies_for_level(s, inst)
        if inst == p2.READ and len(prm) == 4:
            addr, length = struct.unpack('<HH', prm)
            err, data = s.read(addr, length)
            return self._status(s, err, data) if reply else []
        if inst in (p2.WRITE, p2.REG_WRITE) and len(prm) >= 3:
            addr = prm[0] | (prm[1] << 8)
            if inst == p2.WRITE:
                err = s.write(addr, prm[2:])
            else:
                s.registered = (addr, bytes(prm[2:]))
                s.table[ct.item('registered_instruction').address] = 1
                err = 0
            return self._status(s, err) if reply else []
        if inst == p2.ACTION:
            err = 0
            if s.registered is not None:
                err = s.write(*s.registered)
                s.registered = None
                s.table[ct.item('registered_instruction').address] = 0
            return self._status(s, err) if reply else []
        if inst == p2.REBOOT:
            out = self._status(s, 0) if reply else []
            s.reboot()
            return out
        if inst == p2.FACTORY_RESET:
            if s.torque_on:
                return self._status(s, p2.ERR_ACCESS) if reply else []
            out = self._status(s, 0) if reply else []
            s.factory_reset(keep_id=bool(prm and prm[0] in (0x01, 0x02)))
            return out
        return self._status(s, p2.ERR_INSTRUCTION) if reply else []

    def _group(self, inst: int, prm: bytes, now: float) -> list[bytes]:
        out: list[bytes] = []
        if inst in (p2.SYNC_READ, p2.SYNC_WRITE):
            if len(prm) < 4:
                return out
            addr, length = struct.unpack('<HH', prm[:4])
            if inst == p2.SYNC_READ:
                for dxl_id in prm[4:]:
                    s = self.servos.get(dxl_id)
                    if s is not None:
                        s.last_packet_time = now
                        err, data = s.read(addr, length)
                        if self._replies_for_level(s, inst):
                            out += self._status(s, err, data)
            else:
                body = prm[4:]
                for k in range(0, len(body) - length, length + 1):
                    s = self.servos.get(body[k])
                    if s is not None:
                        s.last_packet_time = now
                        s.write(addr, body[k + 1:k + 1 + length])
            return out
        k = 0
        while k + 5 <= len(prm):
            dxl_id, addr, length = prm[k], prm[k + 1] | (prm[k + 2] << 8), \
                prm[k + 3] | (prm[k + 4] << 8)
            s = self.servos.get(dxl_id)
            if inst == p2.BULK_READ:
                k += 5
                if s is not None:
                    s.last_packet_time = now
                    err, data = s.read(addr, length)
                    if self._replies_for_level(s, inst):
                        out += self._status(s, err, data)
            else:
                data = prm[k + 5:k + 5 + length]
                k += 5 + length
                if s is not None:
                    s.last_packet_time = now
                    s.write(addr, data)
        return out

    def control(self, req: dict) -> dict:
        """Answer one control-socket request (see the module docstring)."""
        now = time.monotonic()
        self.step(now)
        op = req.get('op')
        if op == 'state':
            servos = {}
            for i, s in self.servos.items():
                servos[str(i)] = {name: s.get(name) for name in (
                    'torque_enable', 'operating_mode', 'goal_position', 'present_position',
                    'present_velocity', 'profile_velocity', 'profile_acceleration',
                    'hardware_error_status', 'return_delay_time', 'bus_watchdog',
                    'status_return_level',
                    'min_position_limit', 'max_position_limit')}
                servos[str(i)]['fault'] = s.fault
            return {'ok': True, 't': now, 'servos': servos, 'packets': self.packets,
                    'crc_errors': self.parser.crc_errors}
        if op == 'stall':
            duration = req.get('s')
            if not isinstance(duration, (int, float)) or not 0.0 < duration <= 5.0:
                return {'ok': False, 't': now, 'error': f's {duration!r}: expected 0 < s <= 5'}
            self.stall_until = now + float(duration)
            return {'ok': True, 't': now}
        servo = self.servos.get(req.get('id'))
        if servo is None:
            return {'ok': False, 't': now, 'error': f'no servo with id {req.get("id")!r}; '
                                                     f'ids are {sorted(self.servos)}'}
        if op == 'fault':
            fault = req.get('fault')
            if fault not in FAULTS:
                return {'ok': False, 't': now, 'error': f'fault {fault!r}: expected one of '
                                                         f'{FAULTS}'}
            if fault == 'late_reply':
                delay = req.get('delay', 0.05)
                if not isinstance(delay, (int, float)) or not 0.0 < delay <= 5.0:
                    return {'ok': False, 't': now, 'error': f'delay {delay!r}: expected '
                                                             '0 < delay <= 5 s'}
                servo.late_delay = float(delay)
                servo.fault = fault
            elif fault == 'overload':
                servo.set('hardware_error_status',
                          servo.get('hardware_error_status') | ct.HW_OVERLOAD)
                servo.set('torque_enable', 0)   # overload shutdown, as the firmware does
                servo.velocity = 0.0
            else:
                servo.fault = fault
            return {'ok': True, 't': now}
        if op == 'reset':
            servo.reboot()
            return {'ok': True, 't': now}
        if op == 'place':
            if servo.torque_on:
                return {'ok': False, 't': now, 'error': 'torque is on: cannot move by hand'}
            servo.position = float(req.get('ticks', 2048))
            servo._sync_goal()
            return {'ok': True, 't': now}
        return {'ok': False, 't': now, 'error': f'unknown op {op!r}: fault, state, place, '
                                                 'reset'}


def control(socket_path: str | os.PathLike, timeout: float = 5.0, **request) -> dict:
    """Send one request to a running servo_bus_sim and return its reply.

    Example: ``control('/tmp/x/bus.sock', op='fault', id=2, fault='no_reply')``.

    :param socket_path: the --control socket of the simulator
    :param timeout: [s] to wait for the reply
    :raises OSError: when the simulator is not reachable
    """
    return sim_control.request(socket_path, timeout, **request)


def wait_until(deadline: float) -> None:
    """Sleep, then spin for the last fraction of a millisecond, until time.monotonic()."""
    remaining = deadline - time.monotonic()
    if remaining > 0.0006:
        time.sleep(remaining - 0.0005)
    while time.monotonic() < deadline:
        pass


class PtyBus:
    """The I/O of the simulator: a pty, the wire timing and the control socket."""

    def __init__(self, bus: BusSim, baud_rate: int, link: str | None,
                 control_path: str | None):
        self.bus = bus
        self.byte_time = 10.0 / baud_rate   # [s] start + 8 data + stop bits
        self.master, self.slave, self.slave_name = sim_control.open_pty(link)
        self.link = link
        self.server = sim_control.JsonLineServer(control_path, bus.control) \
            if control_path else None
        self.late: list[tuple[float, bytes]] = []     # (due time.monotonic() [s], packet)

    def serve_once(self, timeout: float = 0.01) -> None:
        stalled = self.bus.stall_until - time.monotonic()
        fds = ([self.master] if stalled <= 0 else []) + (self.server.fds() if self.server else [])
        if stalled > 0:
            timeout = min(timeout, stalled)
        if self.late:
            timeout = max(0.0, min(timeout, min(t for t, _ in self.late) - time.monotonic()))
        readable, _, _ = select.select(fds, [], [], timeout)
        self._send_late()
        for fd in readable:
            if fd == self.master:
                self._on_bytes()
            else:
                self.server.handle(fd)
        self.bus.step(time.monotonic())

    def _on_bytes(self) -> None:
        try:
            data = os.read(self.master, 4096)
        except OSError:
            return
        t = time.monotonic()
        for pkt in self.bus.parser.feed(data):
            # the instruction's own bytes take wire time before any servo can answer
            t = max(t, time.monotonic()) + len(pkt.raw) * self.byte_time
            for reply in self.bus.handle(pkt, time.monotonic()):
                servo = self.bus.servos.get(reply[4])
                delay = servo.get('return_delay_time') * ct.RETURN_DELAY_UNIT_S if servo else 0
                t += delay + len(reply) * self.byte_time
                if servo is not None and servo.fault == 'late_reply':
                    # this one reply only: it arrives after the master has given up on it
                    self.late.append((t + servo.late_delay, reply))
                    servo.fault, servo.late_delay = 'none', 0.0
                    continue
                wait_until(t)
                os.write(self.master, reply)

    def _send_late(self) -> None:
        now = time.monotonic()
        for item in [x for x in self.late if x[0] <= now]:
            self.late.remove(item)
            os.write(self.master, item[1])

    def close(self) -> None:
        if self.link and os.path.islink(self.link):
            os.unlink(self.link)
        if self.server:
            self.server.close()
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


#: Real-time priority of the simulator: above the driver's bus process (SCHED_FIFO
#: realtime.LEVEL_CONTROL), which stands on the other side of the wire; real servos never wait
#: for the host's CPU.
SIM_PRIORITY = realtime.LEVEL_SIMULATOR


def raise_priority() -> str:
    """Real servos answer within microseconds whatever the host does; a simulator process on
    a busy host may wait tens of ms for a CPU. Round-robin real-time priority SIM_PRIORITY
    (above the driver's bus process and anything else of the stack) lets the
    simulator answer at once; it sleeps in select() between packets and spins at most ~0.5 ms
    per reply, and the kernel's real-time throttling bounds it anyway. Falls back to nice -10,
    then to nothing. Returns what it got."""
    return realtime.raise_priority(policy=realtime.SCHED_RR, level=SIM_PRIORITY)[0]


def _int_list(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: expected comma-separated integers')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='servo_bus_sim',
        description='Software Dynamixel Protocol 2.0 bus on a pseudo-terminal (XM430-W350 '
                    'servos). Prints the pty name, then serves until SIGINT/SIGTERM.')
    parser.add_argument('--link', help='make a symlink at this path to the pty slave, '
                                       'e.g. /tmp/weld/ttyWELD0')
    parser.add_argument('--ids', type=_int_list, default=[1, 2, 3],
                        help='servo ids on the bus (default 1,2,3)')
    parser.add_argument('--control', help='Unix socket for fault injection (JSON lines)')
    parser.add_argument('--baud', type=int, default=1_000_000,
                        help='emulated wire speed [bit/s] (default 1000000: 10 us a byte)')
    parser.add_argument('--model-number', type=int, default=1020,
                        help='model number answered to PING (default 1020, XM430-W350)')
    parser.add_argument('--start-ticks', type=_int_list, default=None,
                        help='initial present position of each servo [ticks] (default 2048)')
    parser.add_argument('--at-home', action='store_true',
                        help="start each servo at the arm's home_position (weld_geometry arm "
                             'file: ids, zero offsets and directions)')
    parser.add_argument('--normal-priority', action='store_true',
                        help='do not raise the process priority (by default real-time '
                             f'round-robin {SIM_PRIORITY}, else nice -10, when permitted)')
    args = parser.parse_args(argv)
    if args.start_ticks and len(args.start_ticks) != len(args.ids):
        parser.error(f'--start-ticks has {len(args.start_ticks)} values for {len(args.ids)} ids')
    if args.at_home:
        from weld_geometry.arm_model import load_arm
        arm = load_arm()
        by_id = {j.servo_id: j.to_ticks(q) for j, q in zip(arm.joints, arm.home_position)}
        missing = [i for i in args.ids if i not in by_id]
        if missing:
            parser.error(f'--at-home: ids {missing} are not servos of the arm file {arm.source}')
        args.start_ticks = [by_id[i] for i in args.ids]
    if args.baud <= 0:
        parser.error(f'--baud {args.baud}: must be positive')
    if not args.normal_priority:
        raise_priority()
    bus = BusSim(args.ids, args.model_number, args.start_ticks)
    pty = PtyBus(bus, args.baud, args.link, args.control)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    print(f'servo_bus_sim: ids {args.ids} on {pty.slave_name}'
          + (f' (link {args.link})' if args.link else '')
          + (f', control {args.control}' if args.control else ''), flush=True)
    try:
        while not stop:
            pty.serve_once()
    except KeyboardInterrupt:
        pass
    finally:
        pty.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
