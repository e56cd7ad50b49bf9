"""The control socket of the simulators: a Unix socket that takes one JSON object per line and
answers each with one JSON line. Pure Python; used by servo_bus_sim and welder_sim.
"""

from __future__ import annotations

import json
import os
import socket
import time
from typing import Callable


class JsonLineServer:
    """A non-blocking Unix-socket server; poll it with select() on fds()."""

    def __init__(self, path: str, handler: Callable[[dict], dict]):
        self.path = path
        self.handler = handler
        if os.path.exists(path) or os.path.islink(path):
            os.unlink(path)
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.server.bind(path)
        self.server.listen(8)
        self.clients: dict[socket.socket, bytes] = {}

    def fds(self) -> list:
        return [self.server] + list(self.clients)

    def handle(self, fd) -> None:
        """Serve one readable socket from fds()."""
        if fd is self.server:
            conn, _ = self.server.accept()
            self.clients[conn] = b''
            return
        try:
            chunk = fd.recv(65536)
        except OSError:
            chunk = b''
        if not chunk:
            self.clients.pop(fd, None)
            fd.close()
            return
        buf = self.clients[fd] + chunk
        while b'\n' in buf:
            line, buf = buf.split(b'\n', 1)
            try:
                request = json.loads(line)
                if not isinstance(request, dict):
                    raise TypeError('expected a JSON object')
                reply = self.handler(request)
            except (ValueError, TypeError, AttributeError, KeyError) as exc:
                reply = {'ok': False, 't': time.monotonic(), 'error': f'bad request: {exc}'}
            try:
                fd.sendall(json.dumps(reply).encode() + b'\n')
            except OSError:
                break
        self.clients[fd] = buf

    def close(self) -> None:
        for conn in self.clients:
            conn.close()
        self.server.close()
        if os.path.exists(self.path):
            os.unlink(self.path)


def request(socket_path: str | os.PathLike, timeout: float = 5.0, **req) -> dict:
    """Send one request to a simulator's control socket and return its reply.

    :param socket_path: the simulator's --control path
    :param timeout: [s] to wait for the reply
    :raises OSError: when the simulator is not reachable
    """
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        sock.connect(str(socket_path))
        sock.sendall(json.dumps(req).encode() + b'\n')
        buf = b''
        while not buf.endswith(b'\n'):
            chunk = sock.recv(65536)
            if not chunk:
                break
            buf += chunk
    return json.loads(buf)


def open_pty(link: str | None) -> tuple[int, int, str]:
    """A raw, no-echo pseudo-terminal: (master fd, slave fd, slave name); link -> symlink."""
    import pathlib
    import termios
    import tty
    master, slave = os.openpty()
    tty.setraw(slave)
    attrs = termios.tcgetattr(slave)
    attrs[3] &= ~termios.ECHO
    termios.tcsetattr(slave, termios.TCSANOW, attrs)
    name = os.ttyname(slave)
    if link:
        path = pathlib.Path(link)
        if path.is_symlink() or path.exists():
            path.unlink()
        path.symlink_to(name)
    return master, slave, name


def main(argv: list[str] | None = None) -> int:
    """Send one request from the command line and print the reply (exit 1 unless ok)."""
    import argparse
    parser = argparse.ArgumentParser(
        prog='python -m weld_sim.sim_control',
        description='Send one JSON request to servo_bus_sim or welder_sim and print the reply, '
                    'e.g. \'{"op": "fault", "id": 2, "fault": "no_reply"}\'.')
    parser.add_argument('socket', help='the simulator\'s --control socket')
    parser.add_argument('request', help='one JSON object')
    args = parser.parse_args(argv)
    try:
        req = json.loads(args.request)
    except ValueError as exc:
        parser.error(f'request {args.request!r} is not JSON: {exc}')
    reply = request(args.socket, **req)
    print(json.dumps(reply))
    return 0 if reply.get('ok') else 1


if __name__ == '__main__':
    import sys
    sys.exit(main())
