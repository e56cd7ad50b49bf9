"""Children that end with their parent: what weld_stack.py's node processes use to notice that
the entry script is gone, whatever killed it.

The entry script starts each child through weld_supervisor.end_with_parent, which asks the
kernel for SIGTERM when the parent dies (PR_SET_PDEATHSIG, Linux) and puts the parent's pid in
the environment (PARENT_PID_ENV). SIGTERM is the primary way a node ends then; a node that
watches parent_gone() has a fallback for a signal that did not come (the parent died before
the request was made, or a non-Linux kernel). A node started by hand has no PARENT_PID_ENV and
watches nothing. Standard library only; no rclpy.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal

PARENT_PID_ENV = 'WELD_STACK_PARENT_PID'
PR_SET_PDEATHSIG = 1          # from <linux/prctl.h>
WATCH_PERIOD = 0.05           # [s] how often a node looks at getppid()


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send sig to this process when its parent dies; False where the
    system does not offer it (not Linux). It survives exec and is cleared by fork."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def expected_parent(environ=None) -> int | None:
    """The pid of the supervising parent this process was started by, or None."""
    value = (os.environ if environ is None else environ).get(PARENT_PID_ENV, '')
    try:
        pid = int(value)
    except ValueError:
        return None
    return pid if pid > 1 else None


def parent_gone(expected: int | None = None) -> bool:
    """True when this process was started by a supervising parent that is no longer its
    parent (it died, and this process was given to init or a subreaper)."""
    expected = expected_parent() if expected is None else expected
    return expected is not None and os.getppid() != expected
