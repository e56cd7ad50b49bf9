"""relay_guard: the guard of the arc, a small process between weld_driver and the relay board.

The driver is the process most likely to die mid-weld (rclpy, DDS, a plan in memory), and an
LCUS relay board keeps its relays where they were last put: a driver killed with the trigger
relay closed would leave the arc burning. So the relay board's serial port belongs to this
process, which does nothing else and imports neither rclpy nor numpy. It offers the driver a
pseudo-terminal that speaks the board's own protocol (the 4-byte LCUS commands of
weld_driver.torch), so the driver's relay backend runs its hardware code path against it, and
forwards every command that changes a relay to the board at once.

It opens every relay on the board (and logs the reason) when

- no command came from the driver for ``--timeout`` [s] while a relay is closed (the driver's
  relay backend refreshes a closed relay every RELAY_REFRESH_PERIOD; see weld_driver.torch),
- the driver closes the pseudo-terminal (it exited or was killed: the kernel closes its files),
- it gets SIGTERM, SIGINT or SIGHUP,
- its parent (the entry script) dies: PR_SET_PDEATHSIG asks the kernel for a SIGTERM then, and
  the loop also checks getppid() in case the parent died before that was set.

What it cannot cover (it is killed itself with a relay closed, the host loses power) is for the
hardware: see the package README.
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import json
import os
import pathlib
import select
import signal
import sys
import termios
import time
import tty
from typing import Callable

from weld_node import realtime
from weld_node.parent_watch import expected_parent, set_parent_death_signal

from weld_driver.torch import (GAS_RELAY, RELAY_BAUD, RELAY_REFRESH_PERIOD,
                               RELAY_REFRESH_TIMEOUT, TRIGGER_RELAY, RelayDecoder, relay_command)

# [s] Not shorter than the driver's own limit: its relay backend takes a refresh later than
# RELAY_REFRESH_TIMEOUT as a lost arc (torch FAULT), so a guard that never fires earlier never
# opens an arc the driver still believes lit.
MIN_TIMEOUT = RELAY_REFRESH_TIMEOUT
MAX_TIMEOUT = 1.0                    # [s]
IDLE_WAKE = 0.1                      # [s] longest select() wait: how often getppid() is checked


class GuardStop(Exception):
    """A signal asked the guard to stop; the text names it."""


@dataclasses.dataclass
class Forced:
    """One forced opening: when [s, the guard's clock], why, and which relays were closed."""

    t: float
    reason: str
    closed: list[int]


class GuardCore:
    """The guard's decisions, without I/O: what to forward, when to force the relays open.

    Times are seconds on any monotonic clock, passed in by the caller (tests use a fake one).

    :param timeout: [s] a closed relay with no command from the client for this long is opened
    :param relays: the relays the board has that the stack uses; all are opened when forcing
    """

    def __init__(self, timeout: float = RELAY_REFRESH_TIMEOUT,
                 relays: tuple[int, ...] = (TRIGGER_RELAY, GAS_RELAY)):
        if not MIN_TIMEOUT <= timeout <= MAX_TIMEOUT:
            raise ValueError(f'timeout {timeout} s: expected {MIN_TIMEOUT} .. {MAX_TIMEOUT} s '
                             f'(the driver refreshes every {RELAY_REFRESH_PERIOD} s)')
        self.timeout = float(timeout)
        self.relays = {relay: False for relay in relays}    # as last written to the board
        self.last_command: float | None = None               # [s] last valid client command
        self.forced: list[Forced] = []
        self.reclosed_after_force = 0     # relays the client closed again after a forcing
        self._forced_pending = False      # a forced opening the client has not yet seen

    def any_closed(self) -> bool:
        return any(self.relays.values())

    def on_commands(self, commands: list[tuple[int, bool]], now: float) -> list[tuple[int, bool]]:
        """The client sent these (relay, on) commands at now: every one counts as a refresh;
        return those that change a relay (the others need not cross the board's line)."""
        if not commands:
            return []
        self.last_command = now
        out = []
        for relay, on in commands:
            if not on:
                self._forced_pending = False     # the client is opening relays itself
            elif self._forced_pending and not self.relays.get(relay):
                # A driver that stalled past the timeout and still wants the arc: closing
                # again is its decision (its interlocks are alive); latching would leave it
                # welding air while it believes the arc is on. Counted and logged.
                self.reclosed_after_force += 1
            if self.relays.get(relay) != on:
                self.relays[relay] = on
                out.append((relay, on))
        return out

    def deadline(self) -> float | None:
        """[s] when the timeout fires unless a command comes; None while every relay is open."""
        if not self.any_closed():
            return None
        return (self.last_command if self.last_command is not None else 0.0) + self.timeout

    def expired(self, now: float) -> str:
        """The reason to force the relays open now for a missing refresh, or ''."""
        due = self.deadline()
        if due is None or now < due:
            return ''
        silent = now - (self.last_command or 0.0)
        return (f'no command from the driver for {silent * 1000:.0f} ms while relay(s) '
                f'{self._closed_text()} closed (timeout {self.timeout * 1000:.0f} ms)')

    def force_open(self, reason: str, now: float) -> list[tuple[int, bool]]:
        """Open every relay (closed or not: a board that missed a command is opened too);
        return the commands to write and remember the opening."""
        closed = [relay for relay, on in self.relays.items() if on]
        self.forced.append(Forced(now, reason, closed))
        self._forced_pending = self._forced_pending or bool(closed)
        # the trigger first: the arc ends before the gas stops
        order = sorted(self.relays, key=lambda relay: relay != TRIGGER_RELAY)
        for relay in order:
            self.relays[relay] = False
        return [(relay, False) for relay in order]

    def _closed_text(self) -> str:
        return ','.join(str(relay) for relay, on in self.relays.items() if on)


class ClientPty:
    """The pseudo-terminal the driver opens as its relay board.

    The guard keeps its own handle on the slave side until the first command arrives, so that
    the master reads nothing (instead of an error) before a client has opened it. After that
    the client holds the only slave handle: when it closes (exit, kill -9), reading the master
    fails with EIO, which is how a dead client is seen at once. Then the guard takes a handle
    again and waits for the next client.
    """

    def __init__(self, link: str | None):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        attrs = termios.tcgetattr(slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        self.name = os.ttyname(slave)
        self._slave: int | None = slave
        self.link = pathlib.Path(link) if link else None
        if self.link is not None:
            if self.link.is_symlink() or self.link.exists():
                self.link.unlink()
            self.link.symlink_to(self.name)

    @property
    def connected(self) -> bool:
        """A client has sent a command and the guard let go of its own slave handle."""
        return self._slave is None

    def read(self) -> bytes | None:
        """Bytes the client wrote; None when the client closed the terminal."""
        try:
            data = os.read(self.master, 4096)
        except OSError as exc:
            if exc.errno != errno.EIO:
                raise
            self._slave = os.open(self.name, os.O_RDWR | os.O_NOCTTY)   # for the next client
            return None
        if data and self._slave is not None:
            os.close(self._slave)
            self._slave = None
        return data

    def close(self) -> None:
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()
        if self._slave is not None:
            os.close(self._slave)
        os.close(self.master)


class Board:
    """The relay board's serial port (a real LCUS board, or welder_sim's pty)."""

    def __init__(self, port: str, baud_rate: int = RELAY_BAUD):
        import serial
        self.port = port
        self._serial = serial.Serial(port, baud_rate, timeout=0, write_timeout=0.5)

    def write(self, commands: list[tuple[int, bool]]) -> None:
        if commands:
            self._serial.write(b''.join(relay_command(r, on) for r, on in commands))
            self._serial.flush()

    def close(self) -> None:
        self._serial.close()


def raise_priority() -> str:
    """The guard sleeps in select() and works microseconds per command, so a real-time
    priority costs the host nothing and keeps its timeout honest on a busy machine. Best
    effort (needs CAP_SYS_NICE); returns what it got."""
    return realtime.raise_priority()[0]


class Guard:
    """The loop: client pty -> decoder -> GuardCore -> board, and the forced openings.

    :param log: called with one line per event worth a log line
    :param events: a file that gets one JSON line per relay switch written to the board:
        {"t": monotonic [s], "t_ns": wall clock [ns], "relay", "on", "by": "client"|"guard",
        "reason"}; the weld report takes the true arc time from it
    """

    def __init__(self, board: Board, client: ClientPty, core: GuardCore,
                 log: Callable[[str], None] = print, events=None,
                 clock: Callable[[], float] = time.monotonic, parent_pid: int | None = None):
        self.board, self.client, self.core = board, client, core
        self.log, self.events, self.clock = log, events, clock
        self.parent_pid = parent_pid
        self.decoder = RelayDecoder()
        self.commands_forwarded = 0

    def force(self, reason: str) -> None:
        now = self.clock()
        was_closed = self.core.any_closed()
        commands = self.core.force_open(reason, now)
        self.board.write(commands)       # raises when the board is gone: nothing is recorded
        self._record(commands, 'guard', reason, now)
        if was_closed:
            self.log(f'relay_guard: FORCED OPEN relays {",".join(str(r) for r, _ in commands)} '
                     f'(closed were {",".join(map(str, self.core.forced[-1].closed))}): {reason}')
        else:
            self.log(f'relay_guard: opened every relay (none was closed): {reason}')

    def _record(self, commands, by: str, reason: str, now: float) -> None:
        if self.events is None:
            return
        for relay, on in commands:
            self.events.write(json.dumps({'t': now, 't_ns': time.time_ns(), 'relay': relay,
                                          'on': on, 'by': by, 'reason': reason}) + '\n')
        self.events.flush()

    def step(self, max_wait: float = IDLE_WAKE) -> None:
        """Wait for the client (or the next deadline), forward, and force when due."""
        now = self.clock()
        due = self.core.deadline()
        wait = max_wait if due is None else min(max_wait, max(0.0, due - now))
        readable, _, _ = select.select([self.client.master], [], [], wait)
        if readable:
            # read before judging the timeout: a guard that was itself kept off the CPU must
            # not blame a driver whose refresh is waiting in the terminal
            data = self.client.read()
            now = self.clock()
            if data is None:
                self.force('the driver closed the relay pty (it exited or was killed)')
                self.decoder = RelayDecoder()
                return
            if data:
                decoded = self.decoder.feed(data)
                reclosed = self.core.reclosed_after_force
                changes = self.core.on_commands(decoded, now)
                self.board.write(changes)
                self._record(changes, 'client', '', now)
                self.commands_forwarded += len(changes)
                if self.core.reclosed_after_force != reclosed:
                    self.log('relay_guard: the driver closed a relay again after a forced '
                             'opening (its own interlocks decide)')
        reason = self.core.expired(self.clock())
        if reason and not select.select([self.client.master], [], [], 0.0)[0]:
            self.force(reason)          # (a refresh that has just arrived is read first)
        if self.parent_pid is not None and os.getppid() != self.parent_pid:
            raise GuardStop(f'parent {self.parent_pid} died')

    def run(self, stop_reason: list[str]) -> None:
        """Serve until a signal or the parent's death; the relays are opened on the way out."""
        try:
            while True:
                self.step()
        except GuardStop as exc:
            if not stop_reason or stop_reason[-1] != str(exc):
                stop_reason.append(str(exc))
        finally:
            try:
                self.force_undisturbed(f'relay_guard stopping: '
                                       f'{stop_reason[-1] if stop_reason else "error"}')
            except Exception as exc:  # the board itself failed; the caller reports the first
                self.log(f'relay_guard: could not open the relays on the way out: {exc}')

    def force_undisturbed(self, reason: str) -> None:
        """force() with the stop signals held back until it is done. A second signal (the
        parent-death SIGTERM after the guard saw its parent gone, say) interrupted the board's
        tcdrain, which Python does not retry: the opening went out, but the guard reported
        that it could not open the relays and recorded nothing."""
        stops = {signal.SIGTERM, signal.SIGINT, signal.SIGHUP}
        held = signal.pthread_sigmask(signal.SIG_BLOCK, stops)
        try:
            self.force(reason)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='relay_guard',
        description='Own the torch relay board (LCUS, 9600 baud) and offer the driver a pty '
                    'with the same protocol; open every relay when the driver stops '
                    'refreshing, closes the pty or dies, on SIGTERM/SIGINT, and when this '
                    'process\'s parent dies.',
        epilog='Example: relay_guard --board /dev/ttyUSB1 --link /tmp/weld/ttyTORCH0, then '
               'weld_driver -p torch_backend:=relay -p torch_port:=/tmp/weld/ttyTORCH0')
    parser.add_argument('--board', required=True,
                        help='serial port of the relay board (e.g. /dev/ttyUSB1, or '
                             'welder_sim\'s --link)')
    parser.add_argument('--link', help='symlink to the pty the driver opens as torch_port')
    parser.add_argument('--timeout', type=float, default=RELAY_REFRESH_TIMEOUT, metavar='S',
                        help='open every relay when a relay is closed and no command came for '
                             f'this long [s] (default {RELAY_REFRESH_TIMEOUT}; the driver '
                             f'refreshes every {RELAY_REFRESH_PERIOD} s; range '
                             f'{MIN_TIMEOUT}..{MAX_TIMEOUT})')
    parser.add_argument('--events', type=pathlib.Path, metavar='FILE',
                        help='append one JSON line per relay switch written to the board')
    args = parser.parse_args(argv)
    if not MIN_TIMEOUT <= args.timeout <= MAX_TIMEOUT:
        parser.error(f'--timeout {args.timeout}: expected {MIN_TIMEOUT} .. {MAX_TIMEOUT} s')
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # the entry script (its pid in the environment when it started this through
    # end_with_parent), else whoever started it: a shell, a test
    parent = expected_parent() or os.getppid()
    pdeath = set_parent_death_signal(signal.SIGTERM)
    if os.getppid() != parent:          # the parent died before the death signal was set
        print(f'relay_guard: parent {parent} already gone; not starting', file=sys.stderr)
        return 1
    try:
        board = Board(args.board)
    except Exception as exc:  # serial.SerialException, OSError, ValueError: name the port
        print(f'relay_guard: cannot open the relay board {args.board}: {exc}', file=sys.stderr)
        return 2
    events = open(args.events, 'a') if args.events else None
    guard = Guard(board, None, GuardCore(args.timeout),
                  log=lambda line: print(line, flush=True), events=events, parent_pid=parent)
    stop_reason: list[str] = []

    def on_signal(signum, frame):
        if stop_reason:          # already stopping: let the relays be opened undisturbed
            return
        stop_reason.append(signal.Signals(signum).name)
        raise GuardStop(signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, on_signal)
    code = 0
    try:
        guard.force('start-up')                 # fail safe from the first byte
        guard.client = ClientPty(args.link)
        print(f'relay_guard: board {args.board}, driver pty {guard.client.name}'
              + (f' (link {args.link})' if args.link else '')
              + f', timeout {args.timeout * 1000:.0f} ms, priority {raise_priority()}, '
              f'parent-death signal {"set" if pdeath else "unavailable"}', flush=True)
        guard.run(stop_reason)
    except GuardStop as exc:                    # a signal during start-up
        guard.force_undisturbed(f'relay_guard stopping: {exc}')
    except Exception as exc:  # the board went away (USB unplugged): say so, exit non-zero
        print(f'relay_guard: {type(exc).__name__}: {exc}', file=sys.stderr, flush=True)
        code = 1
    finally:
        if guard.client is not None:
            guard.client.close()
        board.close()
        if events is not None:
            events.close()
    return code


if __name__ == '__main__':
    sys.exit(main())
