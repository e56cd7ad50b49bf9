"""Real-time priority for the stack's time-critical processes and threads (Linux, best effort).

The bus loop, the relay refresh, the relay guard and the software servo bus sleep most of the
time (select() or a timed wait) and work microseconds to a millisecond at a time, so a
real-time priority costs the rest of the host little and keeps their timing honest on a busy
machine. Asking needs CAP_SYS_NICE or an rtprio limit; without it they fall back to nice -10,
then to nothing, and say which (callers log it once).
"""

from __future__ import annotations

import os
import threading

SCHED_FIFO = 'SCHED_FIFO'
SCHED_RR = 'SCHED_RR'


def process_threads() -> list[int]:
    """The native ids of every thread of this process."""
    try:
        return [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        return [threading.get_native_id()]


def raise_priority(realtime: bool = True, policy: str = SCHED_RR, level: int = 1,
                   nice: int = -10, threads: list[int] | None = None) -> tuple[str, str]:
    """Ask for real-time ``policy`` at ``level`` for ``threads`` (default: the calling thread;
    threads started later by a thread inherit its policy), else ``nice``, else nothing.

    :return: (what was got, e.g. 'SCHED_FIFO 1' / 'nice -10' / 'normal'; why not real-time,
        or '' when it was got or not asked)
    """
    tids = threads if threads is not None else [threading.get_native_id()]
    why = ''
    if realtime:
        try:
            for tid in tids:
                os.sched_setscheduler(tid, getattr(os, policy), os.sched_param(level))
            return f'{policy} {level}', ''
        except (OSError, AttributeError) as exc:
            why = f'{policy} refused ({exc}); needs CAP_SYS_NICE or an rtprio limit'
    try:
        for tid in tids:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        return f'nice {nice}', why
    except (OSError, AttributeError) as exc:
        return 'normal', f'{why}; nice {nice} refused ({exc})' if why else \
            f'nice {nice} refused ({exc})'
