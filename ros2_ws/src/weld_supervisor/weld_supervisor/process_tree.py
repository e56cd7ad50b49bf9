"""The processes of a run as the kernel sees them (/proc, Linux): whether a pid still runs,
every descendant of a process (the nodes and their own children, such as the driver's bus
process), and polling until a condition holds. The fault tests and bench/faults.py use it to
prove that nothing of a run is left."""

from __future__ import annotations

import pathlib
import time
from typing import Callable


def running(pid: int) -> bool:
    """True while pid exists and is not a zombie."""
    try:
        status = pathlib.Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return False
    return 'zombie' not in status.lower()


def descendants(root: int) -> dict[int, str]:
    """Every living process below root (children, grandchildren...): pid -> command name."""
    parents, names = {}, {}
    for stat in pathlib.Path('/proc').glob('[0-9]*/stat'):
        try:
            text = stat.read_text()
        except OSError:
            continue
        pid = int(stat.parent.name)
        names[pid] = text[text.index('(') + 1:text.rindex(')')]
        parents[pid] = int(text[text.rindex(')') + 2:].split()[1])
    found, frontier = {}, [root]
    while frontier:
        parent = frontier.pop()
        for pid, ppid in parents.items():
            if ppid == parent and pid not in found:
                found[pid] = names[pid]
                frontier.append(pid)
    return found


def wait_until(predicate: Callable[[], bool], timeout: float, step: float = 0.01) -> bool:
    """Poll predicate every step [s] until it is true or timeout [s] passes; its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())
