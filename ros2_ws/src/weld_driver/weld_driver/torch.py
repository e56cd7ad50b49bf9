"""The MIG torch: a state machine over a USB-serial relay board. Pure Python (no rclpy).

States: IDLE -> PREFLOW (gas on) -> ARC_ON (trigger closed) -> POSTFLOW (trigger open, gas on)
-> IDLE, and FAULT (trigger open at once; gas closes after the postflow time; needs reset()).
The arc is never lit before preflow_time of gas, and every path that ends an arc opens the
trigger relay before anything else.

Hardware: a CH340 "LCUS" USB relay module (LCUS-1 / LCUS-2 family, sold under many names), at
9600 baud 8N1. Each command is 4 bytes ``A0 <relay> <state> <checksum>`` with relay 1..n,
state 1 = closed (on) / 0 = open (off), checksum = (0xA0 + relay + state) & 0xFF, e.g.
``A0 01 01 A2`` closes relay 1 and ``A0 01 00 A1`` opens it. The board sends nothing back.

Wiring (see the package README): relay 1 (normally open contact) in parallel with the gun
switch on the welder's torch-trigger line; relay 2 (normally open) in series with the 24 V
supply of a separate shielding-gas solenoid. With no separate solenoid (the welder opens its own
gas valve on trigger) leave relay 2 unconnected: preflow then only delays the strike.
Wire feed speed and voltage are set on the welder's front panel; the set-points here are what
the plan asked for and are reported in weld_msgs/TorchState.

Backends: ``RelayBackend(port)`` writes those bytes to a serial port (relay_guard's pty in the
stack, which owns the real board or welder_sim's pty) and re-sends a closed relay's command
every RELAY_REFRESH_PERIOD so that the guard can tell a live driver from a dead one;
``SimRelayBackend()`` decodes the same bytes in memory. Both run through the same Torch, so
timing and interlocks are identical.
"""

from __future__ import annotations

import dataclasses
import threading
import time

from weld_msgs.set_points import set_point_problem
from weld_node import realtime

from weld_driver.errors import TorchError

IDLE, PREFLOW, ARC_ON, POSTFLOW, FAULT = 'IDLE', 'PREFLOW', 'ARC_ON', 'POSTFLOW', 'FAULT'
STATES = (IDLE, PREFLOW, ARC_ON, POSTFLOW, FAULT)

TRIGGER_RELAY = 1
GAS_RELAY = 2
RELAY_BAUD = 9600
RELAY_REFRESH_PERIOD = 0.02    # [s] a closed relay's command is re-sent this often
# [s] relay_guard opens every relay after this long unrefreshed. A shared VM takes a busy vCPU
# away for 100 ms at a time (steal time: measured 0.55 times a second per busy vCPU, each
# 100-101 ms, by a real-time thread that sleeps 1 ms; none on an idle host), and the thread
# that was on it stops that long: with 80 ms the guard opened a healthy weld's arc. 150 ms
# rides through one such stop with the refresh period to spare; a stalled driver still loses
# its arc within 170 ms
RELAY_REFRESH_TIMEOUT = 0.15


def relay_command(relay: int, on: bool) -> bytes:
    """The 4-byte LCUS command that closes (on) or opens relay 1..8."""
    if not 1 <= relay <= 8:
        raise TorchError(f'relay {relay}: the board has relays 1..8')
    state = 1 if on else 0
    return bytes([0xA0, relay, state, (0xA0 + relay + state) & 0xFF])


class RelayDecoder:
    """Decodes LCUS relay commands from a byte stream (resynchronises on 0xA0)."""

    def __init__(self):
        self._buf = bytearray()
        self.bad = 0

    def feed(self, data: bytes) -> list[tuple[int, bool]]:
        """Append bytes; return each complete, valid (relay, on) command."""
        self._buf.extend(data)
        out = []
        while len(self._buf) >= 4:
            if self._buf[0] != 0xA0:
                del self._buf[0]
                self.bad += 1
                continue
            relay, state, checksum = self._buf[1], self._buf[2], self._buf[3]
            if state in (0, 1) and 1 <= relay <= 8 and checksum == (0xA0 + relay + state) & 0xFF:
                out.append((relay, bool(state)))
                del self._buf[:4]
            else:
                del self._buf[0]
                self.bad += 1
        return out


class RelayBackend:
    """A relay board on a serial port (a real board, relay_guard's pty, or welder_sim's pty).

    While the trigger or the gas relay is closed, a thread of its own re-sends the command of
    a closed relay every refresh_period [s] (one relay per period, in turn): relay_guard opens
    every relay when it hears nothing for its timeout, so a driver that dies or stalls cannot
    leave the arc burning. One 4-byte command takes 4.2 ms at 9600 baud, so on a board wired
    straight to this port the refresh uses 21 % of the line and a command waits at most one
    refresh behind it; through relay_guard the refresh stays on the pty (the guard forwards
    only changes to the board).

    When the thread itself finds it has not written for refresh_timeout [s] (this process was
    kept off the CPU), the guard will have opened the relays: it does not close the trigger
    again, and fault() returns the reason once, which Torch.update turns into a FAULT.
    """

    def __init__(self, port: str, baud_rate: int = RELAY_BAUD,
                 refresh_period: float = RELAY_REFRESH_PERIOD,
                 refresh_timeout: float = RELAY_REFRESH_TIMEOUT):
        import serial
        if not 0.0 < refresh_period < refresh_timeout:
            raise TorchError(f'refresh_period {refresh_period} s: expected 0 < period < '
                             f'refresh_timeout ({refresh_timeout} s)')
        try:
            self._serial = serial.Serial(port, baud_rate, timeout=0, write_timeout=0.05)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise TorchError(f'cannot open relay board on {port}: {exc}') from exc
        self.name = f'relay:{port}'
        self.refresh_period = float(refresh_period)
        self.refresh_timeout = float(refresh_timeout)
        self.refreshes = 0
        self.refresh_priority = ''
        self._lock = threading.Lock()
        self._closed = {TRIGGER_RELAY: False, GAS_RELAY: False}
        self._last_write = time.monotonic()
        self._turn = 0
        self._lost = ''
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._refresh_loop, name='relay_refresh',
                                        daemon=True)
        self._thread.start()

    def _write(self, relay: int, on: bool) -> None:
        import serial
        try:
            self._serial.write(relay_command(relay, on))
            self._serial.flush()
        except (serial.SerialException, OSError) as exc:
            raise TorchError(f'{self.name}: relay {relay} write failed: {exc}') from exc
        self._last_write = time.monotonic()

    def set(self, relay: int, on: bool) -> None:
        """Switch one relay; TorchError when the write fails."""
        with self._lock:
            self._closed[relay] = on
            self._write(relay, on)

    def refresh(self, now: float) -> None:
        """Re-send one closed relay's command (the keep-alive); called every refresh_period."""
        with self._lock:
            closed = [relay for relay, on in self._closed.items() if on]
            if not closed:
                return
            gap = now - self._last_write
            # 2 ms short of the guard's timeout: the guard may have judged a little earlier
            if gap > self.refresh_timeout - 0.002 and not self._lost:
                self._lost = (f'relay refresh late: {gap * 1000:.0f} ms without a command '
                              f'(relay_guard opens every relay after '
                              f'{self.refresh_timeout * 1000:.0f} ms)')
            if self._lost:
                closed = [relay for relay in closed if relay != TRIGGER_RELAY]
                if not closed:
                    return
            relay = closed[self._turn % len(closed)]
            self._turn += 1
            try:
                self._write(relay, True)
                self.refreshes += 1
            except TorchError as exc:
                self._lost = self._lost or str(exc)

    def fault(self) -> str:
        """Why the refresh could not be kept up (once; '' when it was)."""
        with self._lock:
            lost, self._lost = self._lost, ''
            return lost

    def _refresh_loop(self) -> None:
        # A late refresh ends the weld, and on a loaded host a normal thread can wait tens of
        # ms for a CPU. This one sleeps between 4-byte writes, so real-time round-robin
        # priority costs the host nothing; else nice -10; best effort (CAP_SYS_NICE).
        self.refresh_priority = realtime.raise_priority()[0]
        while not self._stop.wait(self.refresh_period):
            self.refresh(time.monotonic())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._serial.close()


class SimRelayBackend:
    """The same relay bytes, decoded in memory: relays[n] and a timed event log."""

    def __init__(self):
        self.name = 'sim'
        self.decoder = RelayDecoder()
        self.relays = {TRIGGER_RELAY: False, GAS_RELAY: False}
        self.events: list[tuple[float, int, bool]] = []   # (time.monotonic() [s], relay, on)

    def set(self, relay: int, on: bool) -> None:
        for r, state in self.decoder.feed(relay_command(relay, on)):
            self.relays[r] = state
            self.events.append((time.monotonic(), r, state))

    def close(self) -> None:
        pass


def check_set_points(wire_feed_speed: float, voltage: float) -> None:
    """TorchError naming the value when wire feed speed [m/s] or voltage [V] is out of range.

    The rule is weld_msgs.set_points, the one the planner applies to every plan.
    """
    problem = set_point_problem(wire_feed_speed, voltage)
    if problem:
        raise TorchError(problem)


@dataclasses.dataclass(frozen=True)
class TorchSnapshot:
    """What the torch is doing, for weld_msgs/TorchState."""

    state: str
    arc_on: bool
    gas_on: bool
    wire_feed_speed: float     # [m/s] 0 unless ARC_ON
    voltage: float             # [V] 0 unless ARC_ON
    backend: str
    fault: str
    changed_at: float          # [s] time.monotonic() of the last state change
    arc_off_at: float          # [s] time.monotonic() the trigger relay was last opened (0: never)


class Torch:
    """The torch state machine. Thread-safe: the control loop and an e-stop callback may call it.

    :param backend: RelayBackend or SimRelayBackend
    :param preflow_time: [s] gas before the arc may strike
    :param postflow_time: [s] gas after the arc ends
    """

    def __init__(self, backend, preflow_time: float = 0.3, postflow_time: float = 0.5):
        if not 0.0 <= preflow_time <= 10.0 or not 0.0 <= postflow_time <= 30.0:
            raise TorchError(f'preflow_time {preflow_time} s / postflow_time {postflow_time} s: '
                             'expected 0..10 s and 0..30 s')
        self.backend = backend
        self.preflow_time = float(preflow_time)
        self.postflow_time = float(postflow_time)
        self._lock = threading.RLock()
        self.state = IDLE
        self.fault_reason = ''
        self._trigger = False
        self._gas = False
        self._since = time.monotonic()
        self._changed = self._since
        self._arc_off_at = 0.0
        self._backend_failed = ''
        self.wire_feed_speed = 0.0
        self.voltage = 0.0
        # fail safe from the first byte: both relays open
        self._switch(TRIGGER_RELAY, False, force=True)
        self._switch(GAS_RELAY, False, force=True)

    def set_points(self, wire_feed_speed: float, voltage: float) -> None:
        """Welding set-points of the next weld: wire feed speed [m/s], voltage [V]."""
        check_set_points(wire_feed_speed, voltage)
        with self._lock:
            self.wire_feed_speed = float(wire_feed_speed)
            self.voltage = float(voltage)

    def _switch(self, relay: int, on: bool, force: bool = False) -> None:
        current = self._trigger if relay == TRIGGER_RELAY else self._gas
        if current == on and not force:
            return
        try:
            self.backend.set(relay, on)
        except TorchError as exc:
            # the relay state is unknown now: say so loudly and stay in FAULT
            self._backend_failed = str(exc)
            self.state, self.fault_reason = FAULT, str(exc)
            self._changed = time.monotonic()
        if relay == TRIGGER_RELAY:
            self._trigger = on
            if not on:
                self._arc_off_at = time.monotonic()
        else:
            self._gas = on

    def _enter(self, state: str, now: float) -> None:
        if self._backend_failed:
            state, self.fault_reason = FAULT, self._backend_failed
        self.state = state
        self._since = now
        self._changed = time.monotonic()

    def update(self, now: float, want_gas: bool, want_arc: bool) -> str:
        """Advance the state machine at time now [s]; return the state.

        want_gas: shielding gas is wanted (the preflow window and the weld); want_arc: the arc
        may be lit now. The arc lights only after preflow_time of gas.
        """
        with self._lock:
            lost = self.backend.fault() if hasattr(self.backend, 'fault') else ''
            if lost:
                self.fault(lost, now)
            if self.state == FAULT:
                if self._gas and now - self._since >= self.postflow_time:
                    self._switch(GAS_RELAY, False)
                return self.state
            if self.state == IDLE and (want_gas or want_arc):
                self._switch(GAS_RELAY, True)
                self._enter(PREFLOW, now)
            if self.state == PREFLOW:
                if not (want_gas or want_arc):
                    self._switch(GAS_RELAY, False)
                    self._enter(IDLE, now)
                elif want_arc and now - self._since >= self.preflow_time:
                    self._switch(TRIGGER_RELAY, True)
                    self._enter(ARC_ON, now)
            elif self.state == ARC_ON and not want_arc:
                self._switch(TRIGGER_RELAY, False)
                self._enter(POSTFLOW, now)
            elif self.state == POSTFLOW and now - self._since >= self.postflow_time:
                self._switch(GAS_RELAY, False)
                self._enter(IDLE, now)
            return self.state

    def fault(self, reason: str, now: float | None = None) -> None:
        """Arc off at once (trigger relay first), enter FAULT; gas closes after postflow."""
        now = time.monotonic() if now is None else now
        with self._lock:
            if self.state == FAULT and not self._trigger:
                return                      # already safe: no relay traffic every period
            self._switch(TRIGGER_RELAY, False, force=True)
            if self.state != FAULT:
                self._enter(FAULT, now)
                self.fault_reason = reason
            if not self._gas:
                self._switch(GAS_RELAY, False, force=True)

    def reset(self, now: float | None = None) -> bool:
        """Leave FAULT for IDLE once the gas has closed; return whether it did."""
        now = time.monotonic() if now is None else now
        with self._lock:
            if self.state != FAULT:
                return True
            if self._gas or self._backend_failed:
                return False
            self.fault_reason = ''
            self._enter(IDLE, now)
            return True

    def off(self) -> None:
        """Shutdown: trigger relay open, then gas relay open, now (no postflow)."""
        with self._lock:
            self._switch(TRIGGER_RELAY, False, force=True)
            self._switch(GAS_RELAY, False, force=True)
            if self.state != FAULT:
                self._enter(IDLE, time.monotonic())

    def snapshot(self) -> TorchSnapshot:
        with self._lock:
            arc = self._trigger
            return TorchSnapshot(self.state, arc, self._gas,
                                 self.wire_feed_speed if arc else 0.0,
                                 self.voltage if arc else 0.0,
                                 self.backend.name, self.fault_reason, self._changed,
                                 self._arc_off_at)

    def close(self) -> None:
        self.off()
        self.backend.close()


def make_backend(kind: str, port: str = ''):
    """'sim' -> SimRelayBackend(); 'relay' -> RelayBackend(port). TorchError otherwise."""
    if kind == 'sim':
        return SimRelayBackend()
    if kind == 'relay':
        if not port:
            raise TorchError("torch_backend 'relay' needs torch_port (e.g. /dev/ttyUSB1)")
        return RelayBackend(port)
    raise TorchError(f"torch_backend {kind!r}: expected 'relay' or 'sim'")
