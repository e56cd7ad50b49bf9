"""A simulated MIG welder behind an LCUS USB relay board, on a pseudo-terminal.

The driver's torch uses its relay backend on this pty exactly as on /dev/ttyUSB1: the same
4-byte commands (see weld_driver.torch), so only the port name differs from hardware. The
simulator keeps the relay states and a timed log of every switch (the time a command's last
byte would arrive at 9600 baud), and counts arcs struck without shielding gas. Each switch is
also printed (its log outlives the control socket), and after a stop request the pty is still
read for DRAIN_S, so the openings written while a whole cell is stopped at once still land.
In the stack, relay_guard owns this pty as it would own the real board.

Control socket (``--control``), one JSON object per line::

    {"op": "state"}   -> {"ok", "t", "relays": {"1": bool, "2": bool}, "arc_on": bool,
                          "events": [[t, relay, on], ...], "arc_without_gas": n, "bad_bytes": n}
    {"op": "clear"}   -> forget the event log
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import sys
import time

from weld_sim import sim_control
from weld_driver.torch import GAS_RELAY, RELAY_BAUD, TRIGGER_RELAY, RelayDecoder


DRAIN_S = 0.2      # [s] the pty is still read this long after a stop request


class Welder:
    """Relay board + welder state, fed with the bytes the driver wrote."""

    def __init__(self, baud_rate: int = RELAY_BAUD, log=None):
        self.log = log or (lambda line: None)
        self.decoder = RelayDecoder()
        self.relays = {TRIGGER_RELAY: False, GAS_RELAY: False}
        self.events: list[list] = []
        self.arc_without_gas = 0
        self.byte_time = 10.0 / baud_rate

    def feed(self, data: bytes, arrival: float) -> None:
        for relay, on in self.decoder.feed(data):
            t = arrival + 4 * self.byte_time
            if relay == TRIGGER_RELAY and on and not self.relays.get(GAS_RELAY):
                self.arc_without_gas += 1
            if self.relays.get(relay) != on:
                self.events.append([t, relay, on])
                # the log keeps the times when the control socket is gone (end of a run)
                self.log(f'welder_sim: relay {relay} {"closed" if on else "open"} at '
                         f't={t:.6f} s (monotonic)')
            self.relays[relay] = on

    def control(self, req: dict) -> dict:
        now = time.monotonic()
        if req.get('op') == 'state':
            return {'ok': True, 't': now,
                    'relays': {str(k): v for k, v in self.relays.items()},
                    'arc_on': self.relays[TRIGGER_RELAY], 'events': self.events[-500:],
                    'arc_without_gas': self.arc_without_gas, 'bad_bytes': self.decoder.bad}
        if req.get('op') == 'clear':
            self.events.clear()
            return {'ok': True, 't': now}
        return {'ok': False, 't': now, 'error': f"unknown op {req.get('op')!r}: state, clear"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='welder_sim',
        description='Simulated MIG welder behind an LCUS USB relay board (relay 1: torch '
                    'trigger, relay 2: gas solenoid) on a pseudo-terminal.')
    parser.add_argument('--link', help='symlink to the pty slave, e.g. /tmp/weld/ttyTORCH0')
    parser.add_argument('--control', help='Unix socket for state queries (JSON lines)')
    args = parser.parse_args(argv)
    welder = Welder(log=lambda line: print(line, flush=True))
    master, slave, name = sim_control.open_pty(args.link)
    server = sim_control.JsonLineServer(args.control, welder.control) if args.control else None
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    print(f'welder_sim: relay board on {name}' + (f' (link {args.link})' if args.link else ''),
          flush=True)
    try:
        while not stop:
            fds = [master] + (server.fds() if server else [])
            readable, _, _ = select.select(fds, [], [], 0.05)
            for fd in readable:
                if fd == master:
                    try:
                        data = os.read(master, 4096)
                    except OSError:
                        continue
                    welder.feed(data, time.monotonic())
                else:
                    server.handle(fd)
    except KeyboardInterrupt:
        pass
    finally:
        # A real board keeps listening while it has power: when the whole cell is stopped at
        # once, the commands written in these last moments (the guard opening the relays)
        # still arrive and are logged.
        drain_until = time.monotonic() + DRAIN_S
        while time.monotonic() < drain_until:
            if not select.select([master], [], [], max(0.0, drain_until - time.monotonic()))[0]:
                break
            try:
                welder.feed(os.read(master, 4096), time.monotonic())
            except OSError:
                break
        if args.link and os.path.islink(args.link):
            os.unlink(args.link)
        if server:
            server.close()
        os.close(master)
        os.close(slave)
    return 0


if __name__ == '__main__':
    sys.exit(main())
