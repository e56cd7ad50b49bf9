"""The bus loop: a thread that runs the plan Executor at the control rate. Pure (no rclpy).

In the stack it runs inside the driver's bus process (bus_process.py), not in the node. Each
period: sync-read the servos; on a failed read or a hardware error while a plan runs, arc off at
once; step the Executor; switch the torch (arc first); then torque and sync-write the goal.

A read that no servo answered at all (BusReading.silent) is not a fault at once. On a loaded
host the kernel worker that carries a serial port's received bytes (a pty's both ways, a USB
adapter's replies) can wait tens of ms for a CPU, so a healthy bus goes quiet now and then:
measured 52-65 ms beside two busy loops on 2 cores. The loop then holds (nothing written, the
servos keep their last goal, the plan's clock stops) and reads again next period, for up to
watchdog_timeout since the last answered read was sent. That is also the servos' own Bus
Watchdog, so they cannot have stopped themselves meanwhile; beyond it, or when one servo is
silent while the others answer, it is a fault as before.
Callers on other threads (the bus process's pipe thread) only latch requests (plan, start,
e-stop) and read snapshots. An e-stop also opens the trigger relay directly from the caller's
thread, before the loop even sees it.
"""

from __future__ import annotations

import collections
import dataclasses
import threading
import time
import traceback
from typing import Callable

import numpy as np
from weld_node import realtime

from weld_driver import plan_executor as ex
from weld_driver.plan_executor import Command, Executor
from weld_driver.servo_bus import BusReading, ServoBus
from weld_driver.torch import FAULT, IDLE, Torch, TorchSnapshot


@dataclasses.dataclass
class LoopSnapshot:
    """The latest period: measured state, the command, the torch, loop timing."""

    stamp: float                     # [s] time.monotonic() of the read
    reading: BusReading | None       # the last sync read (may be not ok)
    command: Command | None
    torch: TorchSnapshot
    torque_on: bool
    loop_hz: float                   # [Hz] mean over the recent periods
    jitter_p99_ms: float             # [ms] 99th percentile |period - nominal|
    periods: int
    crc_failures: int
    timeouts: int
    plan_stamp: tuple[int, int]


def raise_thread_priority(realtime_wanted: bool, nice: int) -> str:
    """Give the calling thread real-time round-robin priority realtime.LEVEL_CONTROL (realtime),
    else the nice value; best effort (needs CAP_SYS_NICE). A control loop outranks the ROS
    executor and other work on the host: it sleeps most of each period, so it costs them little.
    Returns what it got."""
    return realtime.raise_priority(realtime_wanted, nice=nice)[0]


class ControlLoop:
    """Runs bus, executor and torch at rate_hz in its own thread.

    :param bus: an open, configured ServoBus
    :param torch: the Torch
    :param executor: the Executor (its params say hold_on_fault and watchdog_timeout)
    :param rate_hz: [Hz] control rate
    :param log: called with (level, text) for events worth a log line
    """

    def __init__(self, bus: ServoBus, torch: Torch, executor: Executor, rate_hz: float = 200.0,
                 log: Callable[[str, str], None] | None = None,
                 clock: Callable[[], float] = time.monotonic):
        if rate_hz <= 0:
            raise ValueError(f'rate_hz = {rate_hz}: must be positive')
        self.bus, self.torch, self.executor = bus, torch, executor
        self.period = 1.0 / rate_hz
        self.log = log or (lambda level, text: None)
        self.clock = clock
        self.torque_on = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._snapshot: LoopSnapshot | None = None
        self._starts: collections.deque[float] = collections.deque(maxlen=1000)
        self.heartbeat = clock()
        self._last_fault = ''
        self._plan_stamp = (0, 0)
        self.supervisor_fault = ''
        self.idle_stalls = 0          # stalls seen while idle (no fault: nothing to stop)
        self._idle_stall = False
        self._heard = clock()         # [s] when the last read that a servo answered was sent
        self.silent_periods = 0       # periods held because no servo answered
        self.longest_silence = 0.0    # [s] the longest such silence that ended well
        self._holding = False         # the last period was held on a silent bus
        self.nice = -10
        # not real-time: dynamixel_sdk spins on the port while it waits for a reply, and a
        # spinning real-time thread starves the process that should answer (tried: worse)
        self.realtime = False
        self.priority = 'normal'
        self.raise_priority = True     # False: the caller has set the process's priority

    # --- requests from other threads ----------------------------------------------------------
    def estop(self, active: bool) -> None:
        """Latch or clear the e-stop. True opens the trigger relay here and now."""
        if active:
            self.torch.fault('e-stop: /weld/estop is true')
        if self.executor.set_estop(active):
            self.log('warn' if active else 'info',
                     'e-stop latched: arc off, motion held' if active else 'e-stop cleared')

    def supervise(self) -> str:
        """Called from another thread (a ROS timer): the watchdog on the loop itself.

        When no period has completed within watchdog_timeout, the arc goes off from this thread
        and the executor aborts. Returns the fault text, or ''.
        """
        timeout = self.executor.params.watchdog_timeout
        late = self.clock() - self.heartbeat
        if self._thread is not None and late > timeout:
            why = (f'watchdog: control loop stalled for {late * 1000:.0f} ms '
                   f'(limit {timeout * 1000:.0f} ms)')
            torch = self.torch.snapshot()
            if self.executor.busy or torch.arc_on or torch.gas_on:
                self.torch.fault(why)
                self.executor.abort(why)
                if not self.supervisor_fault:
                    self.log('error', why)
                self.supervisor_fault = why
                return why
            # idle after DONE (or before any plan): nothing to stop, so no FAULT is latched
            if not self._idle_stall:
                self.idle_stalls += 1
            self._idle_stall = True
            return ''
        self.supervisor_fault = ''
        self._idle_stall = False
        return ''

    def snapshot(self) -> LoopSnapshot | None:
        """The latest period, with loop rate and jitter over the recent periods."""
        with self._lock:
            snap = self._snapshot
            starts = np.array(self._starts)
        if snap is None or len(starts) < 3:
            return snap
        periods = np.diff(starts)
        return dataclasses.replace(
            snap, loop_hz=1.0 / float(np.mean(periods)),
            jitter_p99_ms=float(np.percentile(np.abs(periods - self.period), 99)) * 1000.0,
            periods=len(starts))

    # --- the loop -----------------------------------------------------------------------------
    def start(self) -> None:
        self.heartbeat = self.clock()
        self._thread = threading.Thread(target=self._run, name='weld_driver_bus', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        if self.raise_priority:
            self.priority = raise_thread_priority(self.realtime, self.nice)
        next_t = self.clock()
        last_error = ''
        while not self._stop.is_set():
            start = self.clock()
            with self._lock:
                self._starts.append(start)
            try:
                self.cycle(start)
            except Exception as exc:  # the loop must survive and fail safe
                why = f'control loop error: {exc!r}'
                self.torch.fault(why)
                self.executor.abort(why)
                if why != last_error:            # once per distinct error, not per period
                    self.log('error', why + '\n' + traceback.format_exc())
                last_error = why
            else:
                last_error = ''
            self.heartbeat = self.clock()
            next_t += self.period
            delay = next_t - self.clock()
            if delay < -self.period:
                next_t = self.clock()    # too late: restart the schedule, do not burst
            elif delay > 0:
                self._stop.wait(delay)

    def cycle(self, now: float) -> Command:
        """One control period (public so tests and benchmarks can step it)."""
        reading = self.bus.read_state()
        bus_fault = '' if reading.ok else reading.reason
        cmd = None
        silence = self.clock() - self._heard
        limit = self.executor.params.watchdog_timeout
        if reading.silent and silence <= limit:
            bus_fault = ''                        # held, or an e-stop / pending fault decides
            cmd = self.executor.hold(now)
            if cmd is not None:
                self.silent_periods += 1
                self._holding = True
        elif reading.silent or (self._holding and silence > limit and self.executor.busy):
            # the whole bus quiet for longer than the servos' Bus Watchdog: they may have
            # stopped themselves, and a healthy host would have answered by now
            bus_fault = (f'no servo answered for {silence * 1000:.0f} ms (limit '
                         f'watchdog_timeout {limit * 1000:.0f} ms): {reading.reason or "ok"}')
        if not reading.silent:
            if self._holding and not bus_fault:
                self.longest_silence = max(self.longest_silence, silence)
                self.log('warn', f'the bus was silent for {silence * 1000:.0f} ms (no servo '
                                 'answered: a busy host); held, then went on')
            self._heard, self._holding = reading.stamp, False
        if bus_fault and (self.executor.busy or self.torch.snapshot().state != IDLE):
            self.torch.fault(bus_fault)           # arc off before anything else
        if cmd is None:
            measured = reading.positions if np.all(np.isfinite(reading.positions)) else None
            cmd = self.executor.step(now, measured, bus_fault)
        if cmd.fault:
            self.torch.fault(cmd.fault)
        else:
            if cmd.state not in (ex.ABORTED, ex.ESTOP):
                self.torch.reset()
            if self.torch.update(now, cmd.want_gas, cmd.want_arc) == FAULT \
                    and cmd.state == ex.EXECUTING:
                # the relay board failed: the arc is off (or unknown); do not go on welding air
                self.executor.abort(f'torch fault: {self.torch.snapshot().fault}')
        if cmd.fault and not self._last_fault:
            self.log('error', f'fault: {cmd.fault}; arc off, '
                              f'{"holding position" if cmd.torque is None else "torque off"}')
            if not reading.ok and reading.failed_ids:
                self.log('error', f'bus diagnosis: {self.bus.diagnose()}')
        self._last_fault = cmd.fault
        if cmd.torque is True:
            # every plan start, also with torque on already: a servo may have been reset (torque
            # off) or its Bus Watchdog may have tripped while idle; set_torque checks both
            res = self.bus.set_torque(True)
            self.torque_on = res.ok
            if not res.ok:
                self.executor.abort(f'torque on failed: {res.reason}')
            elif self.bus.tripped_ids:
                self.log('warn', f'Bus Watchdog had tripped on servo '
                                 f'{", ".join(map(str, self.bus.tripped_ids))} while idle; '
                                 'cleared before the plan')
        elif cmd.torque is False and self.torque_on:
            self.bus.set_torque(False)
            self.torque_on = False
        if cmd.goal is not None and self.torque_on:
            self.bus.write_goals(cmd.goal)
        plan = self.executor.plan          # read once: a callback may clear it meanwhile
        if plan is not None:
            self._plan_stamp = plan.stamp
        self._publish(now, reading, cmd)
        return cmd

    def _publish(self, now: float, reading: BusReading, cmd: Command) -> None:
        # timing statistics are computed by the reader (snapshot()), not every period
        snap = LoopSnapshot(now, reading, cmd, self.torch.snapshot(), self.torque_on, 0.0, 0.0,
                            0, self.bus.crc_failures, self.bus.timeouts, self._plan_stamp)
        with self._lock:
            self._snapshot = snap

    def period_starts(self) -> np.ndarray:
        """[s] start times of the last (up to 1000) periods."""
        with self._lock:
            return np.array(self._starts)

    def stop(self, torque_off: bool = True) -> str:
        """Shutdown: arc off first (trigger, then gas), stop the thread, then torque off or
        hold the last goal (the servos keep their goal while powered). Returns '' or why the
        torque off did not reach the servos (the bus is gone: the arc is off all the same)."""
        self.torch.off()
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if not (torque_off and self.bus.is_open):
            return ''
        try:
            res = self.bus.set_torque(False)
        except Exception as exc:  # the port itself failed (an adapter unplugged, a pty gone)
            return f'{type(exc).__name__}: {exc}'
        self.torque_on = False
        return '' if res.ok else res.reason

    @property
    def torch_in_fault(self) -> bool:
        return self.torch.snapshot().state == FAULT
