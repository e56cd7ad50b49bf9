"""The driver's servo bus: the arm's Dynamixel X-series servos through ROBOTIS dynamixel_sdk.

Radians at the interface, ticks inside:
``ticks = zero_offset_ticks + direction * q / rad_per_tick``
with the per-joint values of the arm file (weld_geometry.arm_model.JointSpec, which owns it).
Every exchange is dynamixel_sdk Protocol 2.0 (PortHandler, PacketHandler(2.0), GroupSyncWrite,
GroupSyncRead). Communication problems are returned as values (BusResult, BusReading), never
raised, so the control loop can turn the arc off first and decide afterwards.

Every instruction that waits for a status packet (PING, READ, WRITE, REBOOT, SYNC_READ) is
retried up to ``retries`` times when the reply is missing or corrupt; a status packet is taken
as the answer only when its id and its length match (a late reply to an earlier exchange is
skipped, never read as this one's). SYNC_WRITE has no reply and is sent once. The retries used
are counted for diagnostics.

Before every plan (set_torque(True)): Status Return Level (68) is made 2 (reply to every
instruction; a servo left at 0 or 1 is set back with an instruction that expects no reply and
then read back), a tripped Bus Watchdog (98 = -1: the servo refuses Goal Position) is cleared by
writing 0 as the e-manual says, the goal is set to the present position, torque goes on and the
Bus Watchdog is written and read back.

The sync read takes present current, velocity and position (addresses 126..135) of every servo
in one instruction. dynamixel_sdk's GroupSyncRead.rxPacket() throws each status packet's error
byte away, so the status packets are collected with PacketHandler.readRx(), which keeps it: bit 7
(hardware alert) says that Hardware Error Status is non-zero, which is then read (address 70).

USB latency: an FTDI USB-serial adapter holds received bytes for its latency timer (16 ms by
default) before handing them over. Set it to 1 ms on real hardware
(``echo 1 > /sys/bus/usb-serial/devices/ttyUSB0/latency_timer``) and pass the same value as
``latency_timer_ms``: dynamixel_sdk sizes its reply timeouts as 2 x latency + 2 ms + wire time.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import select
import time

import dynamixel_sdk as sdk
import numpy as np

from weld_driver import control_table as ct
from weld_driver.errors import BusError
from weld_geometry.arm_model import ArmModel, JointSpec


#: Bytes of a status packet besides its parameters (header 4, id, length 2, inst, error, CRC 2).
STATUS_OVERHEAD = 11


def joint_servos(arm: ArmModel) -> list[JointSpec]:
    """The joints of the arm file in joint order: each JointSpec names its servo (servo_id) and
    owns its tick <-> radian mapping (to_ticks, to_rad, tick_limits)."""
    return list(arm.joints)


@dataclasses.dataclass
class BusResult:
    """Outcome of a bus operation: ok, or why not (naming the servo)."""

    ok: bool
    reason: str = ''


@dataclasses.dataclass
class BusReading:
    """One sync read of every servo.

    positions [rad], velocities [rad/s], currents [A]: shape (n,), NaN when not ok.
    hardware_error: servo id -> Hardware Error Status value, only the non-zero ones.
    failed_ids: servos whose status packet was missing or corrupt on the last attempt.
    attempts: sync reads it took (1 + retries used). stamp: time.monotonic() of the read [s].
    silent: no byte came back from any servo on the last attempt. One servo silent while the
    others answer is that servo's fault; the whole bus silent is also what a busy host looks
    like (the kernel worker that carries a serial port's received bytes waits for a CPU), so it
    is not retried here: the control loop holds and tries again (ControlLoop).
    """

    ok: bool
    positions: np.ndarray
    velocities: np.ndarray
    currents: np.ndarray
    hardware_error: dict[int, int]
    failed_ids: list[int]
    reason: str
    attempts: int
    stamp: float
    silent: bool = False


class LatencyPortHandler(sdk.PortHandler):
    """dynamixel_sdk's PortHandler with the USB latency timer as a per-port value [ms].

    The SDK keeps it in the module constant port_handler.LATENCY_TIMER (16 ms) and tells users
    to edit it; an instance attribute lets each bus use the value its adapter is set to.
    """

    def __init__(self, port_name: str, latency_timer_ms: float):
        super().__init__(port_name)
        self.latency_timer_ms = float(latency_timer_ms)
        self.received = 0        # bytes read from the port since it was made (counter)

    def reply_timeout_s(self, packet_length: int = 11) -> float:
        """[s] how long the SDK waits for a status packet of packet_length bytes."""
        return (self.tx_time_per_byte * packet_length + self.latency_timer_ms * 2.0
                + 2.0) / 1000.0

    def readPort(self, length):  # noqa: N802 (SDK name)
        """What has arrived, waiting in select() (not spinning) until bytes come, at most to
        the packet timeout: the SDK's rxPacket polls this in a loop, and a real-time thread
        that spins in it would starve the rest of the host (and the software bus)."""
        with self._transaction_ends_on_error():
            data = self.ser.read(length)
            if not data and self.is_open_for_wait():
                remaining = (self.packet_start_time + self.packet_timeout
                             - self.getCurrentTime())
                if remaining > 0:
                    select.select([self.ser.fileno()], [], [], min(remaining, 50.0) / 1000.0)
                    data = self.ser.read(length)
        self.received += len(data)
        return data

    def writePort(self, packet):  # noqa: N802 (SDK name)
        with self._transaction_ends_on_error():
            return super().writePort(packet)

    def clearPort(self):  # noqa: N802 (SDK name)
        with self._transaction_ends_on_error():
            return super().clearPort()

    @contextlib.contextmanager
    def _transaction_ends_on_error(self):
        """A port error also ends the SDK's transaction. The SDK marks the port in use when it
        sends a packet and clears that when the reply is taken; an exception in between (an
        adapter unplugged, EIO) left it marked, and every later transaction, torque off at
        shutdown included, failed with "Port is in use!" instead of the error."""
        try:
            yield
        except Exception:
            self.is_using = False
            raise

    def is_open_for_wait(self) -> bool:
        return self.ser is not None and self.ser.is_open and self.packet_timeout > 0

    def setPacketTimeout(self, packet_length):  # noqa: N802 (SDK name)
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (self.tx_time_per_byte * packet_length
                               + self.latency_timer_ms * 2.0 + 2.0)


class ServoBus:
    """The arm's servos on one Protocol 2.0 bus.

    :param servos: one JointSpec per joint (see joint_servos(arm))
    :param port: serial device, e.g. /dev/ttyUSB0 (or the software bus's pty link)
    :param baud_rate: [bit/s], e.g. 1000000
    :param model: servo model expected on every id (checked by PING)
    :param latency_timer_ms: [ms] the adapter's USB latency timer
    :param retries: extra sync-read attempts after a missing or corrupt reply (bounded retry)
    """

    def __init__(self, servos: list[JointSpec], port: str, baud_rate: int = 1_000_000,
                 model: str = 'XM430-W350', latency_timer_ms: float = 4.0, retries: int = 1):
        if not servos:
            raise BusError('no servos given')
        if retries < 0:
            raise BusError(f'retries = {retries}: must be >= 0')
        self.servos = list(servos)
        self.ids = [s.servo_id for s in servos]
        self.port_name = port
        self.baud_rate = int(baud_rate)
        self.model = model
        self.model_number = ct.model_number(model)
        self.retries = int(retries)
        self.port = LatencyPortHandler(port, latency_timer_ms)
        self.ph = sdk.PacketHandler(2.0)
        self._goal = sdk.GroupSyncWrite(self.port, self.ph, ct.item('goal_position').address, 4)
        self._torque = sdk.GroupSyncWrite(self.port, self.ph,
                                          ct.item('torque_enable').address, 1)
        self._read = sdk.GroupSyncRead(self.port, self.ph, ct.STATE_BLOCK_ADDRESS,
                                       ct.STATE_BLOCK_SIZE)
        for s in self.servos:
            self._read.addParam(s.servo_id)
        self.is_open = False
        self.crc_failures = 0        # corrupt (or short) status packets seen, for diagnostics
        self.timeouts = 0            # missing status packets seen
        self.retried = 0             # instructions sent again after a missing/corrupt reply
        self.watchdog_clears = 0     # tripped Bus Watchdogs cleared before a plan
        self.status_level_fixes = 0  # servos whose Status Return Level had to be set to 2
        self._bus_watchdog_units = 0
        self.tripped_ids: list[int] = []   # servos whose Bus Watchdog had tripped (last start)

    def _count(self, result: int) -> None:
        if result == sdk.COMM_RX_CORRUPT:
            self.crc_failures += 1
        elif result == sdk.COMM_RX_TIMEOUT:
            self.timeouts += 1

    def _status(self, dxl_id: int, n_params: int) -> tuple[list[int], int, int]:
        """(parameters, result, error) of the status packet of dxl_id with n_params parameters.

        The SDK's *TxRx calls take any status packet of the id as the answer; a late one from an
        earlier exchange (another instruction, so another length) would then be read as this
        one's, e.g. a WRITE's CRC as the byte a READ asked for. Packets of another length are
        skipped until the timeout.
        """
        self.port.setPacketTimeout(STATUS_OVERHEAD + n_params)
        while True:
            packet, result = self.ph.rxPacket(self.port, False)
            if result != sdk.COMM_SUCCESS:
                return [], result, 0
            if packet[4] == dxl_id and len(packet) == STATUS_OVERHEAD + n_params:
                return packet[9:9 + n_params], result, packet[8]

    def _request(self, dxl_id: int, instruction: int, params: list[int],
                 n_reply: int) -> tuple[list[int], int, int]:
        """Send one instruction to dxl_id and wait for its status packet, retried up to
        ``retries`` times when the reply is missing or corrupt: (parameters, result, error).

        A status packet with an error number is an answer (the servo refused), and so is the
        hardware alert bit: neither is retried.
        """
        packet = [0] * 8 + list(params) + [0, 0]
        packet[4], packet[5], packet[6] = dxl_id, (len(params) + 3) & 0xFF, (len(params) + 3) >> 8
        packet[7] = instruction
        for attempt in range(self.retries + 1):
            if attempt:
                self.retried += 1
            result = self.ph.txPacket(self.port, list(packet))
            if result != sdk.COMM_SUCCESS:
                return [], result, 0            # port busy / tx failed: not the servo's fault
            data, result, error = self._status(dxl_id, n_reply)
            if result == sdk.COMM_SUCCESS:
                return data, result, error
            self._count(result)
        return [], result, 0

    def ping(self, dxl_id: int) -> tuple[int, int]:
        """(model number, SDK result) of a PING, with bounded retries."""
        data, result, _ = self._request(dxl_id, sdk.INST_PING, [], 3)
        return (data[0] | data[1] << 8 if result == sdk.COMM_SUCCESS else 0), result

    # --- set-up -------------------------------------------------------------------------------
    def open(self) -> BusResult:
        """Open the port, PING every servo and check its model number."""
        try:
            if not self.port.openPort():
                return BusResult(False, f'cannot open {self.port_name}')
            if not self.port.setBaudRate(self.baud_rate):
                return BusResult(False, f'baud rate {self.baud_rate} not supported by the SDK')
        except Exception as exc:  # pyserial raises SerialException (an OSError) or ValueError
            return BusResult(False, f'cannot open {self.port_name}: {exc}')
        self.is_open = True
        for s in self.servos:
            number, result = self.ping(s.servo_id)
            if result != sdk.COMM_SUCCESS:
                return BusResult(False, f'servo {s.servo_id} ({s.name}) does not answer PING on '
                                        f'{self.port_name}: {self.ph.getTxRxResult(result)}')
            if number != self.model_number:
                return BusResult(False, f'servo {s.servo_id} ({s.name}) is model number {number}, '
                                        f'expected {self.model_number} ({self.model})')
        return BusResult(True)

    def _write(self, dxl_id: int, name: str, value: int) -> BusResult:
        it = ct.item(name)
        value = ct.to_unsigned(int(value), it.size)
        _, result, error = self._request(
            dxl_id, sdk.INST_WRITE, [it.address & 0xFF, it.address >> 8]
            + list(value.to_bytes(it.size, 'little')), 0)
        if result != sdk.COMM_SUCCESS:
            return BusResult(False, f'servo {dxl_id}: writing {name} = {value}: '
                                    f'{self.ph.getTxRxResult(result)}')
        if error & 0x7F:
            return BusResult(False, f'servo {dxl_id}: writing {name} = {value}: '
                                    f'{self.ph.getRxPacketError(error)}')
        return BusResult(True)

    def read_item(self, dxl_id: int, name: str) -> tuple[int | None, str]:
        """(value, '') of one control table item, or (None, why)."""
        it = ct.item(name)
        data, result, error = self._request(
            dxl_id, sdk.INST_READ, [it.address & 0xFF, it.address >> 8, it.size, 0], it.size)
        if result != sdk.COMM_SUCCESS:
            return None, f'servo {dxl_id}: reading {name}: {self.ph.getTxRxResult(result)}'
        value = int.from_bytes(bytes(data), 'little')
        return (ct.to_signed(value, it.size) if it.signed else value), ''

    def reboot(self, dxl_id: int) -> BusResult:
        """REBOOT one servo (clears a hardware error; RAM back to defaults: torque off)."""
        _, result, error = self._request(dxl_id, sdk.INST_REBOOT, [], 0)
        if result != sdk.COMM_SUCCESS:
            return BusResult(False, f'servo {dxl_id}: reboot: {self.ph.getTxRxResult(result)}')
        return BusResult(True)

    def ensure_status_return_level(self) -> BusResult:
        """Make every servo answer every instruction (Status Return Level 2), checked.

        A servo at level 1 answers only PING and READ, at level 0 only PING: the driver would
        take its silence after a WRITE for a lost servo. Level 2 is written with an instruction
        that expects no reply (the servo may not send one) and read back.
        """
        it = ct.item('status_return_level')
        for s in self.servos:
            level, why = self.read_item(s.servo_id, 'status_return_level')
            if level == ct.STATUS_RETURN_ALL:
                continue
            if level is None:
                # level 0 does not answer READ either: does it answer PING?
                _, result = self.ping(s.servo_id)
                if result != sdk.COMM_SUCCESS:
                    return BusResult(False, why)
            for _ in range(self.retries + 1):
                self.ph.write1ByteTxOnly(self.port, s.servo_id, it.address, ct.STATUS_RETURN_ALL)
                # a servo at level 2 by now answers after all: let that reply come and go
                time.sleep(self.port.reply_timeout_s())
                self.port.clearPort()
                level, why = self.read_item(s.servo_id, 'status_return_level')
                if level == ct.STATUS_RETURN_ALL:
                    break
            if level != ct.STATUS_RETURN_ALL:
                return BusResult(False, f'servo {s.servo_id}: Status Return Level stays {level} '
                                        f'after writing {ct.STATUS_RETURN_ALL} ({why})')
            self.status_level_fixes += 1
        return BusResult(True)

    def clear_bus_watchdog(self) -> tuple[BusResult, list[int]]:
        """Clear a tripped Bus Watchdog on every servo: (result, ids that had tripped).

        A tripped servo (Bus Watchdog reads -1) has stopped and refuses Goal Position; the
        XM430 e-manual's clearing sequence is to write 0 to Bus Watchdog (98).
        """
        tripped = []
        for s in self.servos:
            value, why = self.read_item(s.servo_id, 'bus_watchdog')
            if value is None:
                return BusResult(False, why), tripped
            if value == ct.BUS_WATCHDOG_TRIPPED:
                tripped.append(s.servo_id)
                res = self._write(s.servo_id, 'bus_watchdog', 0)
                if not res.ok:
                    return res, tripped
                self.watchdog_clears += 1
        return BusResult(True), tripped

    def configure(self, profile_velocity: list[float], profile_acceleration: list[float],
                  return_delay_time: int = 0, bus_watchdog_s: float = 0.0) -> BusResult:
        """Torque off, then position mode, return delay, position limits and profiles.

        :param profile_velocity: [rad/s] per joint: the servo's own speed cap
        :param profile_acceleration: [rad/s^2] per joint
        :param return_delay_time: [2 us units] reply delay (0 on a dedicated bus)
        :param bus_watchdog_s: [s] servo-side watchdog written when torque comes on (0 = off)
        """
        res = self.set_torque(False)
        if not res.ok:
            return res
        res = self.ensure_status_return_level()
        if not res.ok:
            return res
        self._bus_watchdog_units = int(math.ceil(bus_watchdog_s / ct.BUS_WATCHDOG_UNIT_S)) \
            if bus_watchdog_s > 0 else 0
        for s, v, a in zip(self.servos, profile_velocity, profile_acceleration):
            lo, hi = s.tick_limits()
            for name, value in (('operating_mode', ct.MODE_POSITION),
                                ('return_delay_time', return_delay_time),
                                ('min_position_limit', lo), ('max_position_limit', hi),
                                ('bus_watchdog', 0),
                                ('profile_acceleration', ct.acceleration_to_units(a)),
                                ('profile_velocity', ct.velocity_to_units(v))):
                res = self._write(s.servo_id, name, value)
                if not res.ok:
                    return res
        return BusResult(True)

    def set_torque(self, on: bool) -> BusResult:
        """Torque on or off on every servo.

        Off is one SYNC_WRITE (no status packets to wait for), so it reaches every servo that
        still listens even when one is silent. On (called at every plan start, also when torque
        is on already: a servo may have been reset since) first makes Status Return Level 2 and
        clears a tripped Bus Watchdog, then holds the present position, then torque and Bus
        Watchdog are written servo by servo and checked. tripped_ids: the servos whose
        watchdog had tripped.
        """
        if not on:
            self._torque.clearParam()
            for dxl_id in self.ids:
                self._torque.addParam(dxl_id, [0])
            result = self._torque.txPacket()
            if result != sdk.COMM_SUCCESS:
                return BusResult(False, f'torque off: {self.ph.getTxRxResult(result)}')
            return BusResult(True)
        res = self.ensure_status_return_level()
        if not res.ok:
            return BusResult(False, f'torque on refused: {res.reason}')
        res, self.tripped_ids = self.clear_bus_watchdog()
        if not res.ok:
            return BusResult(False, f'torque on refused: {res.reason}')
        reading = self.read_state()
        if not reading.ok:
            return BusResult(False, f'torque on refused: {reading.reason}')
        res = self.write_goals(reading.positions)   # hold where it is: no jump
        if not res.ok:
            return res
        for dxl_id in self.ids:
            res = self._write(dxl_id, 'torque_enable', 1)
            if not res.ok:
                return res
            if self._bus_watchdog_units:
                res = self._write(dxl_id, 'bus_watchdog', self._bus_watchdog_units)
                if not res.ok:
                    return res
                value, why = self.read_item(dxl_id, 'bus_watchdog')
                if value != self._bus_watchdog_units:
                    return BusResult(False, f'servo {dxl_id}: Bus Watchdog reads {value} after '
                                            f'writing {self._bus_watchdog_units} {why}'.strip())
        return BusResult(True)

    # --- the control loop's exchanges ---------------------------------------------------------
    def goal_ticks(self, q: np.ndarray) -> list[int]:
        """Goal position [ticks] per servo for joint angles q [rad], inside the tick limits."""
        out = []
        for s, qi in zip(self.servos, q):
            lo, hi = s.tick_limits()
            out.append(min(hi, max(lo, s.to_ticks(float(qi)))))
        return out

    def write_goals(self, q: np.ndarray) -> BusResult:
        """SYNC_WRITE goal positions for joint angles q [rad] (no status packets)."""
        self._goal.clearParam()
        for s, ticks in zip(self.servos, self.goal_ticks(q)):
            self._goal.addParam(s.servo_id, list(ct.to_unsigned(ticks, 4).to_bytes(4, 'little')))
        result = self._goal.txPacket()
        if result != sdk.COMM_SUCCESS:
            return BusResult(False, f'goal sync write: {self.ph.getTxRxResult(result)}')
        return BusResult(True)

    def _decode(self, raw: dict[int, list[int]], errors: dict[int, int],
                attempts: int, stamp: float) -> BusReading:
        n = len(self.servos)
        pos, vel, cur = np.empty(n), np.empty(n), np.empty(n)
        hw = {}
        for k, s in enumerate(self.servos):
            data = bytes(raw[s.servo_id])
            current = ct.to_signed(int.from_bytes(data[0:2], 'little'), 2)
            velocity = ct.to_signed(int.from_bytes(data[2:6], 'little'), 4)
            position = ct.to_signed(int.from_bytes(data[6:10], 'little'), 4)
            pos[k] = s.to_rad(position)
            vel[k] = s.direction * ct.units_to_velocity(velocity)
            cur[k] = s.direction * current * ct.CURRENT_UNIT_A
            if errors[s.servo_id] & 0x80:
                value, why = self.read_item(s.servo_id, 'hardware_error_status')
                hw[s.servo_id] = value if value is not None else 0xFF
        reason = '; '.join(f'servo {i}: hardware error {ct.hardware_error_text(v)}'
                           for i, v in hw.items())
        return BusReading(not hw, pos, vel, cur, hw, [], reason, attempts, stamp)

    def _failed(self, failed: list[int], why: str, attempts: int, stamp: float,
                silent: bool = False) -> BusReading:
        nan = np.full(len(self.servos), np.nan)
        return BusReading(False, nan, nan.copy(), nan.copy(), {}, failed,
                          f'{why} (after {attempts} sync read{"s" if attempts > 1 else ""} '
                          f'in {(time.monotonic() - stamp) * 1000:.0f} ms)',
                          attempts, stamp, silent)

    def read_state(self) -> BusReading:
        """SYNC_READ present current, velocity and position of every servo.

        Retries up to ``retries`` times when a status packet is missing or corrupt; a hardware
        alert is not retried (the servo has stopped itself), nor an attempt that no servo
        answered at all (the reading is then ``silent``: see BusReading).
        """
        stamp = time.monotonic()
        why, failed = '', []
        for attempt in range(1, self.retries + 2):
            result = self._read.txPacket()
            if result != sdk.COMM_SUCCESS:
                why, failed = f'sync read: {self.ph.getTxRxResult(result)}', list(self.ids)
                continue
            raw, errors, failed, why = {}, {}, [], ''
            received = self.port.received
            for dxl_id in self.ids:
                data, result, error = self.ph.readRx(self.port, dxl_id, ct.STATE_BLOCK_SIZE)
                if result == sdk.COMM_SUCCESS and len(data) != ct.STATE_BLOCK_SIZE:
                    result = sdk.COMM_RX_CORRUPT   # a late status packet of another exchange
                if result != sdk.COMM_SUCCESS:
                    failed.append(dxl_id)
                    self._count(result)
                    why = why or f'servo {dxl_id}: {self.ph.getTxRxResult(result)}'
                    continue
                raw[dxl_id], errors[dxl_id] = data, error
            if not failed:
                return self._decode(raw, errors, attempt, stamp)
            if self.port.received == received:
                return self._failed(failed, f'no servo answered ({why})', attempt, stamp,
                                    silent=True)
            if attempt <= self.retries:
                self.retried += 1
        return self._failed(failed, why, self.retries + 1, stamp)

    def read_state_naive(self) -> BusReading:
        """The baseline: one READ instruction per servo (what a first driver often does)."""
        stamp = time.monotonic()
        raw, errors = {}, {}
        for dxl_id in self.ids:
            data, result, error = self.ph.readTxRx(self.port, dxl_id, ct.STATE_BLOCK_ADDRESS,
                                                   ct.STATE_BLOCK_SIZE)
            if result != sdk.COMM_SUCCESS:
                return self._failed([dxl_id], f'servo {dxl_id}: '
                                              f'{self.ph.getTxRxResult(result)}', 1, stamp)
            raw[dxl_id], errors[dxl_id] = data, error
        return self._decode(raw, errors, 1, stamp)

    def write_goals_naive(self, q: np.ndarray) -> BusResult:
        """The baseline: one WRITE (with its status packet) per servo."""
        for s, ticks in zip(self.servos, self.goal_ticks(q)):
            res = self._write(s.servo_id, 'goal_position', ticks)
            if not res.ok:
                return res
        return BusResult(True)

    def diagnose(self) -> str:
        """PING each servo; name the ones that do not answer (after a failed sync read)."""
        silent = []
        for s in self.servos:
            _, result = self.ping(s.servo_id)
            if result != sdk.COMM_SUCCESS:
                silent.append(f'{s.servo_id} ({s.name}: {self.ph.getTxRxResult(result)})')
        return ('servo ' + ', '.join(silent) + ' not answering') if silent else \
            'every servo answers PING'

    def close(self) -> None:
        if self.is_open:
            self.port.closePort()
            self.is_open = False
