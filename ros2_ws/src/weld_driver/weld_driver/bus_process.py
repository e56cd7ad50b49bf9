"""The bus process: servo bus, torch, plan executor and control loop, away from the node.

The node's rclpy executor and the 200 Hz bus loop used to share one interpreter lock; on a
loaded host a DDS callback or a Python-side deserialisation could hold it past the 100 ms
watchdog. Here the loop runs in a process of its own, started by the node with
multiprocessing's 'spawn' context (a fresh interpreter, no rclpy in it) and spoken to over a
pipe:

- node -> bus: ``('plan', Plan)`` once per trajectory (numpy arrays), ``('start', n)``,
  ``('estop', bool)``, ``('params', {...})``, ``('heartbeat',)``, ``('stop', torque_off)``,
  and with seam tracking ``('correct', n, CorrectionProfile)`` (a joint offset profile for the
  part of the running plan not yet executed) or ``('end_weld', n, plan_stamp, reason)``;
- bus -> node: ``('state', BusState)`` at the publish rate, ``('log', level, text)``,
  ``('plan', stamp, accepted, text)``, ``('start', n, ok, text)``,
  ``('correct', n, accepted, text, t_accepted_wall)`` (time.time() when the profile was taken,
  or refused), ``('stopped',)``.

The interlocks are the same code as before (plan_executor, control_loop, torch), only in this
process. Once set up, the process asks for real-time priority (SCHED_FIFO
realtime.LEVEL_CONTROL on every thread, else nice -10, else nothing) and says once what it
got. The loss of the node is an e-stop: a closed pipe (the node died) latches it, arc off
first, then hold, and ends the process (relays open, the servos keep their last goal); no
heartbeat for NODE_TIMEOUT_S (the node hangs) aborts a running plan the same way. Pure
Python (no rclpy).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
import threading
import time
import traceback
from typing import Callable

import numpy as np
from weld_node import realtime

from weld_driver import plan_executor as ex
from weld_driver import torch
from weld_driver.control_loop import ControlLoop
from weld_driver.errors import DriverError
from weld_driver.servo_bus import ServoBus, joint_servos

NODE_TIMEOUT_S = 1.0       # [s] no heartbeat from the node this long: e-stop (arc off, hold)
BUS_RETRY_PERIOD_S = 1.0   # [s] between attempts to open and set up the servo bus
STOP_TIMEOUT_S = 5.0       # [s] the node waits this long for the bus process to stop
PLAN_STEP_PERIODS = 3.0    # the plan advances at most this many control periods per period
EXIT_DEADLINE_S = 3.0      # [s] a bus process told to stop has ended by then, or exits anyway


@dataclasses.dataclass
class BusConfig:
    """Everything the bus process needs, in SI units (picklable)."""

    arm_file: str
    port: str
    baud_rate: int
    servo_model: str
    latency_timer_ms: float
    bus_retries: int
    torch_backend: str
    torch_port: str
    control_rate_hz: float
    publish_rate_hz: float
    postflow_time: float
    executor: ex.ExecutorParams
    torque_off_on_shutdown: bool = True
    realtime: bool = True


@dataclasses.dataclass
class BusState:
    """One report of the bus process (published by the node as it was in-process before)."""

    stamp: float                       # [s] time.monotonic() of the report
    bus_ready: bool
    bus_error: str                     # why the bus is not ready ('' when it is)
    reading_ok: bool
    reading_reason: str
    positions: np.ndarray | None       # [rad] measured, None without a valid reading
    velocities: np.ndarray | None      # [rad/s]
    torch_state: torch.TorchSnapshot
    state: str                         # plan_executor state of the last period
    reason: str
    progress: float
    time_from_start: float             # [s]
    following_error: float             # [rad]
    plan_stamp: tuple[int, int]
    executing: bool                    # the executor is EXECUTING now (not only last period)
    estop: bool
    loop_hz: float
    jitter_p99_ms: float
    periods: int
    crc_failures: int
    timeouts: int
    retried: int
    watchdog_clears: int
    status_level_fixes: int
    idle_stalls: int
    torque_on: bool
    priority: str
    pid: int
    corrections: int = 0               # tracking corrections taken for the running plan
    silent_periods: int = 0            # periods held because no servo answered (ControlLoop)
    longest_silence_ms: float = 0.0    # [ms] the longest such silence that ended well
    holding_silent: bool = False       # this period was such a hold


def raise_process_priority(realtime_wanted: bool = True) -> tuple[str, str]:
    """SCHED_FIFO realtime.LEVEL_CONTROL for every thread of this process (threads started
    later inherit it), else nice -10, else nothing.

    Called once the process has imported and set up everything: a real-time process that is
    still importing numpy would take a core from the software servo bus (and everything else
    at that priority) for hundreds of ms. The loop sleeps most of each period (and waits for
    replies in select(), not spinning), so it costs the host little. Returns (what it got, why
    not real-time or '').
    """
    return realtime.raise_priority(realtime_wanted, policy=realtime.SCHED_FIFO,
                                   threads=realtime.process_threads())


class BusProcess:
    """The bus process's side: owns the bus, the torch, the executor and the loop."""

    def __init__(self, conn, config: BusConfig):
        self.conn = conn
        self.config = config
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._heartbeat = time.monotonic()
        self._node_lost = ''
        self._parent = os.getppid()
        self._torque_off = config.torque_off_on_shutdown
        from weld_geometry.arm_model import load_arm
        self.arm = load_arm(config.arm_file or None)
        self.torch = torch.Torch(torch.make_backend(config.torch_backend, config.torch_port),
                                 config.executor.preflow_time, config.postflow_time)
        config.executor.max_plan_step = PLAN_STEP_PERIODS / config.control_rate_hz
        self.executor = ex.Executor(self.arm, config.executor, torch_ready=self._torch_ready)
        self.bus = ServoBus(joint_servos(self.arm), config.port, config.baud_rate,
                            config.servo_model, config.latency_timer_ms, config.bus_retries)
        self.loop: ControlLoop | None = None
        self.bus_error = 'not opened yet'
        self.priority = 'normal'

    # --- pipe ---------------------------------------------------------------------------------
    def send(self, *msg) -> None:
        with self._send_lock:
            try:
                self.conn.send(msg)
            except (OSError, EOFError, BrokenPipeError):
                pass                       # the node is gone: the receiver handles it

    def log(self, level: str, text: str) -> None:
        self.send('log', level, text)

    def _torch_ready(self) -> str:
        snap = self.torch.snapshot()
        return snap.fault or ('torch in FAULT' if snap.state == torch.FAULT else '')

    def _receive(self) -> None:
        """Requests from the node, handled here and now (an e-stop opens the trigger relay in
        this thread, before the loop's next period)."""
        while not self._stop.is_set():
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                self.node_lost('the node process is gone (pipe closed)', final=True)
                return
            self._heartbeat = time.monotonic()
            try:
                self._handle(msg)
            except Exception as exc:   # a bad request must not end the bus process
                self.log('error', f'bus process: request {msg[0]!r} failed: {exc!r}\n'
                                  + traceback.format_exc())

    def _handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == 'heartbeat':
            return
        if kind == 'estop':
            self.estop(bool(msg[1]))
        elif kind == 'plan':
            plan: ex.Plan = msg[1]
            accepted, text = self.executor.offer_plan(plan)
            if accepted:
                self.torch.set_points(plan.wire_feed_speed, plan.voltage)
            self.send('plan', plan.stamp, accepted, text)
        elif kind == 'start':
            if self.loop is None:
                ok, text = False, f'servo bus not ready: {self.bus_error}'
            else:
                ok, text = self.executor.request_start()
            self.send('start', msg[1], ok, text)
        elif kind == 'correct':
            accepted, text, _ = self.executor.offer_correction(msg[2])
            self.send('correct', msg[1], accepted, text, time.time())
        elif kind == 'end_weld':
            self.send('correct', msg[1], *self.end_weld(tuple(msg[2]), str(msg[3])), time.time())
        elif kind == 'params':
            self.set_params(msg[1])
        elif kind == 'stop':
            self._torque_off = bool(msg[1])
            self._stop.set()
        else:
            self.log('error', f'bus process: unknown request {kind!r}')

    def estop(self, active: bool) -> None:
        if self.loop is not None:
            self.loop.estop(active)
            return
        if active:
            self.torch.fault('e-stop: /weld/estop is true')
        self.executor.set_estop(active)

    def end_weld(self, plan_stamp: tuple[int, int], reason: str) -> tuple[bool, str]:
        """Seam tracking ends the running weld: arc off here and now, then the executor aborts
        (hold, or torque off per hold_on_fault) with the reason."""
        core = self.executor
        plan = core.plan
        if core.state != ex.EXECUTING or plan is None or tuple(plan.stamp) != plan_stamp:
            return False, (f'not ended: the plan stamped {plan_stamp} is not executing (state '
                           f'{core.state})')
        self.torch.fault(reason)
        core.abort(reason)
        self.log('error', f'{reason}: weld ended (arc off, then hold)')
        return True, f'weld ended: {reason}'

    def set_params(self, values: dict) -> None:
        core = self.executor.params
        for name, value in values.items():
            if name == 'following_error_limit':
                core.following_error_limit = float(value)
            elif name == 'preflow_time':
                self.torch.preflow_time = core.preflow_time = float(value)
            elif name == 'postflow_time':
                self.torch.postflow_time = float(value)
            elif name == 'start_tolerance':
                core.start_tolerance = float(value)
            elif name == 'auto_start':
                core.auto_start = bool(value)
            elif name == 'hold_on_fault':
                core.hold_on_fault = bool(value)

    def node_lost(self, why: str, final: bool) -> None:
        """The node is gone (final) or silent: as an e-stop, arc off first, then hold.

        Gone: the e-stop latches and the process ends holding (the servos keep their last
        goal). Silent (no heartbeat): a running plan is aborted the same way (arc off, hold);
        nothing is latched, so the node carries on when it answers again.
        """
        if final:
            self._node_lost = why
            self.torch.fault(f'{why}: arc off, holding')
            self.executor.set_estop(True)
            self.log('error', f'{why}: e-stop (arc off, motion held)')
            self._torque_off = False
            self._stop.set()
            return
        if self._node_lost:
            return
        self._node_lost = why
        snap = self.torch.snapshot()
        if self.executor.busy or snap.arc_on or snap.gas_on:
            self.torch.fault(f'{why}: arc off, holding')
            self.executor.abort(why)
        self.log('error', f'{why}: a running plan is aborted (arc off, motion held)')

    # --- the bus ------------------------------------------------------------------------------
    def open_bus(self) -> bool:
        res = self.bus.open()
        if res.ok:
            res = self.bus.configure(self.arm.max_velocities * 1.25,
                                     self.arm.max_accelerations * 4.0,
                                     bus_watchdog_s=self.config.executor.watchdog_timeout)
        if not res.ok:
            if res.reason != self.bus_error:
                self.log('error', f'servo bus not ready: {res.reason}; retrying every '
                                  f'{BUS_RETRY_PERIOD_S:.0f} s')
            self.bus_error = res.reason
            self.bus.close()
            return False
        self.bus_error = ''
        self.loop = ControlLoop(self.bus, self.torch, self.executor,
                                self.config.control_rate_hz, log=self.log)
        self.loop.raise_priority = False        # the whole process has it already
        self.loop.priority = self.priority
        self.loop.start()
        self.log('info', f'servo bus ready: {len(self.bus.ids)} x {self.bus.model} on '
                         f'{self.bus.port_name}, torque off')
        return True

    def state(self) -> BusState:
        snap = self.loop.snapshot() if self.loop is not None else None
        reading = snap.reading if snap is not None else None
        cmd = snap.command if snap is not None else None
        valid = reading is not None and bool(np.all(np.isfinite(reading.positions)))
        core = self.executor
        held = core.plan                   # read once: a callback may clear it meanwhile
        return BusState(
            stamp=time.monotonic(), bus_ready=self.loop is not None, bus_error=self.bus_error,
            reading_ok=bool(reading is not None and reading.ok),
            reading_reason=reading.reason if reading is not None else 'no read',
            positions=reading.positions.copy() if valid else None,
            velocities=reading.velocities.copy() if valid else None,
            torch_state=self.torch.snapshot(),
            state=cmd.state if cmd is not None else core.state,
            reason=cmd.reason if cmd is not None else core.reason,
            progress=float(cmd.progress) if cmd is not None else 0.0,
            time_from_start=float(cmd.time_from_start) if cmd is not None else 0.0,
            following_error=float(cmd.following_error) if cmd is not None else 0.0,
            # before the loop's first period, the plan the executor holds (it may take one
            # while the bus is still being opened)
            plan_stamp=snap.plan_stamp if snap is not None else (
                tuple(held.stamp) if held is not None else (0, 0)),
            executing=core.state == ex.EXECUTING, estop=core.estop_active,
            loop_hz=snap.loop_hz if snap is not None else 0.0,
            jitter_p99_ms=snap.jitter_p99_ms if snap is not None else 0.0,
            periods=snap.periods if snap is not None else 0,
            crc_failures=self.bus.crc_failures, timeouts=self.bus.timeouts,
            retried=self.bus.retried, watchdog_clears=self.bus.watchdog_clears,
            status_level_fixes=self.bus.status_level_fixes,
            idle_stalls=self.loop.idle_stalls if self.loop is not None else 0,
            torque_on=bool(snap.torque_on) if snap is not None else False,
            priority=self.priority, pid=os.getpid(),
            corrections=core.corrections_taken,
            silent_periods=self.loop.silent_periods if self.loop is not None else 0,
            longest_silence_ms=self.loop.longest_silence * 1000.0 if self.loop is not None
            else 0.0,
            holding_silent=bool(reading is not None and reading.silent and cmd is not None
                                and not cmd.fault))

    # --- main ---------------------------------------------------------------------------------
    def run(self) -> None:
        receiver = threading.Thread(target=self._receive, name='weld_driver_bus_pipe',
                                    daemon=True)
        receiver.start()
        period = 1.0 / self.config.publish_rate_hz
        next_open = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self.loop is None and now >= next_open:
                next_open = now + BUS_RETRY_PERIOD_S
                self.open_bus()
            if self.loop is not None:
                self.loop.supervise()
            if os.getppid() != self._parent:    # the node died and the pipe did not say so
                self.node_lost(f'the node process (pid {self._parent}) is gone', final=True)
                break
            if now - self._heartbeat > NODE_TIMEOUT_S:
                self.node_lost(f'no heartbeat from the node for {NODE_TIMEOUT_S:.1f} s',
                               final=False)
            elif self._node_lost and not self._stop.is_set():
                self._node_lost = ''
                self.log('warn', 'the node answers again')
            self.send('state', self.state())
            self._stop.wait(period)
        self.shutdown()

    def shutdown(self) -> None:
        """Arc off first (trigger, then gas), then the loop, then torque (or hold)."""
        self.torch.off()
        try:
            if self.loop is not None:
                if self.executor.estop_active:
                    time.sleep(0.05)              # a few periods holding under the e-stop
                failed = self.loop.stop(torque_off=self._torque_off)
                if failed:
                    self.log('error', f'torque off at shutdown failed (the arc is off; the '
                                      f'servos keep what they last had): {failed}')
        finally:
            self.torch.close()
            self.bus.close()
            self.send('stopped')


def bus_main(conn, config: BusConfig) -> None:
    """Entry point of the bus process (multiprocessing 'spawn' target)."""
    # Ctrl-C reaches the whole process group: the node handles it and sends 'stop', so that the
    # order stays arc off, loop, torque. SIGTERM (kill) ends this process the same way.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    realtime.quick_thread_switches()    # the loop thread gets the lock back quickly
    try:
        proc = BusProcess(conn, config)
    except DriverError as exc:
        conn.send(('fatal', str(exc)))
        return
    except Exception as exc:  # e.g. the arm file: the node reports it and exits
        conn.send(('fatal', f'{type(exc).__name__}: {exc}'))
        return
    priority, why = raise_process_priority(config.realtime)
    proc.priority = priority
    proc.log('info' if not why else 'warn',
             f'bus process pid {os.getpid()}: priority {priority}' + (f' ({why})' if why else ''))
    signal.signal(signal.SIGTERM, lambda *_: proc._stop.set())
    threading.Thread(target=_exit_after_stop, args=(proc._stop,), name='weld_driver_bus_exit',
                     daemon=True).start()
    proc.run()


def _exit_after_stop(stop: threading.Event) -> None:
    """Nothing of the bus process outlives its stop by more than EXIT_DEADLINE_S: should the
    shutdown hang (a pipe nobody reads, a port that does not close), the process exits anyway.
    The arc does not depend on it: relay_guard opens the relays when the refresh stops."""
    stop.wait()
    time.sleep(EXIT_DEADLINE_S)
    os._exit(3)


class BusClient:
    """The node's side: starts the bus process and talks to it. Thread-safe.

    :param config: the BusConfig
    :param log: called with (level, text) for the bus process's log lines (from a thread)
    :param on_reply: called with ('plan', stamp, accepted, text) replies (from a thread);
        'start' and 'correct' requests are answered to their caller (request_start, correct)
    """

    def __init__(self, config: BusConfig, log: Callable[[str, str], None],
                 on_reply: Callable[[tuple], None] | None = None):
        ctx = multiprocessing.get_context('spawn')
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=bus_main, args=(child, config),
                                   name='weld_driver_bus', daemon=True)
        self.log = log
        self.on_reply = on_reply or (lambda msg: None)
        self.state: BusState | None = None
        self.fatal = ''
        self.stopped = threading.Event()
        self._send_lock = threading.Lock()
        self._replies: dict[int, tuple[bool, str]] = {}
        self._reply_cv = threading.Condition()
        self._next_request = 0
        self.process.start()
        child.close()
        self._reader = threading.Thread(target=self._read, name='weld_driver_bus_reader',
                                        daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                msg = self.conn.recv()
            except (EOFError, OSError, TypeError, ValueError):   # closed (here or there)
                break
            kind = msg[0]
            if kind == 'state':
                self.state = msg[1]
            elif kind == 'log':
                self.log(msg[1], msg[2])
            elif kind in ('start', 'correct'):
                with self._reply_cv:
                    self._replies[msg[1]] = tuple(msg[2:])
                    self._reply_cv.notify_all()
            elif kind == 'plan':
                self.on_reply(msg)
            elif kind == 'fatal':
                self.fatal = msg[1]
                self.log('error', f'bus process: {msg[1]}')
            elif kind == 'stopped':
                self.stopped.set()
        self.stopped.set()

    def send(self, *msg) -> bool:
        """Send one request; False when the bus process is gone."""
        with self._send_lock:
            try:
                self.conn.send(msg)
                return True
            except (OSError, EOFError, BrokenPipeError, ValueError):
                return False

    def alive(self) -> bool:
        return self.process.is_alive()

    def _request(self, kind: str, *args, timeout: float, fail: tuple) -> tuple:
        """One numbered request and its reply (the fields after the number), or fail with the
        reason in place of the text when there is none within timeout [s]."""
        with self._reply_cv:
            self._next_request += 1
            n = self._next_request
        if not self.send(kind, n, *args):
            return (False, 'the bus process is gone') + fail
        with self._reply_cv:
            self._reply_cv.wait_for(lambda: n in self._replies or self.stopped.is_set(),
                                    timeout)
            return self._replies.pop(n, (False, f'no answer from the bus process in '
                                                f'{timeout:.1f} s') + fail)

    def request_start(self, timeout: float = 2.0) -> tuple[bool, str]:
        """/weld/start: the bus process's answer, or why there is none within timeout [s]."""
        return self._request('start', timeout=timeout, fail=())

    def correct(self, profile, timeout: float = 1.0) -> tuple[bool, str, float]:
        """Hand a CorrectionProfile to the bus process: (accepted, text, t_accepted_wall [s],
        time.time() when it was taken or refused; 0.0 when there was no answer)."""
        return self._request('correct', profile, timeout=timeout, fail=(0.0,))

    def end_weld(self, plan_stamp: tuple[int, int], reason: str,
                 timeout: float = 1.0) -> tuple[bool, str, float]:
        """Seam tracking ends the weld (arc off first, then hold): (ended, text, t_wall)."""
        return self._request('end_weld', tuple(plan_stamp), reason, timeout=timeout,
                             fail=(0.0,))

    def stop(self, torque_off: bool, timeout: float = STOP_TIMEOUT_S) -> None:
        """Arc off, loop, torque, in the bus process; SIGTERM then SIGKILL if it hangs."""
        self.send('stop', torque_off)
        self.stopped.wait(timeout)
        self.process.join(timeout)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(2.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(2.0)
        self.conn.close()
