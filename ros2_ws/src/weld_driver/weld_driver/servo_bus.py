"""The driver's servo bus: the arm's Dynamixel X-series servos through ROBOTIS dynamixel_sdk.

Radians at the interface, ticks inside:
``ticks = zero_offset_ticks + direction * q / rad_per_tick``
with the per-joint values of the arm file (weld_kinematics.arm_model). Every exchange is
dynamixel_sdk Protocol 2.0 (PortHandler, PacketHandler(2.0), GroupSyncWrite, GroupSyncRead).
Communication problems are returned as values (BusResult, BusReading), never raised, so the
control loop can turn the arc off first and decide afterwards.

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

import dataclasses
import math
import time

import dynamixel_sdk as sdk
import numpy as np

from weld_driver import control_table as ct
from weld_driver.errors import BusError


@dataclasses.dataclass(frozen=True)
class JointServo:
    """The servo of one joint and its tick <-> radian mapping."""

    name: str
    dxl_id: int
    zero_offset_ticks: int     # [ticks] reading at q = 0
    direction: int             # +1 or -1
    ticks_per_revolution: int
    min_position: float        # [rad]
    max_position: float        # [rad]

    @property
    def rad_per_tick(self) -> float:
        return 2.0 * math.pi / self.ticks_per_revolution

    def to_ticks(self, q: float) -> int:
        """Goal position [ticks] for a joint angle q [rad]."""
        return int(round(self.zero_offset_ticks + self.direction * q / self.rad_per_tick))

    def to_rad(self, ticks: int) -> float:
        """Joint angle [rad] for a present position [ticks]."""
        return (ticks - self.zero_offset_ticks) * self.direction * self.rad_per_tick

    def tick_limits(self) -> tuple[int, int]:
        """(min, max) position limit [ticks] matching the joint limits, clipped to one turn."""
        a, b = self.to_ticks(self.min_position), self.to_ticks(self.max_position)
        lo, hi = min(a, b), max(a, b)
        return max(0, lo), min(self.ticks_per_revolution - 1, hi)


def joint_servos(arm) -> list[JointServo]:
    """The JointServo of each joint of a weld_kinematics ArmModel, in joint order."""
    return [JointServo(j.name, j.servo_id, j.zero_offset_ticks, j.direction,
                       arm.ticks_per_revolution, j.min_position, j.max_position)
            for j in arm.joints]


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


class LatencyPortHandler(sdk.PortHandler):
    """dynamixel_sdk's PortHandler with the USB latency timer as a per-port value [ms].

    The SDK keeps it in the module constant port_handler.LATENCY_TIMER (16 ms) and tells users
    to edit it; an instance attribute lets each bus use the value its adapter is set to.
    """

    def __init__(self, port_name: str, latency_timer_ms: float):
        super().__init__(port_name)
        self.latency_timer_ms = float(latency_timer_ms)

    def setPacketTimeout(self, packet_length):  # noqa: N802 (SDK name)
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (self.tx_time_per_byte * packet_length
                               + self.latency_timer_ms * 2.0 + 2.0)


class ServoBus:
    """The arm's servos on one Protocol 2.0 bus.

    :param servos: one JointServo per joint (see joint_servos(arm))
    :param port: serial device, e.g. /dev/ttyUSB0 (or the software bus's pty link)
    :param baud_rate: [bit/s], e.g. 1000000
    :param model: servo model expected on every id (checked by PING)
    :param latency_timer_ms: [ms] the adapter's USB latency timer
    :param retries: extra sync-read attempts after a missing or corrupt reply (bounded retry)
    """

    def __init__(self, servos: list[JointServo], port: str, baud_rate: int = 1_000_000,
                 model: str = 'XM430-W350', latency_timer_ms: float = 4.0, retries: int = 1):
        if not servos:
            raise BusError('no servos given')
        if retries < 0:
            raise BusError(f'retries = {retries}: must be >= 0')
        self.servos = list(servos)
        self.ids = [s.dxl_id for s in servos]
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
            self._read.addParam(s.dxl_id)
        self.is_open = False
        self.crc_failures = 0        # corrupt status packets seen, for diagnostics
        self.timeouts = 0            # missing status packets seen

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
            for _ in range(self.retries + 1):          # bounded retry, as for sync reads
                number, result, error = self.ph.ping(self.port, s.dxl_id)
                if result == sdk.COMM_SUCCESS:
                    break
            if result != sdk.COMM_SUCCESS:
                return BusResult(False, f'servo {s.dxl_id} ({s.name}) does not answer PING on '
                                        f'{self.port_name}: {self.ph.getTxRxResult(result)}')
            if number != self.model_number:
                return BusResult(False, f'servo {s.dxl_id} ({s.name}) is model number {number}, '
                                        f'expected {self.model_number} ({self.model})')
        return BusResult(True)

    def _write(self, dxl_id: int, name: str, value: int) -> BusResult:
        it = ct.item(name)
        value = ct.to_unsigned(int(value), it.size)
        fn = {1: self.ph.write1ByteTxRx, 2: self.ph.write2ByteTxRx,
              4: self.ph.write4ByteTxRx}[it.size]
        result, error = fn(self.port, dxl_id, it.address, value)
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
        fn = {1: self.ph.read1ByteTxRx, 2: self.ph.read2ByteTxRx,
              4: self.ph.read4ByteTxRx}[it.size]
        value, result, error = fn(self.port, dxl_id, it.address)
        if result != sdk.COMM_SUCCESS:
            return None, f'servo {dxl_id}: reading {name}: {self.ph.getTxRxResult(result)}'
        return (ct.to_signed(value, it.size) if it.signed else value), ''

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
                res = self._write(s.dxl_id, name, value)
                if not res.ok:
                    return res
        return BusResult(True)

    def set_torque(self, on: bool) -> BusResult:
        """Torque on or off on every servo.

        Off is one SYNC_WRITE (no status packets to wait for), so it reaches every servo that
        still listens even when one is silent. On is written servo by servo and checked.
        """
        if not on:
            self._torque.clearParam()
            for dxl_id in self.ids:
                self._torque.addParam(dxl_id, [0])
            result = self._torque.txPacket()
            if result != sdk.COMM_SUCCESS:
                return BusResult(False, f'torque off: {self.ph.getTxRxResult(result)}')
            return BusResult(True)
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
            if getattr(self, '_bus_watchdog_units', 0):
                res = self._write(dxl_id, 'bus_watchdog', self._bus_watchdog_units)
                if not res.ok:
                    return res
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
            self._goal.addParam(s.dxl_id, list(ct.to_unsigned(ticks, 4).to_bytes(4, 'little')))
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
            data = bytes(raw[s.dxl_id])
            current = ct.to_signed(int.from_bytes(data[0:2], 'little'), 2)
            velocity = ct.to_signed(int.from_bytes(data[2:6], 'little'), 4)
            position = ct.to_signed(int.from_bytes(data[6:10], 'little'), 4)
            pos[k] = s.to_rad(position)
            vel[k] = s.direction * ct.units_to_velocity(velocity)
            cur[k] = s.direction * current * ct.CURRENT_UNIT_A
            if errors[s.dxl_id] & 0x80:
                value, why = self.read_item(s.dxl_id, 'hardware_error_status')
                hw[s.dxl_id] = value if value is not None else 0xFF
        reason = '; '.join(f'servo {i}: hardware error {ct.hardware_error_text(v)}'
                           for i, v in hw.items())
        return BusReading(not hw, pos, vel, cur, hw, [], reason, attempts, stamp)

    def _failed(self, failed: list[int], why: str, attempts: int, stamp: float) -> BusReading:
        nan = np.full(len(self.servos), np.nan)
        return BusReading(False, nan, nan.copy(), nan.copy(), {}, failed,
                          f'{why} (after {attempts} sync read{"s" if attempts > 1 else ""} '
                          f'in {(time.monotonic() - stamp) * 1000:.0f} ms)',
                          attempts, stamp)

    def read_state(self) -> BusReading:
        """SYNC_READ present current, velocity and position of every servo.

        Retries up to ``retries`` times when a status packet is missing or corrupt; a hardware
        alert is not retried (the servo has stopped itself).
        """
        stamp = time.monotonic()
        why, failed = '', []
        for attempt in range(1, self.retries + 2):
            result = self._read.txPacket()
            if result != sdk.COMM_SUCCESS:
                why, failed = f'sync read: {self.ph.getTxRxResult(result)}', list(self.ids)
                continue
            raw, errors, failed, why = {}, {}, [], ''
            for dxl_id in self.ids:
                data, result, error = self.ph.readRx(self.port, dxl_id, ct.STATE_BLOCK_SIZE)
                if result != sdk.COMM_SUCCESS:
                    failed.append(dxl_id)
                    if result == sdk.COMM_RX_CORRUPT:
                        self.crc_failures += 1
                    else:
                        self.timeouts += 1
                    why = why or f'servo {dxl_id}: {self.ph.getTxRxResult(result)}'
                    continue
                raw[dxl_id], errors[dxl_id] = data, error
            if not failed:
                return self._decode(raw, errors, attempt, stamp)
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
            res = self._write(s.dxl_id, 'goal_position', ticks)
            if not res.ok:
                return res
        return BusResult(True)

    def diagnose(self) -> str:
        """PING each servo; name the ones that do not answer (after a failed sync read)."""
        silent = []
        for s in self.servos:
            _, result, _ = self.ph.ping(self.port, s.dxl_id)
            if result != sdk.COMM_SUCCESS:
                silent.append(f'{s.dxl_id} ({s.name}: {self.ph.getTxRxResult(result)})')
        return ('servo ' + ', '.join(silent) + ' not answering') if silent else \
            'every servo answers PING'

    def close(self) -> None:
        if self.is_open:
            self.port.closePort()
            self.is_open = False
